"""Registers the oracle reference method."""

from metazoo import hookimpl
from metazoo_oracle.method import Oracle


@hookimpl
def register_methods(register):
    register(Oracle)
