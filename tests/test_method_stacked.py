"""Stacked: after an episode reset the window holds exactly that episode's last 10 transitions; the
policy input is [state | flattened window | mask]; it runs through the CLI with PPO and SAC."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import smoke_train
from metazoo_stacked.config import StackedConfig
from metazoo_stacked.method import Stacked
from metazoo_stacked.networks import StackedExtractor

from metazoo import plugins
from metazoo.apps.testing import check_method
from metazoo.envs import make_vec_env, spec_of
from metazoo.history import transition_rows
from metazoo.interfaces import AgentInfo
from metazoo.sequences import WindowReplayBuffer


def test_window_holds_exactly_the_last_10_transitions_of_the_episode_after_a_reset():
    family = plugins.registry().get("task_sampler", "cartpole")
    sampler = family(family.config_model())
    spec = spec_of(sampler, "continuous")
    method = Stacked(StackedConfig(), spec=spec)
    layout = method.layout
    assert layout.length == 10
    venv = method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=1, action_kind="continuous",
                                        seed=0), training=True)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    episode: list[np.ndarray] = []
    resets, full_after_reset = 0, 0
    for _ in range(150):
        _, window, mask = (t.numpy() for t in layout.split(torch.as_tensor(obs)))
        count = min(len(episode), 10)
        assert mask[0].tolist() == [1.0] * count + [0.0] * (10 - count)
        expected = np.stack(episode[-10:]) if episode else np.zeros((0, spec.transition_dim))
        assert np.allclose(window[0, :count], expected, atol=1e-6) and not window[0, count:].any()
        full_after_reset += int(resets > 0 and len(episode) > 10)
        action = rng.uniform(-1, 1, size=(1, 1)).astype(np.float32)
        new_obs, reward, done, info = venv.step(action)
        final = info[0]["terminal_observation"][None, :spec.obs_dim] if done[0] else new_obs[:, :spec.obs_dim]
        episode.append(transition_rows(obs[:, :spec.obs_dim], action, reward, final, spec)[0])
        if done[0]:
            episode, resets = [], resets + 1
        obs = new_obs
    assert resets >= 2 and full_after_reset > 0  # windows longer than 10 were seen in a later episode


def test_extractor_flattens_state_window_and_mask_and_sac_gets_the_window_replay_buffer():
    family = plugins.registry().get("task_sampler", "pendulum")
    spec = spec_of(family(family.config_model()), "continuous")
    method = Stacked(StackedConfig(history_length=3), spec=spec)
    layout = method.layout
    flat = torch.arange(layout.size, dtype=torch.float32)[None]
    out = StackedExtractor(layout.space(), layout=layout)(flat)
    assert torch.equal(out, flat)
    no_mask = StackedExtractor(layout.space(), layout=layout, include_mask=False)(flat)
    assert torch.equal(no_mask, flat[:, :-3])
    sac = method.agent_kwargs(AgentInfo("sac", False, ("continuous",)))
    assert sac["algo_kwargs"]["replay_buffer_class"] is WindowReplayBuffer
    assert "replay_buffer_class" not in method.agent_kwargs(AgentInfo("ppo", True, ("continuous",)))["algo_kwargs"]


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(Stacked, StackedConfig(history_length=4), agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    results = smoke_train(tmp_path / "r", "stacked", agent, family, "method.history_length=5")
    assert results["env_steps"]["policy"] == 400 == results["env_steps"]["budget"]
