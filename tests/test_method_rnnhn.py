"""RNN-HN: Bias-HyperInit, generated networks in the PPO / SAC policies, end-to-end encoder, CLI smoke runs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import run_smoke
from metazoo_rnnhn.config import RNNHNConfig
from metazoo_rnnhn.method import RNNHN
from metazoo_rnnhn.networks import HyperActorCriticPolicy, HyperNetwork, HyperSACPolicy, RecurrentTaskEncoder
from torch import nn

from metazoo.apps.testing import check_method
from metazoo.interfaces import AgentInfo, EnvSpec
from metazoo.recurrent import CarryLayout, SequenceReplayBuffer, SequenceRolloutBuffer

SMALL = RNNHNConfig(sequence_length=6, hidden_size=16, task_embed_dim=5)


def test_hypernetwork_gives_the_same_base_network_for_any_embedding_at_init():
    torch.manual_seed(0)
    hn = HyperNetwork(3, 25, [8, 8], 2, trunk=[12])
    e1, e2 = torch.randn(1, 25), 5 * torch.randn(1, 25)
    for (w1, b1), (w2, b2) in zip(hn.base_parameters(e1), hn.base_parameters(e2), strict=True):
        assert torch.equal(w1, w2) and torch.equal(b1, b2)
    x = torch.randn(1, 3)
    assert torch.equal(hn(x, e1), hn(x, e2))
    weight, bias = hn.base_parameters(e1)[0]
    fresh = nn.Linear(3, 8)  # the generated layer is initialised like a plain one: |w| <= 1/sqrt(fan_in)
    assert weight.abs().max() <= 1 / np.sqrt(3) and weight.std() > 0.1 * fresh.weight.std()
    with torch.no_grad():  # once the heads learn, the embedding matters
        for head in hn.heads:
            head.weight.normal_()
    assert not torch.allclose(hn(x, e1), hn(x, e2))


@pytest.mark.parametrize("trunk", [(), (7,)])
def test_batched_generated_layers_equal_a_loop_of_plain_linear_layers(trunk):
    torch.manual_seed(1)
    hn = HyperNetwork(3, 4, [5], 2, activation=nn.Tanh, trunk=trunk)
    with torch.no_grad():
        for head in hn.heads:
            head.weight.normal_()
    x, e = torch.randn(6, 3), torch.randn(6, 4)
    (w1, b1), (w2, b2) = hn.base_parameters(e)
    loop = torch.stack([w2[i] @ torch.tanh(w1[i] @ x[i] + b1[i]) + b2[i] for i in range(6)])
    assert torch.allclose(hn(x, e), loop, atol=1e-5)


@pytest.mark.parametrize(("hidden", "width"), [([16, 3], 4), ([2, 30], 25)])
def test_both_contraction_orders_equal_per_sample_weights(hidden, width):
    torch.manual_seed(6)  # hidden layers wider and narrower than the embedding: both orders of _layer run
    hn = HyperNetwork(3, width, hidden, 2)
    with torch.no_grad():
        for head in hn.heads:
            head.weight.normal_()
    x, e = torch.randn(5, 3), torch.randn(5, width)
    h = x
    for k, (w, b) in enumerate(hn.base_parameters(e)):
        h = torch.bmm(w, h[:, :, None])[..., 0] + b
        h = torch.relu(h) if k < len(hidden) else h
    assert torch.allclose(hn(x, e), h, atol=1e-4, rtol=1e-4)


def test_frozen_generated_weights_keep_values_and_da_gradients_and_skip_the_heads():
    torch.manual_seed(5)
    hn = HyperNetwork(4, 6, [9, 30], 1)
    with torch.no_grad():
        for head in hn.heads:
            head.weight.normal_()
    x, e = torch.randn(7, 4, requires_grad=True), torch.randn(7, 6, requires_grad=True)
    free = hn(x, e)
    (grad_free,) = torch.autograd.grad(free.sum(), x)
    x2 = x.detach().clone().requires_grad_()
    frozen = hn(x2, e, frozen=True)
    frozen.sum().backward()
    assert torch.allclose(free, frozen) and torch.allclose(x2.grad, grad_free, atol=1e-5)
    assert e.grad is None and all(p.grad is None for p in hn.parameters())


def test_sac_actor_loss_q_values_use_frozen_heads_with_the_same_action_gradient():
    torch.manual_seed(7)
    obs_space, act_space = _spaces(3, 4)
    sac = HyperSACPolicy(obs_space, act_space, lambda _: 1e-3, net_arch=[8], state_dim=3)
    with torch.no_grad():
        for head in sac.critic.qf0.net.heads:
            head.weight.normal_()
    obs, actions = torch.randn(5, 7), torch.randn(5, 1, requires_grad=True)
    q_pi = sac.critic(obs, actions)[0]
    q_pi.sum().backward()
    assert all(p.grad is None for p in sac.critic.parameters())
    a2 = actions.detach().clone().requires_grad_()
    plain = sac.critic.qf0(torch.cat([sac.critic.extract_features(obs, sac.critic.features_extractor), a2], 1))
    plain.sum().backward()
    assert torch.allclose(q_pi, plain) and torch.allclose(actions.grad, a2.grad, atol=1e-6)
    assert any(p.grad is not None for p in sac.critic.qf0.parameters())


def _spaces(obs_dim: int, embed: int):
    return (gym.spaces.Box(-np.inf, np.inf, shape=(obs_dim + embed,), dtype=np.float32),
            gym.spaces.Box(-1, 1, shape=(1,), dtype=np.float32))


def test_ppo_and_sac_policies_ignore_the_embedding_at_init_and_have_no_plain_heads():
    torch.manual_seed(2)
    obs_space, act_space = _spaces(3, 4)
    obs = torch.randn(2, 7)
    obs[1, :3] = obs[0, :3]  # same state, different embeddings
    ppo = HyperActorCriticPolicy(obs_space, act_space, lambda _: 1e-3, net_arch=[8], state_dim=3)
    assert isinstance(ppo.action_net, nn.Identity) and isinstance(ppo.value_net, nn.Identity)
    dist = ppo.get_distribution(obs)
    assert torch.allclose(dist.distribution.mean[0], dist.distribution.mean[1])
    values = ppo.predict_values(obs)
    assert torch.allclose(values[0], values[1])
    sac = HyperSACPolicy(obs_space, act_space, lambda _: 1e-3, net_arch=[8], state_dim=3)
    mean, log_std, _ = sac.actor.get_action_dist_params(obs)
    assert torch.allclose(mean[0], mean[1]) and torch.allclose(log_std[0], log_std[1])
    q1, q2 = sac.critic(obs, torch.zeros(2, 1))
    assert torch.allclose(q1[0], q1[1]) and torch.allclose(q2[0], q2[1]) and not torch.allclose(q1, q2)
    assert not any(isinstance(m, nn.Linear) and m.in_features == 7 + 1 for m in sac.critic.modules())  # no plain Q


def _carry_obs(layout: CarryLayout, n: int, scale: float = 1.0) -> torch.Tensor:
    """Observations with a one-row window of random transitions and random hidden slots."""
    rows = scale * np.random.randn(n, 1, layout.window.row_dim)
    flat = layout.window.join(np.random.randn(n, layout.window.obs_dim), rows, np.ones((n, 1)))
    hidden = np.random.randn(n, layout.slots * layout.hidden).astype(np.float32)
    return torch.as_tensor(np.concatenate([flat, hidden], axis=1))


def test_rl_loss_reaches_the_recurrent_encoder_through_the_hypernetwork():
    torch.manual_seed(3)
    np.random.seed(3)
    spec = EnvSpec(obs_dim=3, action_dim=1, action_kind="continuous", horizon=10)
    layout = CarryLayout.of(spec, 1, 2, 8)
    policy = HyperActorCriticPolicy(layout.space(), gym.spaces.Box(-1, 1, (1,)), lambda _: 1e-3, net_arch=[8],
                                    state_dim=3, features_extractor_class=RecurrentTaskEncoder,
                                    features_extractor_kwargs={"spec": spec, "embed_dim": 5, "hidden_size": 8})
    obs = _carry_obs(layout, 2)
    with torch.no_grad():  # after some learning the heads are non-zero; at init the embedding gets no gradient
        for head in policy.mlp_extractor.policy_net.net.heads:
            head.weight.normal_(0, 0.1)
    _, log_prob, _ = policy.evaluate_actions(obs, torch.zeros(2, 1))
    log_prob.sum().backward()
    assert policy.features_extractor.rnn.gru.weight_hh_l0.grad.abs().sum() > 0
    assert policy.features_extractor.features_dim == 3 + 5


def test_task_embedding_is_a_tanh_of_the_gru_state_bounded_in_minus_one_one():
    torch.manual_seed(4)
    np.random.seed(4)
    spec = EnvSpec(obs_dim=3, action_dim=1, action_kind="continuous", horizon=10)
    layout = CarryLayout.of(spec, 1, 2, 8)
    encoder = RecurrentTaskEncoder(layout.space(), spec=spec, embed_dim=25, hidden_size=8)
    with torch.no_grad():
        encoder.embed.weight.mul_(50.0)  # pre-activations far outside (-1, 1)
        obs = _carry_obs(layout, 64, scale=3.0)
        state, prev, _ = layout.step(obs)
        hidden = encoder.cell(encoder.rnn.embed(prev), layout.hidden_part(obs)[:, 0])
        pre = encoder.embed(hidden)
        features = encoder(obs)
    embedding = features[:, 3:]
    assert pre.abs().max() > 5 and embedding.shape == (64, 25)
    assert embedding.abs().max() <= 1.0 and torch.allclose(embedding, torch.tanh(pre), atol=1e-6)
    assert torch.equal(features[:, :3], state)


def test_hypernetwork_trunk_is_tanh_as_the_originals_hidden_layers():
    hn = HyperNetwork(3, 4, [5], 2, trunk=[7])
    assert [type(m) for m in hn.trunk] == [nn.Linear, nn.Tanh]


def test_method_wiring_per_agent():
    spec = EnvSpec(obs_dim=3, action_dim=1, action_kind="continuous", horizon=10)
    method = RNNHN(SMALL, spec=spec)
    ppo = method.agent_kwargs(AgentInfo("ppo", True, ("continuous",)))
    sac = method.agent_kwargs(AgentInfo("sac", False, ("continuous",)))
    assert "replay_buffer_class" not in ppo["algo_kwargs"]
    assert issubclass(sac["algo_kwargs"]["policy"], HyperSACPolicy)
    assert sac["algo_kwargs"]["replay_buffer_class"] is SequenceReplayBuffer
    assert sac["algo_kwargs"]["replay_buffer_kwargs"]["chunk_length"] == SMALL.sequence_length
    assert ppo["algo_kwargs"]["rollout_buffer_class"] is SequenceRolloutBuffer
    assert issubclass(ppo["algo_kwargs"]["policy"], HyperActorCriticPolicy)


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(RNNHN, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    cheap = ["agent.train_freq=4"] if agent == "sac" else []  # three GRUs per SAC update: fewer updates
    run_smoke(tmp_path, "rnn-hn", agent, family, "method.sequence_length=4", "method.hidden_size=8", *cheap)
