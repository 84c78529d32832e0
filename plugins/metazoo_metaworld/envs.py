"""One Meta-World env per vector slot, switched between the benchmark's tasks by ``set_task``.

Meta-World's own vector envs (``gym.make_vec`` / ``make_ml_envs``) fix a task list per sub-env and
resample only inside their own wrappers; metazoo instead needs a single env whose task it chooses.
``MetaWorldTaskEnv`` holds one instance of each Meta-World env class it has been asked for (built
on first use) and forwards to the one of the current task. A metazoo ``Task`` names the Meta-World
task by ``(env, split, goal, seed)``; ``benchmark(...)`` rebuilds the package's benchmark for that
seed (cached per process) and ``set_task`` hands its ``metaworld.types.Task`` to the env.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import gymnasium as gym
import metaworld
import numpy as np

from metazoo.interfaces import Task, TaskEnv

OBS_DIM = 39  # hand (3) + gripper (1) + objects (14), the same for the previous frame, goal (3, zero)


@lru_cache(maxsize=8)
def benchmark(name: str, seed: int) -> metaworld.Benchmark:
    """Meta-World's benchmark object: ``metaworld.ML1(name, seed)`` for an env name, else ML10 / ML45.

    Built directly rather than through ``gym.make_vec("Meta-World/ML1-train")``, which in 3.1.1
    builds the test goals for either split.
    """
    if name in ("ML10", "ML25", "ML45"):
        return getattr(metaworld, name)(seed=seed)
    return metaworld.ML1(name, seed=seed)


@lru_cache(maxsize=8)
def goals(name: str, seed: int, split: str) -> dict[str, tuple[Any, ...]]:
    """Env name -> that class's Meta-World tasks of ``split``, in the benchmark's order."""
    bench = benchmark(name, seed)
    tasks = bench.train_tasks if split == "train" else bench.test_tasks
    out: dict[str, list[Any]] = {}
    for t in tasks:
        out.setdefault(t.env_name, []).append(t)
    return {k: tuple(v) for k, v in out.items()}


def env_classes(name: str, seed: int, split: str) -> dict[str, type]:
    bench = benchmark(name, seed)
    return dict(bench.train_classes if split == "train" else bench.test_classes)


class MetaWorldTaskEnv(TaskEnv):
    """A Meta-World env of benchmark ``name`` whose task (env class and goal) follows ``set_task``.

    Observations are Meta-World's 39 numbers with the goal zeroed (its ML setting); actions are
    4 numbers in [-1, 1]. ``info["success"]`` is Meta-World's, at every step.
    """

    metadata = {"render_modes": []}

    def __init__(self, name: str, reward_function_version: str = "v2") -> None:
        self.name = name
        self.reward_function_version = reward_function_version
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.envs: dict[str, Any] = {}
        self.active: Any = None
        self.env_seed: int | None = None

    def _env(self, env_name: str, split: str, seed: int) -> Any:
        if env_name not in self.envs:
            env = env_classes(self.name, seed, split)[env_name](reward_function_version=self.reward_function_version)
            if self.env_seed is not None:
                env.seed(self.env_seed)
            self.envs[env_name] = env
        return self.envs[env_name]

    def set_task(self, task: Task) -> None:
        v = task.values
        env_name, split, seed = str(v["env"]), str(v["split"]), int(v["seed"])
        env = self._env(env_name, split, seed)
        env.set_task(goals(self.name, seed, split)[env_name][int(v["goal"])])
        self.active = env
        self.task = task

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.active is None:
            raise RuntimeError("MetaWorldTaskEnv.reset before set_task; call set_task(task) first")
        if seed is not None:  # Meta-World ignores reset(seed=...); it seeds through env.seed
            self.env_seed = seed
            for env in self.envs.values():
                env.seed(seed)
        return self.active.reset()

    def step(self, action):
        obs, reward, terminated, truncated, info = self.active.step(np.asarray(action, dtype=np.float32))
        return obs, float(reward), bool(terminated), bool(truncated), info

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs.clear()
        self.active = None
