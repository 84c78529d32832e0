"""Registers the point-goal task families."""

from metazoo import hookimpl
from metazoo_pointgoal.sampler import PointGoalSampler, PointGoalSparseSampler


@hookimpl
def register_task_samplers(register):
    register(PointGoalSampler)
    register(PointGoalSparseSampler)
