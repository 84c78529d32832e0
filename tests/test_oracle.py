"""The oracle reference: the policy sees the current task's standardised parameters, switched at trial boundaries."""

from __future__ import annotations

import numpy as np
import pytest
from metazoo_oracle.config import OracleConfig
from metazoo_oracle.method import Oracle, TaskScale
from metazoo_pointgoal.config import PointGoalConfig
from metazoo_pointgoal.sampler import PointGoalSampler, goal_task

from metazoo.apps.testing import check_method
from metazoo.envs import make_vec_env, spec_of
from metazoo.errors import ConfigError, IncompatibleError
from metazoo.interfaces import PretrainContext, Task, TaskDistribution

HORIZON = 3


def _oracle(sampler: PointGoalSampler) -> Oracle:
    oracle = Oracle(OracleConfig(), spec=spec_of(sampler, "continuous"))
    assert oracle.pretrain(PretrainContext(sampler, sampler.task_sets()["train"], budget=1000, seed=0)) == 0
    return oracle


def _expected(task: Task) -> np.ndarray:
    """Point-goal's training goals span x in [-1, 1] and y in [0, 1]: standardised, (x, 2y - 1)."""
    return np.array([task.values["goal_x"], 2 * task.values["goal_y"] - 1])


def test_oracle_passes_the_method_contract():
    check_method(Oracle, agent="sac")


def test_observation_carries_the_current_task_and_switches_at_trial_boundaries():
    sampler = PointGoalSampler(PointGoalConfig(horizon=HORIZON))
    schedules = [[goal_task(sampler.name, a) for a in (0.0, 90.0, 180.0)],
                 [goal_task(sampler.name, a) for a in (45.0, -27.0, 135.0)]]  # -27: y < 0 reads below -1, unclipped
    k = 2  # episodes per trial
    venv = _oracle(sampler).wrap_env(
        make_vec_env(sampler, sampler.task_sets()["train"], n_envs=2, action_kind="continuous",
                     episodes_per_trial=k, schedules=schedules, seed=0), training=True)
    assert venv.observation_space.shape == (4,)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    steps_per_trial = k * HORIZON
    for t in range(3 * steps_per_trial):
        for i, schedule in enumerate(schedules):
            np.testing.assert_allclose(obs[i, 2:], _expected(schedule[t // steps_per_trial]), atol=1e-6)
        positions = obs[:, :2].copy()
        obs, _, dones, infos = venv.step(rng.uniform(-1, 1, (2, 2)).astype(np.float32))
        for i in np.flatnonzero(dones):
            # The terminal observation belongs to the episode that ended: its task, its last position.
            final = infos[i]["terminal_observation"]
            np.testing.assert_allclose(final[2:], _expected(schedules[i][t // steps_per_trial]), atol=1e-6)
            assert np.abs(final[:2] - positions[i]).max() <= 0.1 + 1e-6
            np.testing.assert_array_equal(obs[i, :2], 0.0)  # the next episode starts at the origin


def test_scale_maps_the_training_range_to_minus_one_one():
    tasks = [Task.of("f", a=1.0, b=5.0, c=2), Task.of("f", a=3.0, b=5.0, c=4)]
    scale = TaskScale.of(tasks)
    np.testing.assert_allclose(scale.standardise(tasks[0]), [-1.0, 0.0, -1.0])
    np.testing.assert_allclose(scale.standardise(tasks[1]), [1.0, 0.0, 1.0])
    # b is constant over training: it reads 0 there and its plain offset elsewhere.
    np.testing.assert_allclose(scale.standardise(Task.of("f", a=4.0, b=6.5, c=3)), [2.0, 1.5, 0.0])
    with pytest.raises(ConfigError, match="not the training tasks'"):
        scale.standardise(Task.of("f", a=1.0))


def test_tasks_without_numeric_parameters_are_refused_in_one_line():
    sampler = PointGoalSampler(PointGoalConfig())
    oracle = Oracle(OracleConfig(), spec=spec_of(sampler, "continuous"))
    meta = TaskDistribution(name="door-open-v3", tasks=(
        Task.of("metaworld-ml1-door-open", env="door-open-v3", split="train", goal=0, seed=0),))
    with pytest.raises(IncompatibleError, match=r"family 'metaworld-ml1-door-open' has env='door-open-v3'") as exc:
        oracle.pretrain(PretrainContext(sampler, (meta,), budget=100, seed=0))
    assert "\n" not in str(exc.value)
    with pytest.raises(IncompatibleError, match="have none"):
        TaskScale.of([Task.of("f")])


def test_the_range_is_saved_with_the_method_and_needed_before_wrapping():
    sampler = PointGoalSampler(PointGoalConfig())
    trained = _oracle(sampler)
    fresh = Oracle(OracleConfig(), spec=spec_of(sampler, "continuous"))
    with pytest.raises(ConfigError, match="call pretrain"):
        fresh.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=1, action_kind="continuous"),
                       training=False)
    fresh.load_state_dict(trained.state_dict())
    assert fresh.scale == trained.scale == TaskScale(("goal_x", "goal_y"), (-1.0, 0.0), (1.0, 1.0))


def test_a_refused_family_leaves_no_run_folder(tmp_path):
    from metazoo.experiment import resolve
    from metazoo.train import Trainer

    meta = TaskDistribution(name="door-open-v3", tasks=(
        Task.of("metaworld-ml1-door-open", env="door-open-v3", split="train", goal=0, seed=0),))
    exp = resolve(method="oracle", agent="sac", family="point-goal")
    with pytest.raises(IncompatibleError, match="numeric task parameters"):
        Trainer.start(exp, tmp_path / "run", sets={"train": (meta,)})
    assert not (tmp_path / "run").exists()
