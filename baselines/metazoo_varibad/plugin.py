"""Registers the VariBAD method."""

from metazoo import hookimpl
from metazoo_varibad.method import VariBAD


@hookimpl
def register_methods(register):
    register(VariBAD)
