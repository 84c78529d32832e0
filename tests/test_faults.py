"""Faults a long run survives: kill -9 and resume, a NaN loss, a full disk, a broken plugin.

The kill test runs the real command line in child processes that this module also serves: the child
imports this file (``_child_main``) to register the ``counting`` method, whose training env writes one
byte per env step to a file, so the test knows how far each killed process got.
"""

from __future__ import annotations

import errno
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from metazoo_agents.agent import SB3Agent
from metazoo_plain.config import PlainConfig
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo import plugins
from metazoo.apps.testing import make_plugin
from metazoo.errors import RunDirError, TrainingDivergedError
from metazoo.interfaces import Method
from metazoo.plugins import PluginImportWarning
from metazoo.rundir import RunDir
from metazoo.train import Trainer

COUNTER_ENV = "METAZOO_TEST_STEP_COUNTER"
BUDGET = 1024
INTERVAL = 256
PPO = ["--set", "agent.n_envs=2", "--set", "agent.n_steps=64", "--set", "agent.n_epochs=1", "--set",
       "agent.batch_size=64"]


class _StepCounter(VecEnvWrapper):
    """Appends one byte per env step to the file named by METAZOO_TEST_STEP_COUNTER (os.write: kill-safe)."""

    def __init__(self, venv: VecEnv, path: str) -> None:
        super().__init__(venv)
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        out = self.venv.step_wait()
        os.write(self.fd, b"." * self.num_envs)
        return out


class Counting(Method):
    """The plain method, with every training env step counted in a file."""

    name = "counting"
    config_model = PlainConfig

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        path = os.environ.get(COUNTER_ENV)
        return _StepCounter(venv, path) if training and path else venv


class NaNValuePolicy(ActorCriticPolicy):
    """PPO's policy whose value estimates become NaN from its second update on: a NaN loss."""

    updates = 0

    def set_training_mode(self, mode: bool) -> None:
        if mode:  # PPO.train() starts with set_training_mode(True)
            type(self).updates += 1
        super().set_training_mode(mode)

    def evaluate_actions(self, obs, actions):
        values, log_prob, entropy = super().evaluate_actions(obs, actions)
        if type(self).updates >= 2:
            values = values * float("nan")
        return values, log_prob, entropy


class NaNLoss(Method):
    """The plain method, run with a PPO policy whose value loss turns NaN."""

    name = "nan-loss"
    config_model = PlainConfig
    agents = ("ppo",)

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return venv

    def agent_kwargs(self, agent):
        return {"algo_kwargs": {"policy": NaNValuePolicy}}


def _child_main() -> int:
    """Entry of the child processes: the CLI with this module's methods registered."""
    plugins.register_plugin(make_plugin(methods=[Counting]), "fault-tests")
    from metazoo.cli import main

    return main(sys.argv[1:])


# --------------------------------------------------------------------------------------------
# kill -9 and --resume
# --------------------------------------------------------------------------------------------


def _launch(args: list[str], counter: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]))
    env[COUNTER_ENV] = str(counter)
    code = "import sys, test_faults; sys.exit(test_faults._child_main())"
    return subprocess.Popen([sys.executable, "-c", code, *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _checkpoint_steps(run: Path) -> int:
    latest = RunDir(run).latest_checkpoint() if run.is_dir() else None
    return 0 if latest is None else int(latest[1]["policy_steps"])


def _kill_when(proc: subprocess.Popen, counter: Path, start: int, *, seconds: float | None = None,
               steps: int | None = None, jitter: float = 0.0) -> bool:
    """SIGKILL ``proc`` after ``seconds``, or once the run is at ``steps`` policy steps (it resumed at
    ``start``); False if it ended first."""
    started = time.monotonic()
    while proc.poll() is None:
        done = start + (counter.stat().st_size if counter.exists() else 0)
        if (seconds is not None and time.monotonic() - started >= seconds) or (steps is not None and done >= steps):
            time.sleep(jitter)
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.005)
    return False


@pytest.mark.parametrize("every_phase", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_kill_9_at_random_moments_then_resume_finishes_the_budget(tmp_path, every_phase):
    rng = random.Random(6)
    run = tmp_path / "run"
    start = ["train", "--method", "counting", "--agent", "ppo", "--family", "cartpole", "--run-dir", str(run),
             "--quiet", "--set", f"experiment.total_steps={BUDGET}", "--set", f"experiment.checkpoint_every={INTERVAL}",
             "--set", "experiment.eval_every=100000", "--set", "experiment.eval_episodes=1", *PPO]
    # Moments: during start-up / pretraining, at random policy steps (a checkpoint write included,
    # as targets at multiples of the interval land in one), and after the last step (final
    # checkpoint, evaluation, results).
    plans = [{"seconds": rng.uniform(0.5, 2.0)},
             {"steps": rng.randrange(INTERVAL, BUDGET // 2), "jitter": rng.uniform(0, 0.05)},
             {"steps": rng.choice(range(2 * INTERVAL, BUDGET, INTERVAL)), "jitter": rng.uniform(0, 0.02)},
             {"steps": rng.randrange(BUDGET // 2, BUDGET), "jitter": rng.uniform(0, 0.05)},
             {"steps": BUDGET, "jitter": rng.uniform(0, 0.1)}]
    if not every_phase:  # the default suite: a checkpoint write, a random step, the final phase
        plans = plans[2:]
    redone, killed = [], 0
    for k, plan in enumerate([*plans, None]):
        counter = tmp_path / f"counter-{k}"
        before = _checkpoint_steps(run)
        args = ["train", "--resume", str(run), "--quiet"] if (run / "config.yaml").is_file() else start
        proc = _launch(args, counter)
        if plan is not None and _kill_when(proc, counter, before, **plan):
            killed += 1
            reached = before + (counter.stat().st_size if counter.exists() else 0)
            redone.append(reached - _checkpoint_steps(run))
            continue
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        break
    assert killed >= len(plans) - 1  # the last kill may come after the run ended
    results = json.loads((run / "results.json").read_text())
    assert results["env_steps"]["policy"] >= BUDGET
    assert set(results["regimes"]) == {"train", "moderate", "extreme"}
    assert all(np.isfinite(r["mean"]) for r in results["regimes"].values())
    # Work redone after each kill: at most one checkpoint interval of policy steps.
    assert redone and max(redone) <= INTERVAL, redone
    metrics = RunDir(run).metrics()  # every line readable
    assert metrics[0]["phase"] == "pretrain" and any(r["phase"] == "resume" for r in metrics)
    # Only the latest checkpoint and the sealed one before it (the fallback of a damaged latest) are kept.
    folders = sorted(p.name for p in (run / "checkpoints").iterdir() if p.is_dir())
    assert len(folders) == 2 and folders[-1] == (run / "checkpoints" / "LATEST").read_text().strip(), folders
    assert all((run / "checkpoints" / name / "state.json").is_file() for name in folders)


def test_resume_without_a_checkpoint_starts_over_and_forgets_stale_metrics(tmp_path, metazoo_plugin, metazoo_cli):
    metazoo_plugin(methods=[Counting])
    run = tmp_path / "run"
    argv = ["train", "--method", "counting", "--agent", "ppo", "--family", "cartpole", "--run-dir", str(run),
            "--quiet", "--set", "experiment.total_steps=128", "--set", "experiment.eval_episodes=1", *PPO]
    code, _, err = metazoo_cli(*argv)
    assert code == 0, err
    # What a kill during pretraining leaves: no checkpoint, a half-written metrics file.
    (run / "results.json").unlink()
    for p in (run / "checkpoints").iterdir():
        if p.is_dir():
            for f in p.iterdir():
                f.unlink()
            p.rmdir()
        else:
            p.unlink()
    (run / "metrics.jsonl").write_text('{"phase": "arm", "epoch": 0}\n{"phase": "ar')
    code, _, err = metazoo_cli("train", "--resume", str(run), "--quiet")
    assert code == 0, err
    assert [r["phase"] for r in RunDir(run).metrics()] == ["pretrain"]
    assert json.loads((run / "results.json").read_text())["env_steps"]["policy"] >= 128


def test_a_checkpoint_at_the_latest_step_never_replaces_the_latest_in_place(tmp_path):
    run = RunDir(tmp_path)
    first = run.new_checkpoint(64)
    run.commit_checkpoint(first, {"policy_steps": 64})
    second = run.new_checkpoint(64)  # a crash now must leave LATEST's folder intact
    assert second != first and (first / "state.json").is_file()
    assert run.latest_checkpoint()[0] == first
    run.commit_checkpoint(second, {"policy_steps": 64})
    assert run.latest_checkpoint()[0] == second and run.sealed_checkpoints() == [second, first]
    third = run.new_checkpoint(128)
    run.commit_checkpoint(third, {"policy_steps": 128})
    assert run.sealed_checkpoints() == [third, second] and not first.exists()


# --------------------------------------------------------------------------------------------
# NaN losses
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("batch_size", "reported"), [
    (128, "agent loss train/"),  # one minibatch per update: the NaN loss is logged, then caught
    (64, "agent or method weights became NaN"),  # the update's second minibatch already fails on NaN weights
])
def test_a_nan_loss_stops_the_run_with_exit_code_3_and_keeps_the_last_checkpoint(
        tmp_path, metazoo_plugin, metazoo_cli, batch_size, reported):
    NaNValuePolicy.updates = 0
    metazoo_plugin(methods=[NaNLoss])
    run = tmp_path / "run"
    code, _, err = metazoo_cli("train", "--method", "nan-loss", "--agent", "ppo", "--family", "cartpole",
                               "--run-dir", str(run), "--quiet", "--set", "experiment.total_steps=1024",
                               "--set", "experiment.checkpoint_every=64", "--set", "experiment.eval_every=100000",
                               *PPO, "--set", f"agent.batch_size={batch_size}")
    assert code == TrainingDivergedError.exit_code == 3
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    message = lines[0]
    assert reported in message and "lower agent.learning_rate" in message
    assert "became nan" in message.lower()
    kept = RunDir(run).latest_checkpoint()
    assert kept is not None and kept[0].name in message and f"({kept[1]['policy_steps']} policy steps)" in message
    assert 0 < kept[1]["policy_steps"] < 1024
    # The kept checkpoint loads, and its weights are finite.
    NaNValuePolicy.updates = 0
    trainer = Trainer.resume(run)
    assert trainer._restore()
    assert all(torch.isfinite(p).all() for p in trainer.agent.model.policy.parameters())
    assert trainer.agent.num_timesteps == kept[1]["policy_steps"]
    assert not (run / "results.json").exists()


def test_a_nan_in_a_method_loss_during_pretraining_is_reported(tmp_path, metazoo_cli, monkeypatch):
    from metazoo_emerald.networks import EmeraldARM

    real = EmeraldARM.losses

    def nan_losses(self, batch):
        out = real(self, batch)
        out["total"] = out["total"] * float("nan")
        return out

    monkeypatch.setattr(EmeraldARM, "losses", nan_losses)
    code, _, err = metazoo_cli("train", "--method", "emerald", "--agent", "ppo", "--family", "cartpole",
                               "--run-dir", str(tmp_path / "run"), "--quiet", "--set", "experiment.total_steps=400",
                               "--set", "method.offline_steps=200", "--set", "method.epochs=1", *PPO)
    assert code == 3
    assert "ARM loss became nan" in err and "no checkpoint was written yet" in err
    assert len(err.strip().splitlines()) == 1


def test_nan_weights_are_never_checkpointed(tmp_path, metazoo_plugin):
    from metazoo.experiment import resolve

    metazoo_plugin(methods=[Counting])
    exp = resolve(method="counting", agent="ppo", family="cartpole", overrides=["experiment.total_steps=64"])
    trainer = Trainer.start(exp, tmp_path / "run")
    trainer.agent = trainer._build_agent()
    trainer.checkpoint()
    with torch.no_grad():
        next(trainer.agent.model.policy.parameters()).fill_(float("inf"))
    with pytest.raises(TrainingDivergedError, match="NaN or infinite after 0 policy steps"):
        trainer.checkpoint()
    assert trainer.run_dir.latest_checkpoint()[1]["policy_steps"] == 0


# --------------------------------------------------------------------------------------------
# A full disk
# --------------------------------------------------------------------------------------------


def test_a_full_disk_while_checkpointing_says_what_to_free_and_keeps_the_previous_checkpoint(
        tmp_path, metazoo_plugin, metazoo_cli, monkeypatch):
    metazoo_plugin(methods=[Counting])
    real_save = SB3Agent.save
    calls = []

    def save(self, path):
        calls.append(path)
        if len(calls) >= 3:
            Path(path, "agent.zip").write_bytes(b"half a zip")
            raise OSError(errno.ENOSPC, "No space left on device")
        real_save(self, path)

    monkeypatch.setattr(SB3Agent, "save", save)
    run = tmp_path / "run"
    code, _, err = metazoo_cli("train", "--method", "counting", "--agent", "ppo", "--family", "cartpole",
                               "--run-dir", str(run), "--quiet", "--set", "experiment.total_steps=512",
                               "--set", "experiment.checkpoint_every=128", "--set", "experiment.eval_every=100000",
                               *PPO)
    assert code == RunDirError.exit_code
    message = err.strip()
    assert len(message.splitlines()) == 1
    assert "no space left" in message and "free space" in message and "--resume" in message
    kept = RunDir(run).latest_checkpoint()
    assert kept is not None and kept[1]["policy_steps"] == 128 and kept[0].name in message
    # Only the kept checkpoint and the sealed one before it remain: the partial one was removed.
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["LATEST", "step-0000000000", kept[0].name]
    monkeypatch.setattr(SB3Agent, "save", real_save)
    code, _, err = metazoo_cli("train", "--resume", str(run), "--quiet")
    assert code == 0, err
    assert json.loads((run / "results.json").read_text())["env_steps"]["policy"] >= 512


def test_a_full_disk_while_logging_is_one_line(tmp_path, monkeypatch):
    import metazoo.rundir as rundir

    run = RunDir(tmp_path)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(rundir, "open", full, raising=False)
    with pytest.raises(RunDirError, match=r"no space left on the disk holding .*metrics\.jsonl while logging"):
        run.log({"phase": "eval"})


# --------------------------------------------------------------------------------------------
# A broken plugin
# --------------------------------------------------------------------------------------------


def _broken_plugin(root: Path) -> Path:
    """An installed distribution whose ``metazoo`` entry point raises on import."""
    (root / "broken_mz_plugin.py").write_text("raise RuntimeError('boom: a bug in the plugin')\n")
    info = root / "broken_mz_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-mz-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[metazoo]\nbroken = broken_mz_plugin\n")
    return root


def test_a_plugin_that_fails_to_import_is_named_and_the_rest_works(tmp_path, monkeypatch, metazoo_cli):
    monkeypatch.syspath_prepend(str(_broken_plugin(tmp_path)))
    monkeypatch.delenv("METAZOO_DISABLE_PLUGINS", raising=False)
    plugins.reset()
    try:
        with pytest.warns(PluginImportWarning, match=r"'broken' \(broken_mz_plugin\) failed to import.*boom"):
            code, out, _ = metazoo_cli("list")
        assert code == 0 and "none " in out and "cartpole" in out
        code, out, _ = metazoo_cli("plugins")
        assert code == 0 and "FAILED: RuntimeError: boom" in out and "classic" in out
        monkeypatch.setenv("METAZOO_DISABLE_PLUGINS", "broken")
        plugins.reset()
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("error", PluginImportWarning)
            code, out, _ = metazoo_cli("plugins")
        assert code == 0 and "broken" not in out and "classic" in out
    finally:
        plugins.reset()


def test_the_command_line_warns_about_a_broken_plugin_on_stderr(tmp_path):
    path = os.pathsep.join([str(_broken_plugin(tmp_path)), os.environ.get("PYTHONPATH", "")])
    env = dict(os.environ, PYTHONPATH=path)
    env.pop("METAZOO_DISABLE_PLUGINS", None)
    out = subprocess.run([sys.executable, "-m", "metazoo.cli", "list"], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "metazoo plugin 'broken'" in out.stderr and "boom" in out.stderr
    assert "methods:" in out.stdout and "emerald" in out.stdout
