"""RMF-RL: separate recurrent actor and critic, the GRU's input sequence, the wiring into SAC / PPO."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import smoke_train
from metazoo_agents.agent import PPOAgent, SACAgent
from metazoo_rmf.config import RMFConfig
from metazoo_rmf.method import RMF

from metazoo.apps.testing import check_method, fake_spec, fake_vec_env, small_agent_config
from metazoo.interfaces import AgentInfo

SMALL = RMFConfig(sequence_length=5, hidden_size=8, action_embedding=4, reward_embedding=4, obs_embedding=4,
                  episodes_per_trial=1)


def _agent(agent_cls, method: RMF, **settings):
    extra = method.agent_kwargs(AgentInfo.of(agent_cls))
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=1, episodes_per_trial=method.episodes_per_trial),
                           training=True)
    return agent_cls(small_agent_config(agent_cls, **settings), venv, seed=0, **extra)


def _snapshot(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def test_sac_actor_loss_leaves_the_critic_gru_untouched_and_critic_loss_the_actor_gru():
    torch.manual_seed(0)
    agent = _agent(SACAgent, RMF(SMALL, spec=fake_spec()), learning_starts=1000)
    agent.learn(40)  # fills the replay buffer, no update yet
    model = agent.model
    actor_gru, critic_gru = model.actor.features_extractor.gru, model.critic.features_extractor.gru
    assert actor_gru is not critic_gru and model.critic_target.features_extractor.gru is not critic_gru
    batch = model.replay_buffer.sample(16)
    # SAC's actor loss, as stable-baselines3 computes it.
    actions, log_prob = model.actor.action_log_prob(batch.observations)
    q = torch.cat(model.critic(batch.observations, actions), dim=1).min(dim=1, keepdim=True).values
    ent_coef = torch.exp(model.log_ent_coef.detach()) if model.ent_coef_optimizer else model.ent_coef_tensor
    actor_loss = ent_coef * log_prob.reshape(-1, 1) - q
    critic_before, actor_before = _snapshot(critic_gru), _snapshot(actor_gru)
    model.policy.zero_grad(set_to_none=True)
    actor_loss.mean().backward()
    assert all(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in actor_gru.parameters())
    in_actor_optimizer = {id(p) for g in model.actor.optimizer.param_groups for p in g["params"]}
    assert not {id(p) for p in critic_gru.parameters()} & in_actor_optimizer
    model.actor.optimizer.step()
    assert all(torch.equal(a, b) for a, b in zip(critic_before, critic_gru.parameters(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(actor_before, actor_gru.parameters(), strict=True))
    # The critic loss, for its part, gives the actor's GRU no gradient at all.
    model.policy.zero_grad(set_to_none=True)
    current = model.critic(batch.observations, batch.actions)
    sum(((c - batch.rewards) ** 2).mean() for c in current).backward()
    assert all(p.grad is None for p in actor_gru.parameters())
    assert all(p.grad is not None for p in critic_gru.parameters())


def test_ppo_policy_loss_reaches_only_the_actor_gru_and_value_loss_only_the_critic_gru():
    method = RMF(SMALL, spec=fake_spec())
    policy = _agent(PPOAgent, method).model.policy
    obs = torch.as_tensor(method.wrap_env(fake_vec_env(n_envs=1), training=True).reset()).repeat(3, 1)
    actor_gru, critic_gru = policy.pi_features_extractor.gru, policy.vf_features_extractor.gru
    assert actor_gru is not critic_gru
    values, log_prob, _ = policy.evaluate_actions(obs, torch.zeros(3, 1))
    log_prob.sum().backward(retain_graph=True)
    assert all(p.grad is None for p in critic_gru.parameters())
    assert all(p.grad is not None for p in actor_gru.parameters())
    policy.zero_grad(set_to_none=True)
    values.sum().backward()
    assert all(p.grad is None for p in actor_gru.parameters())


def test_gru_reads_prev_action_prev_reward_and_observation_up_to_the_current_step():
    method = RMF(SMALL, spec=fake_spec())
    policy = _agent(PPOAgent, method).model.policy
    extractor = policy.pi_features_extractor
    venv = method.wrap_env(fake_vec_env(n_envs=1, seed=3), training=False)
    o, a_dim = method.spec.obs_dim, method.spec.action_dim
    obs = venv.reset()
    raw, acts, rews, state = [obs[0, :o]], [], [], None
    for t in range(3):
        _, state = policy.predict(obs, state, np.array([t == 0]))
        action = np.array([[0.2 * t - 0.3]], dtype=np.float32)
        obs, reward, _, _ = venv.step(action)
        raw.append(obs[0, :o])
        acts.append(action[0])
        rews.append(reward[0])
    _, state = policy.predict(obs, state, np.array([False]))
    seq_obs = torch.as_tensor(np.stack(raw))[None]  # o_0 .. o_3, the current one last
    prev_a = torch.as_tensor(np.vstack([np.zeros((1, a_dim)), *acts]), dtype=torch.float32)[None]
    prev_r = torch.as_tensor([0.0, *rews], dtype=torch.float32)[None, :, None]
    # The carried state: the GRU from a zero state over (0, 0, o_0), (a_0, r_0, o_1), ..., ending at o_3.
    with torch.no_grad():
        inputs = torch.cat([extractor.embed_action(prev_a), extractor.embed_reward(prev_r),
                            extractor.embed_obs(seq_obs)], dim=-1)
        _, h = extractor.gru(inputs)
        assert np.allclose(state[:, :SMALL.hidden_size], h[-1].numpy(), atol=1e-6)
        assert torch.allclose(extractor(torch.as_tensor(method.layout.with_hidden(obs, state)))[:, :8],
                              extractor.cell(inputs[:, -1], h[-1]), atol=1e-6)


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(RMF, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    results = smoke_train(tmp_path / "r", "rmf", agent, family, "method.sequence_length=4", "method.hidden_size=8",
                          "method.episodes_per_trial=1", learning_starts=200)
    assert results["env_steps"]["policy"] == 400 == results["env_steps"]["budget"]
