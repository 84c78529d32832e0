"""The example third-party plugin, installed with pip into a fresh environment and trained by the CLI.

The fresh environment is a new virtual environment (``python -m venv --without-pip``) that sees the
packages of the one running the tests (metazoo, torch, SB3, pip) through a ``.pth`` file, and has
its own, empty site-packages. ``pip install`` puts the example there, and only there: the test
checks that the running environment does not see it, so what is found comes from the install.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "metazoo-example-plugin"


def _run(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("METAZOO_PLUGINS", "METAZOO_DISABLE_PLUGINS",
                                                            "PYTHONPATH", "PYTEST_ADDOPTS")}
    out = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300, env=env, cwd=cwd)
    assert out.returncode == 0, f"{' '.join(map(str, args))}\n{out.stdout}\n{out.stderr}"
    return out


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory) -> Path:
    """A new virtual environment with the example plugin pip-installed into it; returns its python."""
    root = tmp_path_factory.mktemp("example")
    _run(sys.executable, "-m", "venv", "--without-pip", root / "venv")
    python = root / "venv" / "bin" / "python"
    purelib = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))").stdout.strip())
    parents = [p for p in [*site.getsitepackages(), site.getusersitepackages()] if Path(p).is_dir()]
    (purelib / "_parent_env.pth").write_text("import site; " + "; ".join(f"site.addsitedir({p!r})" for p in parents)
                                             + "\n")
    source = root / "src"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    _run(python, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", "-q", source)
    return python


def test_the_example_is_not_visible_outside_the_fresh_environment():
    assert "example" not in {ep.name for ep in importlib.metadata.entry_points(group="metazoo")}


def test_the_installed_plugin_is_listed(fresh_env):
    # `metazoo list` then `metazoo plugins`, in one process to spare a start-up.
    code = "from metazoo.cli import main; main(['list']); print('====='); main(['plugins'])"
    listed, loaded = _run(fresh_env, "-c", code).stdout.split("=====")
    assert "context-mean" in listed and "goal-1d" in listed and "emerald" in listed
    line = next(row for row in loaded.splitlines() if row.startswith("example "))
    assert "0.1.0" in line and "metazoo_example.plugin" in line and line.rstrip().endswith("ok")


def test_the_installed_plugin_trains_through_the_cli(fresh_env, tmp_path):
    run = tmp_path / "run"
    _run(fresh_env, "-m", "metazoo.cli", "train", "--method", "context-mean", "--agent", "sac", "--family", "goal-1d",
         "--run-dir", run, "--quiet", "--set", "experiment.total_steps=300", "--set", "agent.learning_starts=100",
         "--set", "experiment.eval_episodes=2", "--set", "experiment.eval_every=100000")
    results = json.loads((run / "results.json").read_text())
    assert (results["method"], results["agent"], results["family"]) == ("context-mean", "sac", "goal-1d")
    assert results["env_steps"]["policy"] >= 300
    assert set(results["regimes"]) == {"train", "moderate", "extreme"}
    assert len(results["regimes"]["extreme"]["envs"]) == 2
    provenance = json.loads((run / "provenance.json").read_text())
    assert provenance["components"]["method"] == {"name": "context-mean", "plugin": "example", "version": "0.1.0"}
    assert provenance["plugins"]["example"] == "0.1.0"
    # The plugin's YAML defaults (register_config_roots) were applied: SAC's batch size on goal-1d.
    assert "batch_size: 128" in (run / "config.yaml").read_text()


def test_the_plugin_passes_its_own_tests_written_with_the_testing_kit(fresh_env):
    source = fresh_env.parents[2] / "src"
    out = _run(fresh_env, "-m", "pytest", "-q", "-p", "no:cacheprovider", source / "tests", cwd=source)
    assert "3 passed" in out.stdout
