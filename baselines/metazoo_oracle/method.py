"""The oracle: the policy sees the state and the true parameters of the current task.

It is the upper reference of every table (CARL's visible-context setting, Benjamins et al., 2023),
not a meta-RL method: nothing is inferred. ``gap closed`` in ``metazoo report`` measures a method
between plain PPO / SAC (0 %) and this row (100 %).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo.errors import ConfigError, IncompatibleError
from metazoo.interfaces import EnvSpec, Method, PretrainContext, Task, TaskSets
from metazoo_oracle.config import OracleConfig


@dataclass(frozen=True)
class TaskScale:
    """Maps a task's numeric parameters to [-1, 1] over the training range: ``(v - mid) / half_width``.

    A parameter that is constant over the training tasks has a half width of 1, so it reads 0 on
    them and its offset elsewhere.
    """

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    @classmethod
    def of(cls, tasks: Iterable[Task]) -> TaskScale:
        """The range of every parameter over ``tasks``; a one-line refusal if one is not a number."""
        rows = [numeric_params(t) for t in tasks]
        if not rows or not rows[0]:
            raise IncompatibleError("method 'oracle' needs tasks with numeric parameters, but the training tasks "
                                    "have none; pick a family whose tasks are parameterised by numbers")
        names = tuple(sorted(rows[0]))
        values = np.array([[row[n] for n in names] for row in rows])
        return cls(names, tuple(values.min(axis=0).tolist()), tuple(values.max(axis=0).tolist()))

    def standardise(self, task: Task) -> np.ndarray:
        """The standardised parameters of ``task``, in the order of ``names``."""
        params = numeric_params(task)
        if set(params) != set(self.names):
            raise ConfigError(f"task {task} has parameters {sorted(params)}, not the training tasks' "
                              f"{list(self.names)}; evaluate the oracle on tasks of the family it was trained on")
        low, high = np.asarray(self.low), np.asarray(self.high)
        half = np.where(high > low, (high - low) / 2, 1.0)
        return (np.array([params[n] for n in self.names]) - (low + high) / 2) / half


def numeric_params(task: Task) -> dict[str, float]:
    """``task``'s parameters as floats, or a one-line refusal naming the first one that is not a number."""
    out: dict[str, float] = {}
    for key, value in task.params:
        if not isinstance(value, int | float):
            raise IncompatibleError(
                f"method 'oracle' needs numeric task parameters, but family {task.family!r} has "
                f"{key}={value!r}; run the oracle on a family whose tasks are numbers (e.g. pendulum, point-goal)")
        out[key] = float(value)
    return out


class TaskObservation(VecEnvWrapper):
    """Appends the standardised parameters of each env's current task to its observation.

    The parameters are read from the env after every step, so the first observation of a new trial
    (after the automatic reset) carries the new task, and each terminal observation the old one.
    """

    def __init__(self, venv: VecEnv, scale: TaskScale) -> None:
        size = int(np.prod(venv.observation_space.shape)) + len(scale.names)
        super().__init__(venv, observation_space=gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32))
        self.scale = scale
        self.params = np.zeros((venv.num_envs, len(scale.names)), dtype=np.float32)

    def _read_params(self) -> np.ndarray:
        tasks: Sequence[Task | None] = self.venv.get_attr("task")
        if any(t is None for t in tasks):
            raise ConfigError("the oracle's env has no task set; wrap a multi-task env (metazoo.envs.make_vec_env)")
        return np.stack([self.scale.standardise(t) for t in tasks]).astype(np.float32)

    def _join(self, obs: np.ndarray, params: np.ndarray) -> np.ndarray:
        flat = np.asarray(obs, dtype=np.float32).reshape(len(params), -1)
        return np.concatenate([flat, params], axis=1)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.params = self._read_params()
        return self._join(obs, self.params)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            final = infos[i].get("terminal_observation")
            if final is not None:
                infos[i]["terminal_observation"] = self._join(final[None], self.params[i : i + 1])[0]
        self.params = self._read_params()
        return self._join(obs, self.params), rewards, dones, infos


class Oracle(Method):
    """Reference, not meta-RL: the policy sees the state and the true task parameters, standardised.

    Observation: ``[s_t | standardised parameters of the current task]``. The training range comes
    from the training tasks in ``pretrain`` (no env steps) and is saved with the method.
    """

    name = "oracle"
    config_model = OracleConfig

    def __init__(self, config: OracleConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        self.scale: TaskScale | None = None

    @classmethod
    def check_tasks(cls, sets: TaskSets) -> None:
        for dists in sets.values():
            TaskScale.of(t for d in dists for t in d.tasks)

    def pretrain(self, ctx: PretrainContext) -> int:
        self.scale = TaskScale.of(t for d in ctx.train_tasks for t in d.tasks)
        return 0

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        if self.scale is None:
            raise ConfigError("the oracle does not know the training range yet; call pretrain(ctx) or "
                              "load_state_dict() before wrap_env()")
        return TaskObservation(venv, self.scale)

    def state_dict(self) -> dict[str, Any]:
        if self.scale is None:
            return {}
        return {"names": list(self.scale.names), "low": list(self.scale.low), "high": list(self.scale.high)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state:
            self.scale = TaskScale(tuple(state["names"]), tuple(state["low"]), tuple(state["high"]))
