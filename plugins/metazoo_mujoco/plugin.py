"""Registers the HalfCheetah (volume) and HalfCheetah (direction) task families."""

from metazoo import hookimpl
from metazoo_mujoco.sampler import HalfCheetahDirectionSampler, HalfCheetahVolumeSampler


@hookimpl
def register_task_samplers(register):
    register(HalfCheetahVolumeSampler)
    register(HalfCheetahDirectionSampler)
