"""Registers the RNN-HN method."""

from metazoo import hookimpl
from metazoo_rnnhn.method import RNNHN


@hookimpl
def register_methods(register):
    register(RNNHN)
