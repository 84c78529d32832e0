"""CaDM: its context at step t is a function of the episode's transitions before t only; its training
samples pair K past pairs with the M next transitions of the same episode; it runs through the CLI."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import smoke_train
from metazoo_cadm.config import CadmConfig
from metazoo_cadm.method import Cadm, ModelData

from metazoo import plugins
from metazoo.apps.testing import check_method
from metazoo.datasets import TransitionDataset
from metazoo.envs import make_vec_env, spec_of
from metazoo.interfaces import EnvSpec

SMALL = CadmConfig(context_hidden=[16, 8], dynamics_hidden=[16, 16], ensemble_size=2, offline_steps=200,
                   epochs=1, batch_size=16)


def _cartpole():
    family = plugins.registry().get("task_sampler", "cartpole")
    sampler = family(family.config_model())
    return sampler, spec_of(sampler, "continuous")


def test_context_at_step_t_uses_only_this_episodes_transitions_before_t():
    sampler, spec = _cartpole()
    method = Cadm(SMALL, spec=spec, seed=0)
    arm = method.arm
    torch.manual_seed(1)
    with torch.no_grad():  # non-trivial standardisation, so that a misplaced row changes the context
        arm.act_mean.fill_(0.3)
        arm.act_std.fill_(2.0)
    n_envs, k, o = 2, SMALL.history_length, spec.obs_dim
    venv = method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=n_envs,
                                        action_kind="continuous", seed=3), training=True)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    episode: list[list[np.ndarray]] = [[] for _ in range(n_envs)]  # (delta s, a) pairs of the current episode
    resets = checked = 0
    for _ in range(80):
        for i in range(n_envs):
            pairs = episode[i][-k:]
            window = np.zeros((1, k, o + 1), dtype=np.float32)
            mask = np.zeros((1, k), dtype=np.float32)
            if pairs:
                window[0, :len(pairs)] = np.stack(pairs)
                mask[0, :len(pairs)] = 1
            expected = arm.contexts(torch.as_tensor(window), torch.as_tensor(mask))[0, 0].detach().numpy()
            assert np.allclose(obs[i, o:], expected, atol=1e-5)
            checked += 1
        action = rng.uniform(-1, 1, size=(n_envs, 1)).astype(np.float32)
        new_obs, _, dones, infos = venv.step(action)
        for i in range(n_envs):
            final = infos[i]["terminal_observation"][:o] if dones[i] else new_obs[i, :o]
            episode[i].append(np.concatenate([final - obs[i, :o], action[i]]))
            if dones[i]:
                episode[i] = []
                resets += 1
                # the first context of an episode is the empty-history context, whatever came before
                empty = arm.contexts(torch.zeros(1, k, o + 1), torch.zeros(1, k))[0, 0].detach().numpy()
                assert np.allclose(new_obs[i, o:], empty, atol=1e-5)
        obs = new_obs
    assert resets >= 2 and checked == 160


def test_context_reads_raw_state_differences_and_standardised_actions():
    """CaDM's default history (`--state_diff 1`): delta s enters the encoder unscaled, the actions standardised."""
    spec = EnvSpec(obs_dim=3, action_dim=2, action_kind="continuous", horizon=50)
    arm = Cadm(SMALL, spec=spec, seed=0).arm
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(500, 3, generator=gen)
    actions = 4 * torch.rand(500, 2, generator=gen) + 1
    arm.set_normalisation(obs, actions, obs + 5 + 3 * torch.randn(500, 3, generator=gen))  # delta: mean 5, std 3
    assert torch.allclose(arm.delta_mean, torch.full((3,), 5.0), atol=0.5)  # the targets stay standardised
    k = SMALL.history_length
    pairs = torch.randn(4, k, 5, generator=gen)
    mask = (torch.arange(k)[None, :] < torch.tensor([[0], [3], [7], [k]])).float()
    rows = torch.cat([pairs[..., :3], (pairs[..., 3:] - arm.act_mean) / arm.act_std], dim=-1) * mask[..., None]
    expected = arm.context(rows.flatten(1).expand(SMALL.ensemble_size, -1, -1))
    torch.testing.assert_close(arm.contexts(pairs, mask), expected)


def test_discrete_actions_enter_one_hot_without_standardisation():
    spec = EnvSpec(obs_dim=2, action_dim=3, action_kind="discrete", horizon=50)
    arm = Cadm(SMALL, spec=spec, seed=0).arm
    obs = torch.randn(60, 2)
    arm.set_normalisation(obs, torch.eye(3)[torch.arange(60) % 3], obs + 1)
    assert arm.act_mean.tolist() == [0.0, 0.0, 0.0] and arm.act_std.tolist() == [1.0, 1.0, 1.0]
    assert arm.obs_std.min() > 0.5  # the states are still standardised


def test_training_samples_pair_past_window_with_next_m_transitions_of_the_same_episode():
    spec = EnvSpec(obs_dim=1, action_dim=1, action_kind="continuous", horizon=30)
    n = 30
    obs = np.arange(n, dtype=np.float32)[:, None]
    start = np.where(np.arange(n) < 12, 0, 12)  # two episodes: 0..11 and 12..29
    data = TransitionDataset(spec=spec, obs=obs, actions=10 * obs, rewards=np.zeros(n, dtype=np.float32),
                             next_obs=obs + 0.5, dones=np.zeros(n, dtype=bool), task=np.zeros(n, dtype=np.int64),
                             start=start)
    batch = ModelData(data, history=4, future=3).batch(np.array([[6, 11, 13]]))
    mask = batch["pairs_mask"][0].numpy()
    actions = batch["pairs"][0, :, :, 1].numpy()  # the pair's action column (10 x index)
    assert mask[0].tolist() == [1, 1, 1, 1] and actions[0].tolist() == [20, 30, 40, 50]  # steps 2..5, before 6
    assert mask[2].tolist() == [1, 0, 0, 0] and actions[2, 0] == 120  # step 12 only: 13's episode began at 12
    assert np.allclose(batch["pairs"][0, 0, :, 0].numpy(), 0.5)  # delta s
    assert batch["obs"][0, 0, :, 0].tolist() == [6, 7, 8]  # the M transitions from the start index on
    assert batch["future_mask"][0, 1].tolist() == [1, 0, 0]  # 12 and 13 belong to the next episode
    assert batch["future_mask"][0, 0].tolist() == [1, 1, 1]


def test_losses_are_forward_plus_half_backward_plus_l2_and_pretraining_freezes():
    sampler, spec = _cartpole()
    method = Cadm(SMALL.model_copy(update={"probabilistic": False}), spec=spec)
    n = 40
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, spec.obs_dim)).astype(np.float32)
    data = TransitionDataset(spec=spec, obs=obs, actions=rng.uniform(-1, 1, (n, 1)).astype(np.float32),
                             rewards=np.ones(n, dtype=np.float32), next_obs=obs + 0.1, dones=np.zeros(n, dtype=bool),
                             task=np.zeros(n, dtype=np.int64), start=np.zeros(n, dtype=np.int64))
    samples = ModelData(data, SMALL.history_length, SMALL.future_length)
    losses = method.arm.losses(samples.batch(np.arange(8).reshape(2, 4)))
    expected = losses["forward_mse"] + 0.5 * losses["backward"] + losses["l2"]
    assert torch.isclose(losses["total"], expected) and torch.isclose(losses["forward"], losses["forward_mse"])
    method.fit(data)
    assert not any(p.requires_grad for p in method.arm.parameters())


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(Cadm, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    results = smoke_train(tmp_path / "r", "cadm", agent, family, "method.offline_steps=200", "method.epochs=1",
                          "method.ensemble_size=2", "method.dynamics_hidden=[32,32]", total_steps=600)
    assert results["env_steps"]["offline"] == 200 and results["env_steps"]["total"] == 600
