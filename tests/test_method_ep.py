"""PPO-EP: an episode's embedding comes from that episode's probing steps only and stays fixed for the
episode; the probing reward is the prediction gain; probing steps count against the budget; CLI runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import smoke_train
from metazoo_agents.agent import PPOAgent
from metazoo_ep.config import EpConfig
from metazoo_ep.method import Ep, ProbeBudget, ProbeCounter
from stable_baselines3.common.callbacks import BaseCallback

from metazoo import plugins
from metazoo.apps.testing import check_method, fake_vec_env, small_agent_config
from metazoo.envs import make_vec_env, spec_of
from metazoo.experiment import resolve
from metazoo.train import Trainer

SMALL = EpConfig(probe_hidden=[8], embedding_hidden=[16], model_hidden=[16], offline_steps=100,
                 probe_iterations=2, probe_batch=2, prediction_batch=8)


def _family(name: str):
    family = plugins.registry().get("task_sampler", name)
    sampler = family(family.config_model())
    return sampler, spec_of(sampler, "continuous")


def test_embedding_is_computed_from_this_episodes_probe_only_and_fixed_for_the_episode():
    sampler, spec = _family("cartpole")
    method = Ep(SMALL, spec=spec, seed=0)
    o, p = spec.obs_dim, SMALL.probe_steps
    venv = method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=2, action_kind="continuous",
                                        seed=4), training=True)
    obs = venv.reset()
    probed = [int(venv.probe_mask[i].sum()) for i in range(2)]
    rng = np.random.default_rng(0)
    episodes = 0

    def check_probe(i: int, embedding: np.ndarray) -> None:
        rows, mask = venv.probe_rows[i], venv.probe_mask[i]
        n = int(mask.sum())
        assert n == p  # a deterministic probe of a fresh CartPole does not drop the pole in 10 steps
        assert np.allclose(rows[1:n, :o], rows[:n - 1, o + 2:])  # one trajectory: s_{k+1} == s'_k
        actions, _ = method.probe_policy.act(torch.as_tensor(rows[:n, :o]), deterministic=True)
        assert np.allclose(rows[:n, o], actions[:, 0], atol=1e-6)  # taken by the probing policy
        expected = method.models.embed(torch.as_tensor(rows[None]), torch.as_tensor(mask[None]))[0].detach().numpy()
        assert np.allclose(embedding, expected, atol=1e-6)

    for i in range(2):
        check_probe(i, obs[i, o:])
    elapsed = [0, 0]
    for _ in range(120):
        before = obs[:, o:].copy()
        obs, _, dones, infos = venv.step(rng.uniform(-1, 1, size=(2, 1)).astype(np.float32))
        limits = venv.venv.get_attr("_elapsed_steps")
        for i in range(2):
            if dones[i]:
                assert np.allclose(infos[i]["terminal_observation"][o:], before[i])  # bootstraps with its own e
                check_probe(i, obs[i, o:])
                probed.append(int(venv.probe_mask[i].sum()))
                elapsed[i], episodes = 0, episodes + 1
            else:
                assert np.array_equal(obs[i, o:], before[i])  # fixed for the rest of the episode
                elapsed[i] += 1
            assert limits[i] == elapsed[i]  # after the probe the env was reset: the episode is whole
    assert episodes >= 3
    assert method.counter.steps == sum(probed)  # every probing step is counted against the budget


def test_probing_reward_is_vanilla_error_minus_embedding_model_error():
    _, spec = _family("pendulum")
    method = Ep(SMALL, spec=spec, seed=0)
    models = method.models
    with torch.no_grad():  # constant predictions: f0 -> 0, f -> 0.5 in standardised units (statistics 0 / 1)
        for net, bias in ((models.vanilla_model, 0.0), (models.epi_model, 0.5)):
            net[-1].weight.zero_()
            net[-1].bias.fill_(bias)
    n = 8
    obs = torch.randn(2, n, spec.obs_dim)
    delta = torch.stack([torch.ones(n, spec.obs_dim), torch.zeros(n, spec.obs_dim)])  # task 0 moves, task 1 not
    batch = {"obs": obs, "actions": torch.randn(2, n, 1), "next_obs": obs + delta}
    rows = torch.randn(2, SMALL.probe_steps, spec.transition_dim)
    mask = torch.ones(2, SMALL.probe_steps)
    epi, vanilla = models.prediction_errors(batch, models.embed(rows, mask))
    assert torch.allclose(vanilla, torch.tensor([1.0, 0.0])) and torch.allclose(epi, torch.tensor([0.25, 0.25]))
    states = torch.randn(2, 3, spec.obs_dim)
    actions = torch.tensor([[0.5], [-0.5]]).expand(2, 3).unsqueeze(-1)

    def log_prob() -> torch.Tensor:
        policy = method.probe_policy
        dist = torch.distributions.Normal(torch.tanh(policy.net(states)), policy.log_std.exp())
        return dist.log_prob(actions).sum(dim=(1, 2))

    before = log_prob().detach()
    metrics = method.update(rows, mask, log_prob(), batch)
    assert metrics["prediction_gain"] == pytest.approx(np.mean([1.0 - 0.25, 0.0 - 0.25]))
    change = log_prob().detach() - before
    assert change[0] - change[1] > 0  # REINFORCE makes the higher-gain probe (task 0) more likely


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(Ep, SMALL, agent=agent, steps=48)


class _OneProbePerStep(BaseCallback):
    """Stands in for the probing env: one probing step per vector step of the agent."""

    def __init__(self, counter: ProbeCounter) -> None:
        super().__init__()
        self.counter = counter

    def _on_step(self) -> bool:
        self.counter.steps += 1
        return True


def test_probing_steps_fill_the_budget_and_ppo_learns_from_every_rollout_it_collected():
    config = small_agent_config(PPOAgent, n_envs=4, n_steps=16, batch_size=16, n_epochs=2)
    agent = PPOAgent(config, fake_vec_env("continuous", n_envs=4), seed=0)
    counter = ProbeCounter()
    agent.learn(150, [_OneProbePerStep(counter), ProbeBudget(counter)])
    # rollout 1: 64 agent steps, 16 probes; rollout 2 is sized to (150 - 16 - 64) // 4 = 17 > 16 vector steps:
    # 128 + 32; then nothing fits. Stopping mid-rollout would leave the second rollout untrained.
    assert (agent.num_timesteps, counter.steps) == (128, 32)
    assert agent.model._n_updates == 2 * config.n_epochs
    counter_before = counter.steps
    agent.learn(50, [_OneProbePerStep(counter), ProbeBudget(counter)])  # earlier probes are not charged again
    assert agent.num_timesteps - 128 + counter.steps - counter_before >= 50


def test_a_resumed_run_charges_the_probes_before_its_checkpoint_once(tmp_path):
    exp = resolve(method="ep", agent="ppo", family="pendulum", overrides=[
        "experiment.total_steps=1500", "experiment.checkpoint_every=256", "experiment.eval_every=100000",
        "experiment.eval_episodes=1", "agent.n_envs=2", "agent.n_steps=64", "agent.batch_size=32",
        "agent.n_epochs=1", "agent.net_arch=[16]", "method.offline_steps=100", "method.probe_iterations=3",
        "method.probe_batch=2", "method.model_hidden=[16]"])
    trainer = Trainer.start(exp, tmp_path / "run")
    trainer.pretrain()
    trainer.agent = trainer._build_agent()
    trainer.agent.learn(640, trainer.method.callbacks())
    trainer.checkpoint()  # as if killed right after this checkpoint
    trainer.run_dir.unlock()
    before = trainer.method.counter.steps
    results = Trainer.resume(tmp_path / "run").run()
    steps = results["env_steps"]
    budget, used = 1500 - steps["offline"], steps["policy"] + steps["method"]
    assert steps["method"] > before > 0
    # a rollout of 2 x 64 steps holds at most one episode start (10 probing steps) per env: the overshoot.
    # A trainer that did not deduct the probes from before the checkpoint would pass the budget by them.
    assert budget <= used < budget + 2 * 10 + 1


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke_and_probing_steps_count_against_the_budget(tmp_path, agent, family):
    run = tmp_path / "r"
    results = smoke_train(run, "ep", agent, family, "method.offline_steps=100", "method.probe_iterations=3",
                          "method.probe_batch=2", "method.model_hidden=[16]", total_steps=800)
    steps = results["env_steps"]
    assert steps["offline"] == 100 + 3 * 2 * 10 or family == "cartpole"  # cartpole probes may end early
    latest = sorted((run / "checkpoints").glob("step-*"))[-1]
    probe_steps = torch.load(latest / "method.pt", weights_only=False)["probe_steps"]
    assert probe_steps > 0
    # agent steps + probing steps fill the policy budget; SAC passes it by at most one vector step and its
    # probe, PPO by at most the probes of its last rollout
    budget, used = 800 - steps["offline"], steps["policy"] + probe_steps
    assert budget <= used < budget + (11 if agent == "sac" else probe_steps)
    assert steps["method"] == probe_steps
