"""VI-HN: VariBAD's belief feeds the shared hypernetwork; the VAE is trained by the ELBO only; CLI smoke runs."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import run_smoke
from metazoo_rnnhn.networks import HyperActorCriticPolicy, HyperSACPolicy
from metazoo_varibad.method import BeliefReplayBuffer, VAECallback
from metazoo_varibad.normalise import BeliefNormalizer, BeliefStatsCallback
from metazoo_vihn.config import VIHNConfig
from metazoo_vihn.method import VIHN

from metazoo.apps.testing import check_method
from metazoo.interfaces import AgentInfo, EnvSpec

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
    assert ppo["policy_kwargs"] == {"state_dim": 3, "hyper_layers": [6],  # belief -> 25-d (here 6) embedding
                                    "features_extractor_class": BeliefNormalizer,
                                    "features_extractor_kwargs": {"state_dim": 3, "task_aware": True}}
    assert sac["policy_kwargs"] == ppo["policy_kwargs"]
    kinds = [type(cb) for cb in method.callbacks()]
    assert kinds.count(VAECallback) == 1 and kinds.count(BeliefStatsCallback) == 1  # statistics folded in once


def _policy(on_policy: bool):
    """A VI-HN method and the hypernetwork policy its agent kwargs build (PPO or SAC), with [8] base layers."""
    method = VIHN(SMALL, spec=SPEC)
    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(3 + 2 * SMALL.latent_dim,), dtype=np.float32)
    kwargs = method.agent_kwargs(AgentInfo("ppo" if on_policy else "sac", on_policy, ("continuous",)))
    policy_cls = HyperActorCriticPolicy if on_policy else HyperSACPolicy
    return method, policy_cls(obs_space, gym.spaces.Box(-1, 1, (1,)), lambda _: 1e-3, net_arch=[8],
                              **kwargs["policy_kwargs"])


def test_policy_on_the_belief_is_the_same_for_every_belief_at_init_and_rl_loss_leaves_the_vae_alone():
    torch.manual_seed(0)
    method, policy = _policy(on_policy=True)
    obs = torch.randn(2, 3 + 2 * SMALL.latent_dim)
    obs[1, :3] = obs[0, :3]
    mean = policy.get_distribution(obs).distribution.mean
    assert torch.allclose(mean[0], mean[1])
    vae_params = {id(p) for p in method.vae.parameters()}
    assert not any(id(p) in vae_params for p in policy.parameters())  # the RL loss cannot train the encoder


def test_belief_is_standardised_by_running_statistics_then_embedded_by_linear_and_tanh():
    torch.manual_seed(1)
    _, policy = _policy(on_policy=True)
    normalizer = policy.features_extractor
    assert isinstance(normalizer, BeliefNormalizer)
    rng = np.random.default_rng(0)
    first, second = rng.normal(4.0, 3.0, size=(50, 6)), rng.normal(-1.0, 0.5, size=(70, 6))
    normalizer.update(first)
    normalizer.update(second)
    both = np.concatenate([first, second])
    count = 1e-4 + len(both)  # the original's RunningMeanStd starts from (0, 1) with a count of 1e-4
    mean = (1e-4 * 0.0 + both.sum(0)) / count
    var = (1e-4 * 1.0 + ((both - both.mean(0)) ** 2).sum(0) + (both.mean(0)) ** 2 * 1e-4 * len(both) / count) / count
    assert np.allclose(normalizer.belief_mean.numpy(), mean, atol=1e-4)
    assert np.allclose(normalizer.belief_var.numpy(), var, rtol=1e-3)
    obs = torch.as_tensor(np.concatenate([rng.normal(size=(4, 3)), both[:4]], axis=1), dtype=torch.float32)
    features = normalizer(obs)
    expected = (both[:4] - mean) / np.sqrt(var + 1e-8)
    assert torch.equal(features[:, :3], obs[:, :3]) and np.allclose(features[:, 3:].numpy(), expected, atol=1e-4)
    trunk = policy.mlp_extractor.policy_net.net.trunk
    assert [type(m) for m in trunk] == [torch.nn.Linear, torch.nn.Tanh] and trunk[0].out_features == 6
    assert any(k.endswith("belief_mean") for k in policy.state_dict())  # saved with the policy


def test_stats_callback_updates_every_normaliser_of_a_sac_policy():
    _, policy = _policy(on_policy=False)
    callback = BeliefStatsCallback(3)
    callback.model = SimpleNamespace(policy=policy)
    obs = np.random.default_rng(1).normal(2.0, 1.0, size=(20, 2, 3 + 2 * SMALL.latent_dim)).astype(np.float32)
    for step in obs:
        callback.locals = {"new_obs": step}
        callback._on_step()
    callback._on_rollout_end()
    normalizers = [m for m in policy.modules() if isinstance(m, BeliefNormalizer)]
    assert len(normalizers) == 3  # actor, critic, critic target
    beliefs = obs.reshape(40, -1)[:, 3:]
    for n in normalizers:
        assert np.allclose(n.belief_mean.numpy(), beliefs.sum(0) / (40 + 1e-4), atol=1e-4)


@pytest.mark.parametrize("on_policy", [True, False])
def test_the_task_blind_probe_gives_every_belief_the_same_policy_after_training_too(on_policy):
    torch.manual_seed(2)
    method = VIHN(SMALL.model_copy(update={"task_aware": False}), spec=SPEC)
    obs_space = gym.spaces.Box(-np.inf, np.inf, shape=(3 + 2 * SMALL.latent_dim,), dtype=np.float32)
    kwargs = method.agent_kwargs(AgentInfo("ppo" if on_policy else "sac", on_policy, ("continuous",)))
    policy_cls = HyperActorCriticPolicy if on_policy else HyperSACPolicy
    policy = policy_cls(obs_space, gym.spaces.Box(-1, 1, (1,)), lambda _: 1e-3, net_arch=[8],
                        **kwargs["policy_kwargs"])
    with torch.no_grad():  # as after training: heads that do read the embedding
        for p in policy.parameters():
            p.add_(0.5 * torch.randn_like(p))
    obs = torch.randn(2, 3 + 2 * SMALL.latent_dim)
    obs[1, :3] = obs[0, :3]
    actions = policy._predict(obs, deterministic=True)
    assert torch.equal(actions[0], actions[1])
    aware = VIHN(SMALL, spec=SPEC).agent_kwargs(AgentInfo("ppo", True, ("continuous",)))
    seen = policy_cls(obs_space, gym.spaces.Box(-1, 1, (1,)), lambda _: 1e-3, net_arch=[8], **aware["policy_kwargs"])
    seen.load_state_dict(policy.state_dict())
    assert not torch.equal(*seen._predict(obs, deterministic=True))  # the same weights, reading the belief


def test_the_clock_probe_gives_the_policy_the_step_in_the_trial_while_the_vae_still_sees_the_trial():
    from metazoo import plugins
    from metazoo.envs import make_vec_env, spec_of
    from metazoo.errors import ConfigError

    cls = plugins.registry().get("task_sampler", "pendulum")
    sampler = cls(cls.config_model())
    spec = spec_of(sampler, "continuous")
    method = VIHN(SMALL.model_copy(update={"task_aware": False, "blind_input": "clock", "episodes_per_trial": 2}),
                  spec=spec)
    venv = method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=1, action_kind="continuous",
                                        episodes_per_trial=2, seed=0), training=True)
    trial = 2 * sampler.horizon
    obs = venv.reset()
    assert np.all(obs[0, 3:] == 0.0)
    for t in range(trial + 3):
        obs, _, _, _ = venv.step(np.zeros((1, 1), dtype=np.float32))
        assert np.allclose(obs[0, 3:], ((t + 1) % trial) / trial)  # back to 0 at the next trial
    assert len(method.store) == 1  # the finished trial went to the VAE's buffer, as without the probe
    ppo = method.agent_kwargs(AgentInfo("ppo", True, ("continuous",)))
    assert ppo["policy_kwargs"]["features_extractor_kwargs"]["task_aware"]  # the clock columns are read
    with pytest.raises(ConfigError, match="PPO only"):
        method.agent_kwargs(AgentInfo("sac", False, ("continuous",)))


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(VIHN, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    run_smoke(tmp_path, "vi-hn", agent, family)
