"""Registers the plain method ``none``."""

from metazoo import hookimpl
from metazoo_plain.method import Plain


@hookimpl
def register_methods(register):
    register(Plain)
