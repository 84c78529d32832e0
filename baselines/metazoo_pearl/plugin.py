"""Registers the PEARL method."""

from metazoo import hookimpl
from metazoo_pearl.method import Pearl


@hookimpl
def register_methods(register):
    register(Pearl)
