"""Shared fixtures of metazoo's own tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``metazoo ARGS`` in a subprocess, as a user would run it."""
    full_env = {**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})}
    return subprocess.run([sys.executable, "-m", "metazoo.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=full_env)


TINY = ("--set", "experiment.total_steps=600", "--set", "experiment.eval_every=100000",
        "--set", "experiment.eval_episodes=1", "--set", "experiment.checkpoint_every=100000")


@pytest.fixture()
def cli():
    return run_cli
