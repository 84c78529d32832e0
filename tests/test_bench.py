"""``metazoo bench``: the grid, claims, a killed worker, a rerun that finishes the grid, the Ray executor."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from metazoo.apps.bench import (
    Cell,
    GridSettings,
    _claim,
    cell_dir,
    check_manifest,
    expand_grid,
    overrides_for,
    parse_seeds,
    run_cell,
    run_grid,
    train_command,
)
from metazoo.errors import ConfigError, RegistryError

TINY = ["--set", "experiment.total_steps=1200", "--set", "experiment.eval_every=500",
        "--set", "experiment.checkpoint_every=500", "--set", "experiment.eval_episodes=1",
        "--set", "agent.n_steps=64",
        "--set", "emerald:method.offline_steps=200", "--set", "emerald:method.epochs=1"]
GRID = ["--methods", "none,emerald", "--agents", "ppo", "--families", "cartpole", "--seeds", "2"]
CELLS = [f"{m}-ppo-cartpole-cpu-s{s}" for m in ("none", "emerald") for s in (0, 1)]


def _bench(out: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "metazoo.cli", "bench", *GRID, *TINY, "--workers", "2", "--out", str(out),
           "--no-figures", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _events(out: Path) -> list[dict]:
    path = out / ".bench" / "events.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _count(events: list[dict], cell: str, event: str) -> int:
    return sum(1 for e in events if e["cell"] == cell and e["event"] == event)


def test_parse_seeds():
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("5,1,1") == [1, 5]
    assert parse_seeds("10-12") == [10, 11, 12]
    assert parse_seeds("0,") == parse_seeds("0-0") == [0]
    for bad in ("x", "0", "3-1"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)
    with pytest.raises(ConfigError, match=r"--seeds 0,\).*--seeds 0-0"):  # seed 0 alone, asked as a count
        parse_seeds("0")
    with pytest.raises(ConfigError, match=r"high to low.*--seeds 1-3"):
        parse_seeds("3-1")


def test_grid_expands_aliases_and_leaves_out_incompatible_pairs():
    cells, skipped = expand_grid(["emerald", "sac"], ["ppo"], ["pendulum", "cartpole"], [0, 1], "cpu")
    names = {c.name for c in cells}
    assert "none-sac-pendulum-cpu-s1" in names  # 'sac' among the methods: the plain SAC baseline
    assert "emerald-ppo-cartpole-cpu-s0" in names
    assert "none-ppo-pendulum-cpu-s0" not in names  # the alias pins the agent
    assert len(cells) == 2 * 2 * 2 and skipped == []
    with pytest.raises(RegistryError, match="did you mean 'emerald'"):
        expand_grid(["emerld"], ["ppo"], ["cartpole"], [0], "cpu")


def test_overrides_for_a_method_and_the_command(tmp_path):
    items = ("experiment.total_steps=10", "emerald:method.epochs=1", "varibad:method.x=a:b")
    assert overrides_for("emerald", items) == ["experiment.total_steps=10", "method.epochs=1"]
    assert overrides_for("none", items) == ["experiment.total_steps=10"]
    settings = GridSettings(out=str(tmp_path), overrides=items)
    cell = Cell("none", "ppo", "cartpole", 3, "cpu")
    cmd = train_command(cell, settings, "new")
    assert cmd[cmd.index("--seed") + 1] == "3" and cmd.count("--set") == 1
    assert cmd[cmd.index("--run-dir") + 1] == str(tmp_path / "none-ppo-cartpole-cpu-s3")
    assert train_command(cell, settings, "partial")[-2:] == ["--resume", str(cell_dir(tmp_path, cell))]


def test_manifest_refuses_other_settings(tmp_path):
    check_manifest(GridSettings(out=str(tmp_path), overrides=("experiment.seed=1",)))
    check_manifest(GridSettings(out=str(tmp_path), overrides=("experiment.seed=1",)))
    with pytest.raises(ConfigError, match="other --set"):
        check_manifest(GridSettings(out=str(tmp_path), overrides=("experiment.seed=2",)))


def test_a_claimed_cell_is_not_taken_twice(tmp_path):
    cell = Cell("none", "ppo", "cartpole", 0, "cpu")
    (tmp_path / ".bench").mkdir()
    fd = _claim(tmp_path, cell)
    assert fd is not None
    try:
        assert run_cell(cell, GridSettings(out=str(tmp_path)))["status"] == "busy"
        assert not cell_dir(tmp_path, cell).exists()
    finally:
        os.close(fd)
    assert _claim(tmp_path, cell) is not None  # released with its fd


def _kill_first_checkpointed_cell(out: Path, running: threading.Thread, timeout: float = 90) -> str:
    """SIGKILL the process group of the first cell that has a checkpoint but no results yet."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and running.is_alive():
        finished = {e["cell"] for e in _events(out) if e["event"] == "done"}
        for e in _events(out):
            run = out / e["cell"]
            if e["event"] == "start" and e["cell"] not in finished and (run / "checkpoints" / "LATEST").exists() \
                    and not (run / "results.json").exists():
                os.killpg(e["pid"], signal.SIGKILL)
                return e["cell"]
        time.sleep(0.05)
    raise AssertionError("no cell reached a checkpoint before the grid ended")


def _check_table(out: Path) -> None:
    with open(out / "report" / "table.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {(r["method"], r["regime"]) for r in rows} == {(m, g) for m in ("none", "emerald")
                                                        for g in ("moderate", "extreme")}
    assert all(r["n"] == "2" and r["seeds"] == "0;1" for r in rows)


def test_killed_worker_then_rerun_completes_the_grid_without_running_a_cell_twice(tmp_path):
    out = tmp_path / "grid"
    cells, _ = expand_grid(["none", "emerald"], ["ppo"], ["cartpole"], [0, 1], "cpu")
    settings = GridSettings(out=str(out), overrides=tuple(TINY[1::2]), retries=0)
    outcomes: list[dict] = []
    first_pass = threading.Thread(target=lambda: outcomes.extend(run_grid(cells, settings, workers=2, quiet=True)))
    first_pass.start()
    killed = _kill_first_checkpointed_cell(out, first_pass)
    first_pass.join(timeout=120)
    assert {o["cell"]: o["status"] for o in outcomes} == {c: "failed" if c == killed else "done" for c in CELLS}
    failed = next(e for e in _events(out) if e["cell"] == killed and e["event"] == "failed")
    assert failed["rc"] == -signal.SIGKILL
    rerun = _bench(out)
    text, _ = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, text
    events = _events(out)
    for cell in CELLS:
        assert _count(events, cell, "start") == 1, cell  # never started from scratch twice
        assert _count(events, cell, "resume") == (cell == killed), cell
        assert _count(events, cell, "done") == 1, cell
        metrics = [json.loads(x) for x in (out / cell / "metrics.jsonl").read_text().splitlines()]
        assert sum(m["phase"] == "pretrain" for m in metrics) == 1, cell  # one offline phase per cell
        steps = [m["policy_steps"] for m in metrics if m["phase"] == "eval"]
        assert steps == sorted(set(steps)) and len(steps) == 2, (cell, steps)  # resumed, not replayed
        assert json.loads((out / cell / "results.json").read_text())["env_steps"]["policy"] >= 1200 - 200
    _check_table(out)
    assert "| PPO |" in text and "| emerald (PPO) |" in text


def test_ray_executor_runs_the_tiny_grid(tmp_path):
    ray = pytest.importorskip("ray")
    from metazoo.apps.report import write_report

    out = tmp_path / "grid"
    cells, _ = expand_grid(["none", "emerald"], ["ppo"], ["cartpole"], [0, 1], "cpu")
    settings = GridSettings(out=str(out), overrides=tuple(TINY[1::2]), retries=0)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        outcomes = run_grid(cells, settings, executor="ray", quiet=True)
    finally:
        ray.shutdown()
    assert sorted(o["cell"] for o in outcomes) == sorted(CELLS)
    assert {o["status"] for o in outcomes} == {"done"}
    write_report([out], out / "report", figures=False)
    _check_table(out)
    assert all(_count(_events(out), c, "start") == 1 for c in CELLS)
    assert {o["status"] for o in run_grid(cells, settings, executor="local", quiet=True)} == {"skipped"}
