"""Registers the EMERALD method, its ARM and its LSTM task encoder."""

from metazoo import hookimpl
from metazoo_emerald.method import Emerald
from metazoo_emerald.networks import EmeraldARM, LSTMEncoder


@hookimpl
def register_methods(register):
    register(Emerald)


@hookimpl
def register_arms(register):
    register(EmeraldARM)


@hookimpl
def register_encoders(register):
    register(LSTMEncoder)
