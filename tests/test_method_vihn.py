"""VI-HN: VariBAD's belief feeds the shared hypernetwork; the VAE is trained by the ELBO only; CLI smoke runs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from metazoo_rnnhn.networks import HyperActorCriticPolicy, HyperSACPolicy
from metazoo_varibad.method import BeliefReplayBuffer, VAECallback
from metazoo_vihn.config import VIHNConfig
from metazoo_vihn.method import VIHN

from metazoo.interfaces import AgentInfo, EnvSpec
from metazoo.testing import check_method
from tests.test_method_varibad import run_smoke

SMALL = VIHNConfig(latent_dim=3, hidden_size=16, batch_trials=2, subsample_elbos=5, subsample_decodes=5,
                   update_every=16, task_embed_dim=6)
SPEC = EnvSpec(obs_dim=3, action_dim=1, action_kind="continuous", horizon=10)


def test_wiring_hypernetwork_policy_on_the_belief_and_varibad_buffer_for_sac():
    method = VIHN(SMALL, spec=SPEC)
    ppo = method.agent_kwargs(AgentInfo("ppo", True, ("continuous",)))
    sac = method.agent_kwargs(AgentInfo("sac", False, ("continuous",)))
    assert ppo["algo_kwargs"]["policy"] is HyperActorCriticPolicy
    assert sac["algo_kwargs"]["policy"] is HyperSACPolicy
    assert sac["algo_kwargs"]["replay_buffer_class"] is BeliefReplayBuffer
    assert ppo["policy_kwargs"] == {"state_dim": 3, "hyper_layers": [6]}  # belief -> 25-d (here 6) embedding
    assert any(isinstance(cb, VAECallback) for cb in method.callbacks())


def test_policy_on_the_belief_is_the_same_for_every_belief_at_init_and_rl_loss_leaves_the_vae_alone():
    torch.manual_seed(0)
    method = VIHN(SMALL, spec=SPEC)
    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(3 + 2 * SMALL.latent_dim,), dtype=np.float32)
    kwargs = method.agent_kwargs(AgentInfo("ppo", True, ("continuous",)))["policy_kwargs"]
    policy = HyperActorCriticPolicy(obs_space, gym.spaces.Box(-1, 1, (1,)), lambda _: 1e-3, net_arch=[8], **kwargs)
    obs = torch.randn(2, 3 + 2 * SMALL.latent_dim)
    obs[1, :3] = obs[0, :3]
    mean = policy.get_distribution(obs).distribution.mean
    assert torch.allclose(mean[0], mean[1])
    vae_params = {id(p) for p in method.vae.parameters()}
    assert not any(id(p) in vae_params for p in policy.parameters())  # the RL loss cannot train the encoder


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(VIHN, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    run_smoke(tmp_path, "vi-hn", agent, family)
