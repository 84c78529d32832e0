"""The training pipeline: determinism, resume, budgets, classic families."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from conftest import TINY

from metazoo import plugins
from metazoo.experiment import resolve
from metazoo.train import Trainer


def _metrics(run) -> list[dict]:
    return [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]


def _tiny(method: str, agent: str, family: str, seed: int = 0, **extra: str):
    overrides = [TINY[i + 1] for i in range(0, len(TINY), 2)]
    overrides += ["experiment.eval_every=300", "method.offline_steps=200", "method.epochs=2"] if method == "emerald" \
        else ["experiment.eval_every=300"]
    overrides += [f"{k}={v}" for k, v in extra.items()]
    return resolve(method=method, agent=agent, family=family, seed=seed, overrides=overrides)


@pytest.mark.parametrize("agent", ["sac", "ppo"])
def test_same_seed_gives_identical_metrics(tmp_path, agent):
    extra = {"agent.learning_starts": "100"} if agent == "sac" else {"agent.n_steps": "75"}
    runs = []
    for name in ("a", "b"):
        exp = _tiny("emerald", agent, "pendulum", **extra)
        Trainer.start(exp, tmp_path / name).run()
        runs.append(_metrics(tmp_path / name))
    assert runs[0] == runs[1]
    assert any(r.get("phase") == "eval" for r in runs[0])
    other = _tiny("emerald", agent, "pendulum", seed=1, **extra)
    Trainer.start(other, tmp_path / "c").run()
    assert _metrics(tmp_path / "c") != runs[0]


def test_resume_continues_from_the_latest_checkpoint(tmp_path):
    exp = resolve(method="none", agent="ppo", family="cartpole",
                  overrides=["experiment.total_steps=1024", "experiment.checkpoint_every=256",
                             "experiment.eval_every=100000", "experiment.eval_episodes=1", "agent.n_steps=64"])
    trainer = Trainer.start(exp, tmp_path / "run")
    trainer.pretrain()
    trainer.agent = trainer._build_agent()
    trainer.checkpoint()
    trainer.agent.learn(512)
    trainer.checkpoint()  # as if killed right after this checkpoint
    trainer.run_dir.unlock()  # a killed process's lock goes with it
    resumed = Trainer.resume(tmp_path / "run")
    assert resumed._restore() and resumed.agent.num_timesteps == 512
    resumed.run_dir.unlock()
    results = Trainer.resume(tmp_path / "run").run()
    assert results["env_steps"]["policy"] >= 1024
    assert json.loads((tmp_path / "run" / "results.json").read_text())["regimes"]["train"]["envs"]


def test_offline_transitions_count_against_the_total_budget(tmp_path):
    exp = _tiny("emerald", "ppo", "cartpole", **{"agent.n_steps": "50"})
    results = Trainer.start(exp, tmp_path / "run").run()
    steps = results["env_steps"]
    assert steps["offline"] == 200 and steps["policy"] >= 400 and steps["total"] == steps["offline"] + steps["policy"]
    # Both clocks are recorded; CPU time counts this process's threads, so it is not the wall time.
    assert results["wall_time_s"] > 0 and results["cpu_time_s"] > 0
    assert results["cpu_time_s"] <= results["wall_time_s"] * (os.cpu_count() or 1) + 0.5


def test_classic_task_sets_follow_the_paper():
    reg = plugins.registry()
    pend = reg.get("task_sampler", "pendulum")(reg.get("task_sampler", "pendulum").config_model()).task_sets()
    train = pend["train"][0]
    grid = [0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2, 1.25]
    assert len(train) == 121 and sorted({t.values["mass"] for t in train.tasks}) == grid
    pairs = {d.name: sorted({(t.values["mass"], t.values["length"]) for t in d.tasks}) for d in pend["extreme"]}
    assert sorted(pairs) == ["length=0.2/0.4,mass=1.6/1.8", "length=1.6/1.8,mass=0.2/0.4"]
    assert pairs["length=1.6/1.8,mass=0.2/0.4"] == [(0.2, 1.6), (0.2, 1.8), (0.4, 1.6), (0.4, 1.8)]
    assert [d.name for d in pend["moderate"]] == ["length=1.3/1.5,mass=0.5/0.7", "length=0.5/0.7,mass=1.3/1.5"]
    cart = reg.get("task_sampler", "cartpole")(reg.get("task_sampler", "cartpole").config_model()).task_sets()
    assert len(cart["train"][0]) == 11 * 5
    assert {(t.values["force"], t.values["length"]) for t in cart["extreme"][0].tasks} == {
        (2.0, 0.15), (2.0, 0.2), (2.5, 0.15), (2.5, 0.2)}
    train_ids = {t.id for t in cart["train"][0].tasks}
    assert not train_ids & {t.id for regime in ("moderate", "extreme") for d in cart[regime] for t in d.tasks}


def test_cartpole_recomputes_derived_physics_and_offers_continuous_force():
    from metazoo_classic.envs import VariedCartPole

    from metazoo.interfaces import Task

    env = VariedCartPole("continuous")
    env.set_task(Task.of("cartpole", force=15.0, length=0.8))
    assert env.polemass_length == pytest.approx(0.1 * 0.8)
    env.reset(seed=0)
    env.state = np.zeros(4)
    obs_full, *_ = env.step(np.array([1.0]))
    env.state = np.zeros(4)
    obs_half, *_ = env.step(np.array([0.5]))
    assert obs_full[1] == pytest.approx(2 * obs_half[1])  # cart acceleration is linear in the force
    assert env.action_space.shape == (1,)


def test_pendulum_bottom_start_hangs_down():
    from metazoo_classic.envs import VariedPendulum

    from metazoo.interfaces import Task

    env = VariedPendulum(start="bottom")
    env.set_task(Task.of("pendulum", mass=1.5, length=0.5))
    obs, _ = env.reset(seed=0)
    assert obs[0] < -0.99  # cos(theta) near -1: hanging down
    assert env.m == 1.5 and env.l == 0.5


def test_emerald_replay_memory_per_transition_does_not_grow_with_the_history(tmp_path):
    widths = []
    for length in (5, 100):
        exp = _tiny("emerald", "sac", "pendulum", **{"method.history_length": str(length),
                                                      "agent.buffer_size": "1000"})
        trainer = Trainer.start(exp, tmp_path / f"h{length}")
        trainer.pretrain()
        trainer.agent = trainer._build_agent()
        buffer = trainer.agent.model.replay_buffer
        widths.append(buffer.observations.nbytes + buffer.next_observations.nbytes)
    assert widths[0] == widths[1]
