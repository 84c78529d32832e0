"""Registers the Stacked method."""

from metazoo import hookimpl
from metazoo_stacked.method import Stacked


@hookimpl
def register_methods(register):
    register(Stacked)
