"""The plugin module the ``metazoo`` entry point names: one function per registration hook used."""

from pathlib import Path

from metazoo import hookimpl
from metazoo_example.family import GoalOneD
from metazoo_example.method import ContextMean


@hookimpl
def register_methods(register):
    register(ContextMean)


@hookimpl
def register_task_samplers(register):
    register(GoalOneD)


@hookimpl
def register_config_roots(register):
    # configs/families/goal-1d.yaml: the budgets of the cpu and paper presets on this family.
    register(Path(__file__).parent / "configs")
