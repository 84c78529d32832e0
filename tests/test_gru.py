"""metazoo.gru: the hand-written GRU backward against autograd through nn.GRU."""

from __future__ import annotations

import pytest
import torch
from metazoo_agents.agent import SACAgent
from metazoo_rmf.config import RMFConfig
from metazoo_rmf.method import RMF
from torch import nn

from metazoo import recurrent
from metazoo.apps.testing import fake_spec, fake_vec_env, small_agent_config
from metazoo.gru import HAND_BACKWARD_STEPS, unroll
from metazoo.interfaces import AgentInfo


def _gru(inputs: int, hidden: int) -> nn.GRU:
    gru = nn.GRU(inputs, hidden, batch_first=True)
    for p in gru.parameters():  # non-zero biases, so that each one's gradient path is checked
        nn.init.normal_(p, std=0.5)
    return gru


@pytest.mark.parametrize("start", ["zero", "given"])
def test_unroll_gives_nn_grus_outputs_and_gradients(start):
    torch.manual_seed(0)
    gru = _gru(5, 7)
    x = torch.randn(3, 11, 5, requires_grad=True)
    h0 = torch.randn(3, 7, requires_grad=True) if start == "given" else None
    weights = torch.randn(3, 11, 7)  # a loss that weighs every hidden state differently
    mine = unroll(gru, x, h0)
    reference, _ = gru(x, None if h0 is None else h0[None])
    assert torch.allclose(mine, reference, atol=1e-6)
    params = [x, *gru.parameters(), *([] if h0 is None else [h0])]
    got = torch.autograd.grad((mine * weights).sum(), params)
    want = torch.autograd.grad((reference * weights).sum(), params)
    for g, w in zip(got, want, strict=True):
        assert torch.allclose(g, w, atol=1e-5), (g - w).abs().max()


def test_unroll_refuses_a_gru_it_does_not_implement():
    with pytest.raises(ValueError, match="one-layer"):
        unroll(nn.GRU(3, 4, num_layers=2, batch_first=True), torch.zeros(1, 2, 3))
    with pytest.raises(ValueError, match="batch-first"):
        unroll(nn.GRU(3, 4), torch.zeros(1, 2, 3))


def test_long_chunks_learn_through_the_hand_written_backward_with_nn_grus_numbers(monkeypatch):
    """RMF-RL's critic on chunks of at least ``HAND_BACKWARD_STEPS`` steps: the features and their gradients
    equal those through nn.GRU, and the actor's next-step request reuses that unroll."""
    torch.manual_seed(4)
    config = RMFConfig(sequence_length=HAND_BACKWARD_STEPS, burn_in=2, hidden_size=8, action_embedding=4,
                       reward_embedding=4, obs_embedding=4, episodes_per_trial=2)
    method = RMF(config, spec=fake_spec())
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2, episodes_per_trial=2), training=True)
    agent = SACAgent(small_agent_config(SACAgent, learning_starts=10_000, batch_size=32), venv, seed=0,
                     **method.agent_kwargs(AgentInfo.of(SACAgent)))
    agent.learn(80, method.callbacks())
    batch = agent.model.replay_buffer.sample(32)
    assert batch.observations.shape[1] >= HAND_BACKWARD_STEPS
    critic = agent.model.policy.critic.features_extractor
    calls = []
    monkeypatch.setattr(recurrent, "unroll", lambda *a: calls.append(1) or unroll(*a))
    features = critic(batch.observations)  # with grad: the hand-written backward
    assert calls == [1]
    params = list(critic.parameters())
    got = torch.autograd.grad(features.pow(2).sum(), params)

    p = critic.sequence.split(batch.observations)
    out, _ = critic.gru(critic.inputs(p.state, p.prev), p.hidden[:, critic.slot][None].contiguous())
    reference = critic.readout(out[p.loss], p.state[p.loss])
    assert torch.allclose(features, reference, atol=1e-5)
    want = torch.autograd.grad(reference.pow(2).sum(), params)
    for g, w in zip(got, want, strict=True):
        assert torch.allclose(g, w, atol=1e-4), (g - w).abs().max()

    actor = agent.model.policy.actor.features_extractor
    actor(batch.observations)
    with torch.no_grad():
        reused = actor(batch.next_observations)
        actor._kept = None
        fresh = actor(batch.next_observations)
    assert torch.allclose(reused, fresh, atol=1e-5)
