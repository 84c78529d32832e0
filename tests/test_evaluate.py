"""The evaluation protocol weights every task of a test environment equally (metazoo.evaluate)."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from metazoo import plugins
from metazoo.apps.testing import FakeTaskSampler, fake_spec
from metazoo.evaluate import evaluate_distribution, trial_schedule


@pytest.mark.parametrize(("n_tasks", "episodes", "k", "trials"), [
    (4, 10, 1, 12), (4, 10, 2, 8), (4, 8, 1, 8), (4, 1, 1, 1), (4, 4, 2, 2), (121, 10, 1, 10),
    (2, 3, 3, 1), (2, 7, 3, 4),
])
def test_every_task_of_an_environment_gets_the_same_number_of_trials(n_tasks, episodes, k, trials):
    schedule = trial_schedule(n_tasks, episodes, k, np.random.default_rng(0))
    counts = collections.Counter(schedule)
    assert len(schedule) == trials
    assert len(set(counts.values())) == 1  # equal weights
    assert len(schedule) * k >= episodes  # never fewer episodes than asked for
    assert len(counts) == min(n_tasks, trials)  # distinct tasks when there are fewer trials than tasks


def test_trial_schedule_refuses_an_empty_evaluation():
    with pytest.raises(ValueError, match="at least one"):
        trial_schedule(4, 0, 1, np.random.default_rng(0))


class ZeroAgent:
    """Zero actions, so every episode runs to the horizon."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(obs), 1), dtype=np.float32), state


@pytest.mark.parametrize("k", [1, 2])
def test_evaluation_counts_every_episode_of_every_trial_with_equal_task_weights(k):
    sampler = FakeTaskSampler()
    method_cls = plugins.registry().get("method", "stacked")
    method = method_cls(method_cls.config_model(episodes_per_trial=k), spec=fake_spec("continuous"))
    (dist,) = sampler.task_sets()["train"]  # four tasks
    result = evaluate_distribution(ZeroAgent(), method, sampler, dist, action_kind="continuous", episodes=10, seed=3)
    trials = len(result["tasks"])
    assert trials == {1: 12, 2: 8}[k]
    assert len(result["returns"]) == trials * k
    assert set(collections.Counter(result["tasks"]).values()) == {trials // 4}
    assert result["trials_per_task"] == trials // 4
    assert len(result["by_episode_in_trial"]) == k
