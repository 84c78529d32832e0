"""Registers the RMF-RL method."""

from metazoo import hookimpl
from metazoo_rmf.method import RMF


@hookimpl
def register_methods(register):
    register(RMF)
