"""benchmarks/belief_probe.py: the split of a belief's variance into task, time in trial and the rest."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark


def test_variance_split_finds_a_task_offset_and_a_clock_in_their_own_shares():
    probe = load_benchmark("belief_probe")
    rng = np.random.default_rng(0)
    tasks, steps = 40, 300
    task = rng.normal(size=(tasks, 1, 1)) * np.array([2.0, 0.0])  # coordinate 0: a per-task offset
    clock = np.linspace(-3, 3, steps)[None, :, None] * np.array([0.0, 1.0])  # coordinate 1: the same clock
    noise = 0.1 * rng.normal(size=(tasks, steps, 2))
    split = probe.variance_split(task + clock + noise)
    shares = split["task"] + split["time"] + split["rest"]
    assert abs(shares - 1.0) < 1e-9
    assert 0.45 < split["task"] < 0.5 and 0.45 < split["time"] < 0.5  # each owns one of the two coordinates
    assert split["rest"] < 0.01
    clock_only = probe.variance_split(np.linspace(-3, 3, steps)[None, :, None] * np.array([1.0, 0.5]) + noise)
    assert clock_only["time"] > 0.99 and clock_only["snr"] < 0.01


def test_separation_per_stretch_finds_where_in_the_trial_the_tasks_come_apart():
    probe = load_benchmark("belief_probe")
    rng = np.random.default_rng(1)
    steps = 400
    apart = np.where(np.arange(steps) >= 100, 1.0, 0.0)[None, :, None] * np.array([-1.0, 1.0])[:, None, None]
    beliefs = apart * np.array([5.0, 0.0]) + 0.5 * rng.normal(size=(2, steps, 2))  # coordinate 0 splits at 100
    early, late = probe.separation(beliefs, [0, 100])
    assert (early["from"], early["to"], late["from"], late["to"]) == (0, 100, 100, steps)
    assert early["max"] < 0.3 and late["max"] > 5  # tasks 10 apart, each with a spread of 0.5
    assert late["mean"] == pytest.approx(late["max"] / 2, rel=0.1)  # the other coordinate carries nothing


def test_the_belief_is_the_columns_after_the_state_unless_the_policy_infers_a_posterior_from_the_observation():
    from types import SimpleNamespace

    import torch

    probe = load_benchmark("belief_probe")
    observations = np.arange(12, dtype=np.float64).reshape(3, 4)  # 3 steps: a 2-d state, then 2 more columns

    class Reader(torch.nn.Module):
        def posterior(self, obs: torch.Tensor, graph: bool | None = None):
            return obs[:, :2], 10 * obs[:, 3:], torch.ones(len(obs), 1)

    def trainer_with(policy: torch.nn.Module):
        return SimpleNamespace(agent=SimpleNamespace(model=SimpleNamespace(policy=policy)),
                               method=SimpleNamespace(spec=SimpleNamespace(obs_dim=2)))

    plain = torch.nn.Sequential(torch.nn.Linear(4, 1))
    np.testing.assert_array_equal(probe.task_input(trainer_with(plain), observations), observations[:, 2:])
    inferring = torch.nn.Sequential(torch.nn.Linear(4, 1), Reader())
    np.testing.assert_array_equal(probe.task_input(trainer_with(inferring), observations), 10 * observations[:, 3:])


def test_state_means_gives_each_tasks_mean_of_one_state_column_per_stretch():
    probe = load_benchmark("belief_probe")
    states = np.zeros((2, 6, 3))
    states[0, :, 1], states[1, :, 1] = np.arange(6), -np.arange(6)  # column 1 runs up for task 0, down for task 1
    assert probe.state_means(states, 1, [0, 2]) == [[0.5, -0.5], [3.5, -3.5]]


def test_a_recurrent_policys_belief_is_its_actors_carried_hidden_state():
    from types import SimpleNamespace

    import torch

    probe = load_benchmark("belief_probe")

    class Carrying(torch.nn.Module):  # two slots (actor, critic) of three hidden units each
        def carry_extractors(self):
            return [SimpleNamespace(layout=SimpleNamespace(slots=2, hidden=3))]

    trainer = SimpleNamespace(agent=SimpleNamespace(model=SimpleNamespace(policy=Carrying())),
                              method=SimpleNamespace(spec=SimpleNamespace(obs_dim=2)))
    carried = [np.arange(6.0)[None] + 10 * t for t in range(4)]  # the state returned after each of 4 steps
    beliefs = probe.task_input(trainer, np.zeros((4, 9)), carried)
    np.testing.assert_array_equal(beliefs, np.stack([np.arange(3.0) + 10 * t for t in range(4)]))


def test_replays_are_averaged_figure_by_figure_and_per_task_for_the_state_means():
    probe = load_benchmark("belief_probe")
    one = {"standardised_by": "x", "task": 0.2, "snr": 1.0,
           "segments": [{"from": 0, "to": 5, "max": 2.0, "mean": 1.0, "state": [1.0, -1.0]}]}
    two = {"standardised_by": "x", "task": 0.4, "snr": 3.0,
           "segments": [{"from": 0, "to": 5, "max": 4.0, "mean": 2.0, "state": [3.0, -3.0]}]}
    mean = probe.mean_of([one, two])
    assert mean["task"] == pytest.approx(0.3) and mean["snr"] == pytest.approx(2.0)
    assert mean["segments"] == [{"from": 0, "to": 5, "max": 3.0, "mean": 1.5, "state": [2.0, -2.0]}]
