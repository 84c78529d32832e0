"""Registers the CartPole and Pendulum task families."""

from metazoo import hookimpl
from metazoo_classic.sampler import CartPoleSampler, PendulumSampler


@hookimpl
def register_task_samplers(register):
    register(CartPoleSampler)
    register(PendulumSampler)
