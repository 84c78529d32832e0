"""Registers the PPO-EP method (``ep``)."""

from metazoo import hookimpl
from metazoo_ep.method import Ep


@hookimpl
def register_methods(register):
    register(Ep)
