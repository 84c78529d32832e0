"""Shared fixtures of metazoo's own tests."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]

# The small networks of the tests run fastest on one thread, as metazoo's runs do (experiment.torch_threads).
torch.set_num_threads(1)


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``metazoo ARGS`` in a subprocess, as a user would run it."""
    full_env = {**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})}
    return subprocess.run([sys.executable, "-m", "metazoo.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=full_env)


def load_benchmark(name: str) -> ModuleType:
    """The script ``benchmarks/<name>.py`` as a module (the benchmarks folder is not a package)."""
    spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TINY = ("--set", "experiment.total_steps=600", "--set", "experiment.eval_every=100000",
        "--set", "experiment.eval_episodes=1", "--set", "experiment.checkpoint_every=100000")


@pytest.fixture()
def cli():
    return run_cli


def smoke_train(run_dir: Path, method: str, agent: str, family: str, *sets: str, total_steps: int = 400,
                learning_starts: int = 100) -> dict:
    """A tiny ``metazoo train`` through the CLI's entry point; the run's results, checked to be finite."""
    import json

    import numpy as np

    from metazoo.cli import main

    agent_sets = ([f"agent.learning_starts={learning_starts}", "agent.batch_size=32"] if agent == "sac"
                  else ["agent.n_envs=2", "agent.n_steps=64", "agent.batch_size=32", "agent.n_epochs=2"])
    every = [f"experiment.total_steps={total_steps}", "experiment.eval_every=10000", "experiment.eval_episodes=1",
             "experiment.checkpoint_every=100000", "agent.net_arch=[16]", *agent_sets, *sets]
    args = ["train", "--method", method, "--agent", agent, "--family", family, "--run-dir", str(run_dir), "--quiet"]
    assert main([*args, *[x for s in every for x in ("--set", s)]]) == 0
    results = json.loads((run_dir / "results.json").read_text())
    assert results["method"] == method
    assert all(np.isfinite(r["mean"]) for r in results["regimes"].values())
    return results


def run_smoke(tmp_path: Path, method: str, agent: str, family: str, *extra: str) -> dict:
    """``smoke_train`` into ``tmp_path / "r"``, checked to have used the whole 400-step budget."""
    results = smoke_train(tmp_path / "r", method, agent, family, *extra)
    assert results["env_steps"]["total"] >= 400
    return results
