"""Registers the Meta-World task families (ML1 on the paper's five tasks, and ML10).

Importing this module does not import ``metaworld``: the families are listed without it.
"""

from metazoo import hookimpl
from metazoo_metaworld.sampler import ML1_SAMPLERS, ML10Sampler


@hookimpl
def register_task_samplers(register):
    for sampler in ML1_SAMPLERS:
        register(sampler)
    register(ML10Sampler)
