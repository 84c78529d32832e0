"""benchmarks/matched_transfer.py: each run is read at its latest evaluation inside the band, rows are compared
with the plain agent's by Welch's test, and runs that never enter the band are named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import load_benchmark

from metazoo.apps.report import load_runs


@pytest.fixture(scope="module")
def matched():
    return load_benchmark("matched_transfer")


def _run(root: Path, method: str, seed: int, curve: dict[int, tuple[float, float]]) -> Path:
    """A finished run whose evaluation at each step gave (train, moderate); the last step is the final one."""
    path = root / f"{method}-sac-pendulum-cpu-s{seed}"
    path.mkdir(parents=True)
    *periodic, final = sorted(curve)
    regimes = {g: {"mean": v, "std": 0.0, "envs": {}} for g, v in zip(("train", "moderate"), curve[final],
                                                                        strict=True)}
    results = {"method": method, "agent": "sac", "family": "pendulum", "preset": "cpu", "seed": seed,
               "metric": "return", "env_steps": {"offline": 0, "policy": final, "total": final},
               "eval_episodes": 1, "regimes": regimes, "wall_time_s": 1.0}
    (path / "results.json").write_text(json.dumps(results))
    (path / "config.yaml").write_text("experiment: {}\n")
    metrics = [{"phase": "eval", "env_steps": s, "train/mean": curve[s][0], "moderate/mean": curve[s][1]}
               for s in periodic]
    (path / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in metrics))
    return path


def test_each_run_is_read_at_its_latest_evaluation_in_the_band(matched, tmp_path):
    _run(tmp_path, "none", 0, {10: (500, 100), 20: (900, 300), 30: (2000, 900)})  # leaves the band: read at 20
    _run(tmp_path, "none", 1, {10: (800, 350), 20: (1000, 420), 30: (1100, 500)})  # in it to the end: the final
    _run(tmp_path, "none", 2, {10: (300, 0), 20: (400, 50), 30: (3000, 1000)})  # never in it
    _run(tmp_path, "emerald", 0, {10: (950, 40), 20: (1200, 60), 30: (1300, 80)})
    _run(tmp_path, "emerald", 1, {10: (700, 20), 20: (1900, 70), 30: (2500, 90)})
    runs = load_runs([tmp_path])
    groups, missed = matched.rows_of(runs, ["moderate"], 800, 1500)
    assert [(r.run.path.name[-2:], r.steps, r.scores["moderate"]) for r in groups["SAC"]] == [
        ("s0", 20, 300), ("s1", 30, 500)]
    assert [(r.steps, r.scores["train"]) for r in groups["emerald (SAC)"]] == [(30, 1300)]
    assert [r.path.name for r in missed] == ["emerald-sac-pendulum-cpu-s1", "none-sac-pendulum-cpu-s2"]
    text = matched.table(runs, ["moderate"], 800, 1500, None)
    assert "Welch p against SAC" in text and "No evaluation in the band: `" in text


def test_p_values_compare_with_the_reference_row_and_an_empty_band_is_an_error(matched, tmp_path):
    for seed, (train, moderate) in enumerate([(1000, 500), (1100, 520), (1050, 480)]):
        _run(tmp_path, "none", seed, {10: (train, moderate)})
        _run(tmp_path, "emerald", seed, {10: (train, moderate - 400)})
    runs = load_runs([tmp_path])
    line = next(x for x in matched.table(runs, ["moderate"], 900, 1200, None).splitlines()
                if x.startswith("| emerald"))
    assert float(line.rstrip(" |").split("|")[-1]) < 0.01  # 400 lower, spread 20: far apart
    with pytest.raises(SystemExit, match="widen --band"):
        matched.table(runs, ["moderate"], 5000, 6000, None)
