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
