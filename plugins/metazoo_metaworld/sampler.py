"""Meta-World ML1 (the paper's five tasks) and ML10 task samplers; the metric is the success rate.

Task sets (DESIGN §15): ML1-<task> trains on the 50 training goals of one env class and tests on its
50 test goals (drawn by Meta-World with ``seed`` and ``seed + 1``); ML10 trains on 50 goals of each
of its 10 training classes (one test environment per class) and tests on 50 goals of each of its 5
held-out classes. ``metaworld`` is imported only when a family is used, so that without it the
families are still listed and using one gives a one-line error that says how to install it.
"""

from __future__ import annotations

from types import ModuleType
from typing import ClassVar

from metazoo.errors import ConfigError
from metazoo.interfaces import ActionKind, Task, TaskDistribution, TaskEnv, TaskSampler, TaskSets
from metazoo_metaworld.config import MetaWorldConfig

INSTALL_HINT = "pip install 'metazoo[metaworld]' (metaworld==3.1.1)"
ML1_TASKS = ("door-open", "basketball", "window-open", "pick-place", "button-press-topdown")


def _envs_module() -> ModuleType:
    """``metazoo_metaworld.envs``, or a ConfigError saying how to install Meta-World."""
    try:
        import metaworld  # noqa: F401 - checked on every call: the envs module may be cached

        from metazoo_metaworld import envs
    except ImportError:
        raise ConfigError(f"the Meta-World families need the metaworld package: {INSTALL_HINT}") from None
    return envs


class MetaWorldSampler(TaskSampler):
    """Base of the Meta-World families: ``benchmark`` names Meta-World's benchmark (an env name or ML10)."""

    config_model = MetaWorldConfig
    action_kinds = ("continuous",)
    metric = "success"
    benchmark: ClassVar[str] = ""

    @property
    def horizon(self) -> int:
        return self.config.horizon

    @property
    def benchmark_seed(self) -> int:
        seed = self.config.benchmark_seed
        return self.seed if seed is None else seed

    def version(self) -> str:
        return "metaworld-3.1.1"

    def _split(self, split: str) -> tuple[TaskDistribution, ...]:
        """One environment per Meta-World env class of ``split``, holding all its goals."""
        seed = self.benchmark_seed
        by_class = _envs_module().goals(self.benchmark, seed, split)
        return tuple(
            TaskDistribution(name=env_name, tasks=tuple(
                Task.of(self.name, env=env_name, split=split, goal=i, seed=seed) for i in range(len(tasks))
            ))
            for env_name, tasks in by_class.items()
        )

    def task_sets(self) -> TaskSets:
        return {"train": self._split("train"), "test": self._split("test")}

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return _envs_module().MetaWorldTaskEnv(self.benchmark, self.config.reward_function_version)


def _ml1(task: str) -> type[MetaWorldSampler]:
    """The sampler class of ML1 on ``task`` (Meta-World env ``<task>-v3``)."""
    doc = (f"Meta-World ML1 {task}: 50 train / 50 test goals of {task}-v3, goals hidden; 500 steps; "
           "success rate.")
    return type(f"ML1{task.title().replace('-', '')}Sampler", (MetaWorldSampler,), {
        "__doc__": doc, "__module__": __name__, "name": f"metaworld-ml1-{task}", "benchmark": f"{task}-v3",
    })


ML1_SAMPLERS: tuple[type[MetaWorldSampler], ...] = tuple(_ml1(t) for t in ML1_TASKS)


class ML10Sampler(MetaWorldSampler):
    """Meta-World ML10: 10 train classes x 50 goals, 5 held-out test classes x 50 goals; 500 steps; success rate."""

    name = "metaworld-ml10"
    benchmark = "ML10"
