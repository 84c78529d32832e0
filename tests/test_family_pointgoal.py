"""The point-goal families: rewards, goal sets, determinism, reference returns; and the slow per-method check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from metazoo_pointgoal.config import PointGoalConfig, PointGoalSparseConfig
from metazoo_pointgoal.envs import PointGoalEnv, goal_of
from metazoo_pointgoal.reference import blind_path, goals_at, oracle_path, oracle_returns, rewards
from metazoo_pointgoal.sampler import (
    EXTRAPOLATION_ANGLES,
    TEST_ANGLES,
    TRAIN_ANGLES,
    PointGoalSampler,
    PointGoalSparseSampler,
    goal_task,
)

from metazoo.apps.testing import check_task_sampler


def _env(degrees: float, goal_radius: float | None = None) -> PointGoalEnv:
    env = PointGoalEnv(goal_radius=goal_radius)
    env.set_task(goal_task("point-goal", degrees))
    env.reset(seed=0)
    return env


def test_families_pass_the_task_sampler_contract():
    check_task_sampler(PointGoalSampler)
    # A random walk from the origin never comes within 0.2 of a goal, so with PEARL's radius two tasks
    # would pay the same zeros; a radius over 1 lets the contract see the reward follow the task.
    check_task_sampler(PointGoalSparseSampler, PointGoalSparseConfig(goal_radius=1.5))


def test_dense_reward_is_minus_the_distance_after_a_clipped_move():
    env = _env(0.0)  # goal (1, 0)
    obs, reward, terminated, truncated, _ = env.step(np.array([1.0, 0.0]))
    np.testing.assert_allclose(obs, [0.1, 0.0], atol=1e-7)
    assert reward == pytest.approx(-0.9) and not terminated and not truncated
    obs, reward, *_ = env.step(np.array([7.0, -3.0]))  # clipped to [-1, 1] on each axis
    np.testing.assert_allclose(obs, [0.2, -0.1], atol=1e-7)
    assert reward == pytest.approx(-math.hypot(0.8, 0.1))


def test_sparse_reward_pays_one_minus_the_distance_within_the_radius_only():
    env = _env(90.0, goal_radius=0.2)  # goal (0, 1)
    paid = [env.step(np.array([0.0, 1.0]))[1] for _ in range(10)]
    assert paid[:7] == [0.0] * 7  # distances 0.9 ... 0.3
    assert paid[7] == pytest.approx(0.8)  # on the boundary, although 8 x 0.1 rounds to 0.7999999999999999
    assert paid[8] == pytest.approx(0.9) and paid[9] == pytest.approx(1.0)
    assert env.step(np.array([1.0, 0.0]))[1] == pytest.approx(0.9)  # 0.1 off to the side


def test_sparse_family_builds_the_sparse_env_with_its_radius():
    env = PointGoalSparseSampler(PointGoalSparseConfig(goal_radius=0.5)).make_env("continuous")
    env.set_task(goal_task("point-goal-sparse", 0.0))
    env.reset(seed=0)
    rewards_ = [env.step(np.array([1.0, 0.0]))[1] for _ in range(6)]
    assert rewards_[:4] == [0.0] * 4 and rewards_[5] == pytest.approx(0.6)


def test_goal_sets_lie_on_the_circle_and_test_angles_are_disjoint_from_training():
    sets = PointGoalSampler(PointGoalConfig()).task_sets()
    goals = {name: np.array([[t.values["goal_x"], t.values["goal_y"]] for d in dists for t in d.tasks])
             for name, dists in sets.items()}
    assert list(sets) == ["train", "test", "extrapolation"]
    assert [len(g) for g in goals.values()] == [21, 20, 10]
    for g in goals.values():
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-5)
    angles = {name: np.degrees(np.arctan2(g[:, 1], g[:, 0])) for name, g in goals.items()}
    assert angles["train"].min() == pytest.approx(0.0, abs=1e-4) and angles["train"].max() == pytest.approx(180.0)
    gaps = np.abs(angles["test"][:, None] - angles["train"][None, :]).min(axis=1)
    assert gaps.min() == pytest.approx(4.5, abs=1e-3)  # every test goal half-way between two training goals
    assert (goals["extrapolation"][:, 1] < 0).all()  # all outside the training arc (the upper half circle)


def test_task_sets_and_episodes_do_not_depend_on_the_seed():
    a, b = PointGoalSampler(PointGoalConfig(), seed=0), PointGoalSampler(PointGoalConfig(), seed=7)
    assert a.task_sets() == b.task_sets()
    actions = np.random.default_rng(3).uniform(-1.5, 1.5, (20, 2))
    runs = []
    for seed in (0, 1):
        env = _env(63.0)
        env.reset(seed=seed)
        runs.append([env.step(x)[:2] for x in actions])
    for (o1, r1), (o2, r2) in zip(*runs, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


@pytest.mark.parametrize("goal_radius", [None, 0.2])
def test_the_oracle_reference_is_what_the_env_pays_along_the_oracle_path(goal_radius):
    for degrees in (0.0, 27.0, 90.0, 153.0, -36.0):
        goal = goal_of(goal_task("point-goal", degrees))
        path = oracle_path(goal, 20, 0.1)
        env = _env(degrees, goal_radius)
        steps = np.diff(np.vstack([np.zeros(2), path]), axis=0) / 0.1
        paid = sum(env.step(s)[1] for s in steps)
        assert paid == pytest.approx(oracle_returns(goal[None], 20, 0.1, goal_radius)[0], abs=1e-5)


def test_the_dense_blind_optimum_beats_every_straight_path_to_a_point_of_the_axis():
    goals = goals_at(tuple(range(0, 181, 9)))
    blind = rewards(blind_path(goals, 20, 0.1, None), goals, None).sum(axis=1).mean()
    for y in np.linspace(0.0, 1.0, 21):
        straight = oracle_path(np.array([0.0, y]), 20, 0.1)
        assert blind >= rewards(straight, goals, None).sum(axis=1).mean() - 1e-6
    assert blind < oracle_returns(goals, 20, 0.1, None).mean() - 10  # knowing the goal is worth a lot


def test_probe_summary_reads_following_and_blind_end_points():
    from metazoo_pointgoal.probe import summarise

    test = goals_at(TEST_ANGLES)
    assert summarise(test, test) == pytest.approx({"follow": 1.0, "distance": 0.0, "radius": 1.0})
    blind = summarise(test, np.tile([0.0, 0.7], (len(test), 1)))
    assert blind["follow"] == pytest.approx(0.0, abs=1e-9) and blind["radius"] == pytest.approx(0.7)
    # The extrapolation goals straddle 180 degrees; a fixed end point must still read as blind.
    beyond = goals_at(EXTRAPOLATION_ANGLES)
    assert summarise(beyond, np.tile([0.0, 0.7], (len(beyond), 1)))["follow"] == pytest.approx(0.0, abs=1e-9)
    assert summarise(beyond, 0.5 * beyond)["follow"] == pytest.approx(1.0)


def test_probe_readout_scores_inputs_that_carry_the_goal_and_inputs_that_do_not():
    from metazoo_pointgoal.probe import readout_r2

    train, test = goals_at(TRAIN_ANGLES), goals_at(TEST_ANGLES)
    noise = np.random.default_rng(0).normal(size=(len(train), 3))
    carrying = readout_r2(np.hstack([train, noise]), train, np.hstack([test, noise[:20]]), test)
    blind = readout_r2(np.tile([0.0, 0.7], (len(train), 1)), train, np.tile([0.0, 0.7], (len(test), 1)), test)
    assert carrying > 0.9 and blind <= 0.0


def test_probe_groups_runs_by_method_with_mean_and_std():
    from metazoo_pointgoal.probe import by_method, markdown

    def row(method: str, follow: float) -> dict:
        return {"run": f"{method}-x", "method": method, "agent": "sac", "regime": "test", "episode": 1,
                "follow": follow, "distance": 0.5, "radius": 1.0, "readout": 0.0}

    grouped = by_method([row("a", 0.2), row("a", 0.4), row("b", 1.0)])
    assert [(g["method"], g["runs"]) for g in grouped] == [("a", 2), ("b", 1)]
    assert grouped[0]["follow"] == pytest.approx(0.3) and grouped[0]["follow_std"] == pytest.approx(math.sqrt(0.02))
    assert "| a | sac | 2 | test | 1 | 0.30 ± 0.14 |" in markdown([row("a", 0.2), row("a", 0.4)], "cmd", grouped=True)


@pytest.mark.parametrize("method", ["varibad", "rmf"])  # a belief in the observation; a carried GRU state
def test_probe_records_every_episode_of_a_trained_run(tmp_path, method):
    from conftest import smoke_train
    from metazoo_pointgoal.probe import probe_run

    smoke_train(tmp_path / "run", method, "sac", "point-goal")  # trials of 2 episodes
    rows = probe_run(tmp_path / "run", ("train", "test"))
    assert [(r["regime"], r["episode"]) for r in rows] == [("train", 1), ("train", 2), ("test", 1), ("test", 2)]
    assert all(np.isfinite([r["follow"], r["distance"], r["radius"], r["readout"]]).all() for r in rows)
    assert all(r["radius"] <= 20 * 0.1 * math.sqrt(2) + 1e-6 for r in rows)  # 20 steps of at most 0.1 per axis


def test_probe_refuses_a_missing_run_in_one_line(tmp_path, capsys):
    from metazoo_pointgoal.probe import main

    assert main([str(tmp_path / "absent")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "absent" in err


#: CaDM's and PPO-EP's encoders learn from the dynamics alone (CaDM reads (delta s, a) and predicts s';
#: PPO-EP's embedding is trained by its gain in a transition model), and point-goal's goals change only the
#: reward: by design these two cannot infer this family's task (docs/results.md, the point-goal section).
DYNAMICS_ONLY = pytest.mark.xfail(reason="infers dynamics, not rewards; point-goal varies the reward only",
                                  strict=False)
ZOO = ["oracle", "emerald", pytest.param("cadm", marks=DYNAMICS_ONLY), "varibad", "pearl", "rmf", "rnn-hn",
       "vi-hn", pytest.param("ep", marks=DYNAMICS_ONLY), "stacked"]
SEEDS = (0, 1, 2)


def _test_return(tmp_path_factory, method: str, seed: int) -> float:
    from metazoo.experiment import resolve
    from metazoo.progress import Progress
    from metazoo.train import Trainer

    exp = resolve(method=method, agent="sac", family="point-goal", preset="cpu", seed=seed)
    path = tmp_path_factory.mktemp(f"{method}-s{seed}") / "run"
    return Trainer.start(exp, path, Progress(enabled=False)).run()["regimes"]["test"]["mean"]


@pytest.fixture(scope="module")
def plain_sac(tmp_path_factory) -> float:
    return float(np.mean([_test_return(tmp_path_factory, "none", s) for s in SEEDS]))


@pytest.mark.slow
@pytest.mark.timeout(7200)
@pytest.mark.parametrize("method", ZOO)
def test_method_infers_the_goal_better_than_plain_sac(method, plain_sac, tmp_path_factory):
    """The functional check that a method infers the task: at the cpu preset, over 3 seeds."""
    mean = float(np.mean([_test_return(tmp_path_factory, method, s) for s in SEEDS]))
    assert mean > plain_sac, f"{method} (SAC) {mean:.2f} vs plain SAC {plain_sac:.2f} on point-goal's test goals"
