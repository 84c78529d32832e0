"""Multi-task envs: task switching at trial boundaries, and the vector envs methods wrap.

``MultiTaskEnv`` keeps one task for ``episodes_per_trial`` episodes, then draws the next one (from a
distribution, or from a fixed schedule at evaluation time). The step that ends a trial carries
``info["trial_done"] = True``, which is how history wrappers know when to forget.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from metazoo.history import HistoryBuffer
from metazoo.interfaces import ARM, ActionKind, EnvSpec, Task, TaskDistribution, TaskEnv, TaskSampler


class MultiTaskEnv(gym.Wrapper):
    """Draws a task at the start of every trial of ``episodes_per_trial`` episodes."""

    def __init__(
        self,
        env: gym.Env,
        distributions: Sequence[TaskDistribution],
        *,
        episodes_per_trial: int = 1,
        schedule: Sequence[Task] | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__(env)
        tasks = [t for d in distributions for t in d.tasks]
        if not tasks and not schedule:
            raise ValueError("a multi-task env needs at least one task")
        self.tasks = tasks
        self.schedule = list(schedule) if schedule else None
        self.episodes_per_trial = episodes_per_trial
        self.rng = np.random.default_rng(seed)
        self.trial = -1
        self.episode_in_trial = episodes_per_trial - 1
        self.success = False

    @property
    def task_env(self) -> TaskEnv:
        return self.env.unwrapped  # type: ignore[return-value]

    def _next_task(self) -> Task:
        if self.schedule is not None:
            return self.schedule[self.trial % len(self.schedule)]
        return self.tasks[int(self.rng.integers(len(self.tasks)))]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        # ``same_task``: start this episode again on the current task (for methods that probe the env
        # before the episode proper, e.g. PPO-EP); the trial and episode counters do not move.
        same_task = options.pop("same_task", False) and self.trial >= 0
        new_trial = options.pop("new_trial", False) or self.episode_in_trial + 1 >= self.episodes_per_trial
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        if same_task:
            pass
        elif new_trial:
            self.trial += 1
            self.episode_in_trial = 0
            self.task_env.set_task(self._next_task())
        else:
            self.episode_in_trial += 1
        self.success = False
        obs, info = self.env.reset(seed=seed, options=options or None)
        info.update(self._task_info())
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.success = self.success or bool(info.get("success", 0.0))
        if terminated or truncated:  # only here: SB3 deep-copies every step's infos
            info.update(self._task_info())
            info["trial_done"] = self.episode_in_trial + 1 >= self.episodes_per_trial
            info["episode_success"] = float(self.success)
        return obs, reward, terminated, truncated, info

    def _task_info(self) -> dict[str, Any]:
        return {"task": self.task_env.task.id if self.task_env.task else "", "episode_in_trial":
                self.episode_in_trial, "trial": self.trial}


def make_env(
    sampler: TaskSampler,
    distributions: Sequence[TaskDistribution],
    *,
    action_kind: ActionKind,
    episodes_per_trial: int = 1,
    schedule: Sequence[Task] | None = None,
    seed: int = 0,
) -> gym.Env:
    """One monitored multi-task env of ``sampler``'s family."""
    env = gym.wrappers.TimeLimit(sampler.make_env(action_kind), max_episode_steps=sampler.horizon)
    env = MultiTaskEnv(env, distributions, episodes_per_trial=episodes_per_trial, schedule=schedule, seed=seed)
    return Monitor(env)


def make_vec_env(
    sampler: TaskSampler,
    distributions: Sequence[TaskDistribution],
    *,
    n_envs: int,
    action_kind: ActionKind,
    episodes_per_trial: int = 1,
    schedules: Sequence[Sequence[Task]] | None = None,
    seed: int = 0,
) -> DummyVecEnv:
    """``n_envs`` multi-task envs in one process (each with its own task stream and seed)."""

    def factory(i: int):
        schedule = schedules[i] if schedules else None
        return lambda: make_env(
            sampler, distributions, action_kind=action_kind, episodes_per_trial=episodes_per_trial,
            schedule=schedule, seed=seed + 7919 * i,
        )

    venv = DummyVecEnv([factory(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv


def spec_of(sampler: TaskSampler, action_kind: ActionKind) -> EnvSpec:
    env = sampler.make_env(action_kind)
    try:
        return EnvSpec.of(env, sampler.horizon)
    finally:
        env.close()


class HistoryVecEnv(VecEnvWrapper):
    """A vector-env wrapper that keeps each env's history and rewrites observations from it.

    Subclasses set ``observation_space`` and implement ``observe(obs)``, which sees
    ``self.history`` holding the transitions *before* ``obs``. Histories reset at every episode
    (``reset_on="episode"``) or at every trial (``reset_on="trial"``).
    """

    def __init__(self, venv: VecEnv, spec: EnvSpec, *, length: int, reset_on: str = "trial",
                 observation_space: gym.Space | None = None) -> None:
        super().__init__(venv, observation_space=observation_space)
        if reset_on not in ("episode", "trial"):
            raise ValueError(f"reset_on must be 'episode' or 'trial', not {reset_on!r}")
        self.spec = spec
        self.reset_on = reset_on
        self.history = HistoryBuffer(venv.num_envs, length, spec)
        self._last_obs: np.ndarray | None = None
        self._actions: np.ndarray | None = None

    def observe(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> np.ndarray:
        self.unwrapped.set_options({"new_trial": True})
        obs = self.venv.reset()
        self.history.reset()
        self._last_obs = np.asarray(obs)
        return self.observe(self._last_obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        next_obs = np.array(obs, copy=True)
        done_idx = np.flatnonzero(dones)
        for i in done_idx:
            next_obs[i] = infos[i]["terminal_observation"]
        self.history.push(self._last_obs, self._actions, rewards, next_obs)
        if len(done_idx):
            final = self.observe(next_obs)
            forget = np.zeros(len(dones), dtype=bool)
            for i in done_idx:
                infos[i]["terminal_observation"] = final[i]
                forget[i] = self.reset_on == "episode" or infos[i].get("trial_done", True)
            self.history.reset(forget)
        self._last_obs = np.asarray(obs)
        return self.observe(self._last_obs), rewards, dones, infos


class ARMObservation(HistoryVecEnv):
    """Replaces each observation s_t by ``arm.represent(s_t, h_t)``, h_t the env's own past window.

    The pipeline of every method whose policy sees a frozen ARM's output (EMERALD's x_t, CaDM's
    [s_t, c_t]); all envs are encoded in one batched call per step.
    """

    def __init__(self, venv: VecEnv, arm: ARM, spec: EnvSpec, *, length: int, reset_on: str = "trial",
                 standardise: tuple[torch.Tensor, torch.Tensor] | None = None) -> None:
        space = gym.spaces.Box(-np.inf, np.inf, shape=(arm.output_dim,), dtype=np.float32)
        super().__init__(venv, spec, length=length, reset_on=reset_on, observation_space=space)
        self.arm = arm
        self.standardise = standardise  # (mean, std) of the ARM's output: the policy sees (out - mean) / std
        # Live views of the history's windows: every step reads them in place, without a copy.
        self._window = torch.from_numpy(self.history.rows)
        self._mask = torch.from_numpy(self.history.mask)

    @torch.no_grad()
    def observe(self, obs: np.ndarray) -> np.ndarray:
        s = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1))
        out = self.arm.represent(s, self._window, self._mask)
        if self.standardise is not None:
            out = (out - self.standardise[0]) / self.standardise[1]
        return out.numpy()
