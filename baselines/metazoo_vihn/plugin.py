"""Registers the VI-HN method."""

from metazoo import hookimpl
from metazoo_vihn.method import VIHN


@hookimpl
def register_methods(register):
    register(VIHN)
