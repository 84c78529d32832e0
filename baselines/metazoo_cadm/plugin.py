"""Registers the CaDM method and its ARM (context encoder + forward / backward dynamics ensembles)."""

from metazoo import hookimpl
from metazoo_cadm.method import Cadm
from metazoo_cadm.networks import CadmARM


@hookimpl
def register_methods(register):
    register(Cadm)


@hookimpl
def register_arms(register):
    register(CadmARM)
