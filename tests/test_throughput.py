"""benchmarks/throughput.py: per-round ratios against raw SB3 and the first side, and the --versus row."""

from __future__ import annotations

import pytest
from conftest import load_benchmark


@pytest.fixture(scope="module")
def throughput():
    return load_benchmark("throughput")


def test_alternate_gives_each_side_its_median_ratios_to_raw_and_to_the_first(throughput, monkeypatch):
    # (steps, CPU s, wall s) per call, per side: metazoo does 100 steps per CPU-second, raw 200, versus 150
    cost = {"metazoo": [1.0, 1.0, 2.0], "raw": [0.5, 0.5, 0.5], "versus": [2 / 3, 2 / 3, 2 / 3]}
    calls = {name: iter(values) for name, values in cost.items()}

    def timed_chunk(learn, count, steps):
        name = learn(steps)
        seconds = next(calls[name])
        return steps, seconds, 2 * seconds

    monkeypatch.setattr(throughput, "timed_chunk", timed_chunk)
    sides = {name: (lambda n, name=name: name, lambda: 0) for name in cost}
    got = throughput.alternate(sides, 100, 3, warmup=0)
    assert got["metazoo"]["ratio_cpu"] == pytest.approx(0.5)  # the median of 0.5, 0.5, 0.25
    assert got["versus"]["ratio_cpu"] == pytest.approx(0.75) and got["versus"]["ratio_wall"] == pytest.approx(0.75)
    assert got["versus"]["first_cpu"] == pytest.approx(1.5)  # the median of 1.5, 1.5, 3.0
    assert got["raw"]["rate"] == pytest.approx(200.0)


def test_versus_times_a_second_learner_in_the_same_rounds(throughput):
    rows = throughput.measure("none", "sac", "pendulum", chunk_steps=8, chunks=1, offline_steps=0,
                              overrides=["agent.learning_starts=16", "agent.buffer_size=1000"],
                              versus=["agent.batch_size=32"])
    assert [r["method"] for r in rows] == ["none", "none [agent.batch_size=32]"]
    assert rows[0]["raw"] == rows[1]["raw"] > 0 and rows[1]["status"].endswith("x the row above, CPU")
