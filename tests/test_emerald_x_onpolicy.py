"""benchmarks/emerald_x_onpolicy.py: EMERALD's x read on the states policies visit."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import load_benchmark
from metazoo_emerald.diagnose import MLPReadout, held_out_stretches, mlp_state_r2

from metazoo.errors import MetazooError
from metazoo.experiment import resolve
from metazoo.progress import Progress
from metazoo.train import Trainer


def test_held_out_stretches_do_not_credit_a_read_out_for_interpolating_along_trajectories():
    rng = np.random.default_rng(0)
    trajectories, steps = 2, 600
    noise, walks = rng.normal(size=(steps, trajectories, 1)), np.zeros((steps, trajectories, 1))
    for t in range(1, steps):  # slowly drifting states, like a trajectory's
        walks[t] = 0.995 * walks[t - 1] + noise[t]
    states = walks.reshape(-1, 1)
    step = np.repeat(np.arange(steps), trajectories)
    clock = np.c_[step / steps, np.tile(np.arange(trajectories), steps)]  # when and which walk: no state
    even = step % 2 == 0  # every other step of every walk
    by_row = MLPReadout(clock[even], states[even], seed=0).r2(clock[~even], states[~even])
    assert by_row[0] > 0.9  # neighbours on both sides: the clock looks like the state
    assert mlp_state_r2(clock, states, step, seed=0)[0] < 0.5  # stretches never seen: it does not
    assert mlp_state_r2(np.c_[states, clock], states, step, seed=0)[0] > 0.9  # an x that holds the state passes


def test_held_out_stretches_keep_both_sides_for_short_episodes():
    long = held_out_stretches(np.tile(np.arange(1000), 3))
    assert long[:100].all() and not long[100:200].any()
    short = held_out_stretches(np.tile(np.arange(20), 30))  # point-goal's 20-step episodes
    assert 0 < short.sum() < len(short)


def test_outside_counts_states_beyond_the_reference_range():
    probe = load_benchmark("emerald_x_onpolicy")
    reference = np.array([[0.0, -1.0], [1.0, 1.0], [0.5, 0.0]])
    states = np.array([[0.5, 0.0], [2.0, 0.0], [0.5, -3.0], [0.2, 0.2]])
    share, median = probe.outside(states, reference)
    assert share == pytest.approx(0.5)
    assert median > 0.0


@pytest.mark.filterwarnings("ignore")
def test_recorded_x_is_the_arm_encoding_of_the_state_recorded_with_it(tmp_path):
    probe = load_benchmark("emerald_x_onpolicy")
    tiny = ["experiment.total_steps=500", "experiment.eval_episodes=1", "experiment.eval_every=100000"]
    emerald = resolve(method="emerald", agent="sac", family="pendulum", preset="cpu", overrides=[
        *tiny, "method.offline_steps=200", "method.epochs=1", "method.task_aware=false"])
    Trainer.start(emerald, tmp_path / "emerald", Progress(enabled=False)).run()
    plain = resolve(method="none", agent="sac", family="pendulum", preset="cpu", overrides=tiny)
    Trainer.start(plain, tmp_path / "plain", Progress(enabled=False)).run()
    trainer = Trainer.resume(tmp_path / "emerald", Progress(enabled=False), lock=False)
    trainer.load_latest()
    reference = Trainer.resume(tmp_path / "plain", Progress(enabled=False), lock=False)
    reference.load_latest()
    probe.check_pair("emerald", trainer, "plain", reference)
    with pytest.raises(MetazooError, match="not an EMERALD run"):
        probe.check_pair("plain", reference, "plain", reference)
    with pytest.raises(MetazooError, match="pass a plain"):
        probe.check_pair("emerald", trainer, "emerald", trainer)
    arm = trainer.method.arm
    for actor, on_raw in ((trainer.agent, False), (reference.agent, True)):
        dist = trainer.sets["train"][0]
        rollouts = probe.rollout(trainer, actor, dist, on_raw=on_raw, seed=0)
        assert len(rollouts.states) == len(dist.tasks) * trainer.sampler.horizon
        states = torch.as_tensor(rollouts.states, dtype=torch.float32)
        with torch.no_grad():
            encoded = arm.psi(states, torch.zeros(len(states), arm.config.context_dim)).double().numpy()
        np.testing.assert_allclose(rollouts.x, encoded, atol=1e-5)  # z = 0: x is psi(s, 0) of the same step's s


def test_novelty_is_one_for_the_same_distribution_and_grows_with_a_shift_whatever_the_units():
    probe = load_benchmark("emerald_x_onpolicy")
    rng = np.random.default_rng(0)
    train, same = rng.normal(size=(6000, 3)), rng.normal(size=(3000, 3))
    assert 0.8 < probe.novelty(train, same, seed=0) < 1.25
    shifted = probe.novelty(train, same + 3.0, seed=0)
    assert shifted > 3 * probe.novelty(train, same + 0.5, seed=0) > 3
    scale = np.array([100.0, 0.01, 7.0])  # per-coordinate units do not change it
    assert probe.novelty(train * scale, (same + 3.0) * scale, seed=0) == pytest.approx(shifted, rel=1e-6)
