"""Every agent stops at its budget: PPO cuts its last rollout, SAC its last collection, so that every method
gets the same number of transitions (issue: ``total_steps=3000`` used to give PPO 4096 policy steps)."""

from __future__ import annotations

from conftest import smoke_train
from metazoo_agents.agent import PPOAgent, SACAgent

from metazoo.apps.testing import fake_vec_env, small_agent_config


def test_ppo_cuts_its_last_rollout_and_learns_from_it():
    config = small_agent_config(PPOAgent, n_envs=4, n_steps=16, batch_size=16, n_epochs=2)
    agent = PPOAgent(config, fake_vec_env("continuous", n_envs=4), seed=0)
    agent.learn(150)  # two rollouts of 4 x 16, then one of 4 x 5; SB3's PPO would take 192
    assert agent.num_timesteps == 148
    assert agent.model._n_updates == 3 * config.n_epochs  # the short rollout is trained on, not dropped
    agent.learn(150)  # full rollouts again after a short one
    assert agent.num_timesteps == 296 and agent.model._n_updates == 6 * config.n_epochs


def test_ppo_takes_nothing_when_fewer_transitions_than_envs_are_left():
    agent = PPOAgent(small_agent_config(PPOAgent, n_envs=4, n_steps=16), fake_vec_env("continuous", n_envs=4), seed=0)
    agent.learn(3)
    assert agent.num_timesteps == 0


def test_sac_cuts_its_last_collection():
    config = small_agent_config(SACAgent, n_envs=2, train_freq=3, learning_starts=0, batch_size=8)
    agent = SACAgent(config, fake_vec_env("continuous", n_envs=2), seed=0)
    agent.learn(31)  # five collections of 2 x 3; the half vector step left is not taken
    assert agent.num_timesteps == 30
    agent.learn(10)  # one collection of 2 x 3, then one cut to 2 x 2
    assert agent.num_timesteps == 40


def test_ppo_policy_steps_stay_within_total_steps_and_results_report_the_budget(tmp_path):
    results = smoke_train(tmp_path / "r", "none", "ppo", "pendulum", "agent.n_envs=4", total_steps=301)
    steps = results["env_steps"]
    assert steps["policy"] == 300 <= steps["budget"] == 301  # rollouts of 4 x 64: SB3 alone would take 512
    assert steps["total"] == steps["policy"]
