"""The per-step observation path written in place (``HistoryBuffer``, ``ARMObservation``, ``WindowObservation``)
gives exactly the observations of histories kept as plain lists, across episode and trial boundaries."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch
from metazoo_emerald.config import EmeraldConfig
from metazoo_emerald.networks import EmeraldARM
from stable_baselines3.common.vec_env import VecEnvWrapper

from metazoo import plugins
from metazoo.envs import ARMObservation, HistoryVecEnv, make_vec_env, spec_of
from metazoo.history import transition_rows
from metazoo.interfaces import EnvSpec
from metazoo.sequences import WindowObservation

N_ENVS, LENGTH, STEPS = 3, 6, 160


class ListHistory:
    """Each env's transitions since its last reset, as a list; windows are its last ``length`` rows."""

    def __init__(self, num_envs: int, length: int, spec: EnvSpec) -> None:
        self.spec, self.length = spec, length
        self.rows: list[list[np.ndarray]] = [[] for _ in range(num_envs)]

    def push(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray) -> None:
        for i, row in enumerate(transition_rows(obs, actions, rewards, next_obs, self.spec)):
            self.rows[i].append(row)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        window = np.zeros((len(self.rows), self.length, self.spec.transition_dim), dtype=np.float32)
        mask = np.zeros((len(self.rows), self.length), dtype=np.float32)
        for i, rows in enumerate(self.rows):
            last = rows[-self.length:]
            if last:
                window[i, : len(last)] = np.stack(last)
                mask[i, : len(last)] = 1.0
        return window, mask


class Recorder(VecEnvWrapper):
    """Keeps the raw observations and terminal observations of the env below the history wrapper."""

    def reset(self) -> np.ndarray:
        self.obs = np.array(self.venv.reset())
        return self.obs.copy()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.obs = np.array(obs)
        self.terminal = {int(i): np.array(infos[i]["terminal_observation"]) for i in np.flatnonzero(dones)}
        return obs, rewards, dones, infos


Expected = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def _check_run(make: Callable[[Recorder], HistoryVecEnv], expected: Expected, *, reset_on: str,
               episodes_per_trial: int) -> tuple[int, int]:
    """Step the wrapper with random actions: every observation, terminal ones too, must equal ``expected(raw
    observations, window, mask)`` of a ``ListHistory`` kept alongside. Returns (episode ends, trial ends)."""
    family = plugins.registry().get("task_sampler", "cartpole")
    sampler = family(family.config_model())
    spec = spec_of(sampler, "continuous")
    raw = Recorder(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=N_ENVS, action_kind="continuous",
                                episodes_per_trial=episodes_per_trial, seed=2))
    venv = make(raw)
    history = ListHistory(N_ENVS, LENGTH, spec)
    obs = venv.reset()
    assert np.array_equal(obs, expected(raw.obs, *history.window()))
    rng = np.random.default_rng(0)
    episodes = trials = 0
    for _ in range(STEPS):
        before = raw.obs
        actions = rng.uniform(-1, 1, size=(N_ENVS, 1)).astype(np.float32)
        obs, rewards, dones, infos = venv.step(actions)
        after = raw.obs.copy()
        for i, terminal in raw.terminal.items():
            after[i] = terminal
        history.push(before, actions, rewards, after)
        final = expected(after, *history.window())  # before any history is emptied, as the wrapper does
        for i in np.flatnonzero(dones):
            assert np.array_equal(infos[i]["terminal_observation"], final[i])
            episodes, trials = episodes + 1, trials + int(infos[i]["trial_done"])
            if reset_on == "episode" or infos[i]["trial_done"]:
                history.rows[i] = []
        assert np.array_equal(obs, expected(raw.obs, *history.window()))
    return episodes, trials


@pytest.mark.parametrize(("reset_on", "episodes_per_trial"), [("trial", 2), ("episode", 2)])
def test_emerald_observation_is_the_arm_of_the_list_history(reset_on, episodes_per_trial):
    torch.manual_seed(0)
    family = plugins.registry().get("task_sampler", "cartpole")
    spec = spec_of(family(family.config_model()), "continuous")
    arm = EmeraldARM(EmeraldConfig(history_length=LENGTH), spec=spec).eval()

    @torch.no_grad()
    def expected(raw: np.ndarray, window: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return arm.represent(torch.as_tensor(raw), torch.as_tensor(window), torch.as_tensor(mask)).numpy()

    episodes, trials = _check_run(lambda venv: ARMObservation(venv, arm, spec, length=LENGTH, reset_on=reset_on),
                                  expected, reset_on=reset_on, episodes_per_trial=episodes_per_trial)
    assert episodes >= 6 and 0 < trials < episodes  # boundaries of both kinds, and full windows in between


@pytest.mark.parametrize(("reset_on", "episodes_per_trial"), [("episode", 1), ("trial", 2), ("episode", 2)])
def test_stacked_observation_is_the_state_and_the_list_history(reset_on, episodes_per_trial):
    family = plugins.registry().get("task_sampler", "cartpole")
    spec = spec_of(family(family.config_model()), "continuous")

    def expected(raw: np.ndarray, window: np.ndarray, mask: np.ndarray) -> np.ndarray:
        return np.concatenate([raw, window.reshape(len(raw), -1), mask], axis=1).astype(np.float32)

    episodes, _ = _check_run(lambda venv: WindowObservation(venv, spec, length=LENGTH, reset_on=reset_on),
                             expected, reset_on=reset_on, episodes_per_trial=episodes_per_trial)
    assert episodes >= 6
