"""What ``metazoo train`` does (DESIGN §6): pretrain, learn the policy, evaluate, checkpoint, report.

    exp = experiment.resolve(method="emerald", agent="sac", family="pendulum", preset="cpu")
    results = Trainer(exp, RunDir.create(...)).run()      # or Trainer.resume(RunDir.open(path))
"""

from __future__ import annotations

import io
import math
import random
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import set_random_seed

from metazoo.config import to_yaml
from metazoo.envs import make_vec_env, spec_of
from metazoo.errors import ConfigError, RunDirError, TrainingDivergedError
from metazoo.evaluate import evaluate
from metazoo.experiment import Experiment, resolve, task_set_hashes
from metazoo.interfaces import Agent, AgentInfo, Method, PretrainContext, TaskSampler, TaskSets
from metazoo.plugins import plugin_infos, registry
from metazoo.progress import Progress
from metazoo.rundir import (
    STATE,
    RunDir,
    command_line,
    damaged_file,
    disk_error,
    git_commit,
    guard_disk,
    read_json,
    versions,
    write_atomic,
    write_json,
)

METHOD_STATE = "method.pt"
#: Off-policy agents update every step; their weights are scanned for NaN at most this often
#: (their logged losses are checked at every update, and the weights at every checkpoint).
WEIGHT_CHECK_EVERY = 1000


def seed_everything(seed: int, threads: int) -> None:
    torch.set_num_threads(threads)
    set_random_seed(seed)
    random.seed(seed)
    np.random.seed(seed)


def provenance(exp: Experiment, sets: TaskSets) -> dict[str, Any]:
    reg = registry()
    used = {
        "method": reg.provenance("method", exp.method_cls.name),
        "agent": reg.provenance("agent", exp.agent_cls.name),
        "family": reg.provenance("task_sampler", exp.family_cls.name),
    }
    return {
        "command": command_line(),
        "seed": exp.settings.seed,
        "preset": exp.settings.preset,
        "versions": versions(),
        "git_commit": git_commit(),
        "components": used,
        "plugins": {name: info.version for name, info in plugin_infos().items() if info.error is None},
        "task_sets": task_set_hashes(sets),
        "config_sources": exp.sources,
        "config_file": exp.config_file,
        "overrides": list(exp.overrides),
    }


def summary_line(results: dict[str, Any]) -> str:
    key = "success" if results.get("metric") == "success" else "mean"
    return "  ".join(f"{regime} {r[key]:.3g}" + ("" if key == "success" else f"±{r['std']:.3g}")
                     for regime, r in results["regimes"].items())


class _Loop(BaseCallback):
    """Periodic evaluation, checkpoints, progress and a finite-weights guard during ``agent.learn``."""

    def __init__(self, trainer: Trainer) -> None:
        super().__init__()
        self.trainer = trainer
        s = trainer.exp.settings
        start = trainer.agent.num_timesteps
        self.next_eval = (start // s.eval_every + 1) * s.eval_every
        self.next_checkpoint = (start // s.checkpoint_every + 1) * s.checkpoint_every
        self.recent: list[float] = []
        self.next_weight_check = start

    def _on_rollout_start(self) -> None:
        # Runs right after the agent's update and before the policy acts again: a NaN loss is caught
        # here, before a NaN policy crashes the rollout or reaches a checkpoint.
        t = self.trainer
        t.check_losses(self.logger.name_to_value)
        if self.num_timesteps >= self.next_weight_check:
            self.next_weight_check = self.num_timesteps + WEIGHT_CHECK_EVERY
            t._check_finite()

    def _on_step(self) -> bool:
        t = self.trainer
        s = t.exp.settings
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.recent = (self.recent + [float(info["episode"]["r"])])[-20:]
        steps = self.num_timesteps
        if steps >= self.next_eval:
            self.next_eval += s.eval_every
            results = t.evaluate()
            t.log_eval(steps, results)
            for regime, r in results.items():
                self.logger.record(f"eval/{regime}", r["mean"])
        if steps >= self.next_checkpoint:
            self.next_checkpoint += s.checkpoint_every
            t.checkpoint()
        figures: dict[str, float] = {}
        if self.recent:
            figures["train_return"] = float(np.mean(self.recent))
        t.progress.update("policy", steps, **figures)
        return True


class Trainer:
    """One run: builds the components of ``exp`` and drives them, writing into ``run``."""

    def __init__(self, exp: Experiment, run: RunDir, progress: Progress | None = None,
                 sets: TaskSets | None = None) -> None:
        self.exp = exp
        self.run_dir = run
        self.progress = progress or Progress()
        s = exp.settings
        seed_everything(s.seed, s.torch_threads)
        self.sampler: TaskSampler = exp.family_cls(exp.family, seed=s.seed)
        # ``sets`` replaces the family's task sets: "train" is learned on, every set is evaluated
        # (``metazoo tune`` trains on part of "train" and scores on the held-out rest).
        self.sets = self.sampler.task_sets() if sets is None else sets
        self.action_kind = exp.action_kind
        self.spec = spec_of(self.sampler, self.action_kind)
        self.method: Method = exp.method_cls(exp.method, spec=self.spec, seed=s.seed)
        self.offline_steps = 0
        self.agent: Agent | None = None  # type: ignore[assignment]
        self.checkpointed_steps: int | None = None

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def start(cls, exp: Experiment, path: str | Path, progress: Progress | None = None,
              sets: TaskSets | None = None) -> Trainer:
        """A new run in ``path`` (created only now, after every check passed), on ``sets`` if given."""
        check_budget(exp)
        if sets is None:
            sets = exp.family_cls(exp.family, seed=exp.settings.seed).task_sets()
        exp.method_cls.check_tasks(sets)
        run = RunDir.create(path, to_yaml(exp.to_dict()), provenance(exp, sets))
        run.lock()
        return cls._locked(run, lambda: cls(exp, run, progress, sets))

    @classmethod
    def resume(cls, path: str | Path, progress: Progress | None = None, *, lock: bool = True) -> Trainer:
        """The run in ``path``, continued from its latest checkpoint (or from scratch if it has none).

        ``lock`` holds the run's lock until ``run`` ends (a reader that writes nothing may pass False).
        """
        run = RunDir.open(path)
        if lock:
            run.lock()
        return cls._locked(run, lambda: cls(resolve(config_file=run.config_path), run, progress))

    @staticmethod
    def _locked(run: RunDir, build: Callable[[], Trainer]) -> Trainer:
        """``build()``, the trainer of the locked ``run``; the lock is given back if it fails."""
        try:
            return build()
        except BaseException:
            run.unlock()
            raise

    def _build_agent(self) -> Agent:
        s = self.exp.settings
        n_envs = int(getattr(self.exp.agent, "n_envs", 1))
        venv = make_vec_env(self.sampler, self.sets["train"], n_envs=n_envs, action_kind=self.action_kind,
                            episodes_per_trial=self.method.episodes_per_trial, seed=s.seed)
        venv = self.method.wrap_env(venv, training=True)
        extra = self.method.agent_kwargs(AgentInfo.of(self.exp.agent_cls))
        return self.exp.agent_cls(
            self.exp.agent, venv, seed=s.seed, policy_kwargs=extra.get("policy_kwargs"),
            algo_kwargs=extra.get("algo_kwargs"), logdir=str(self.run_dir.tensorboard),
        )

    def load_latest(self) -> tuple[Path, dict[str, Any]] | None:
        """Load the newest readable sealed checkpoint, if any, without touching the run's files.

        A damaged latest checkpoint (a truncated or altered file, one that does not load) gives way to
        the sealed one before it, with a one-line notice; when none is readable, a RunDirError names
        the damaged file.
        """
        candidates = self.run_dir.sealed_checkpoints()
        if not candidates:
            return self.run_dir.latest_checkpoint()  # None, or the error for a LATEST naming nothing
        named = self.run_dir.latest_name()
        problems = [] if candidates[0].name == named else [f"the latest checkpoint {named!r} is missing"]
        for path in candidates:
            problem = self._load_checkpoint(path)
            if problem is None:
                if problems:
                    self.progress.warn(f"metazoo: warning: {problems[0]}; continuing from the previous "
                                       f"checkpoint {path.name} ({self.checkpointed_steps} policy steps)")
                return path, read_json(path / STATE)
            problems.append(problem)
        raise RunDirError(f"{problems[0]}, and no earlier checkpoint is readable; the run cannot continue "
                          "(start it again in a new --run-dir)")

    def _load_checkpoint(self, path: Path) -> str | None:
        """Load the checkpoint in ``path``; None on success, else what is wrong with it (one phrase)."""
        try:
            state = read_json(path / STATE)
        except RunDirError:
            return f"checkpoint file {path / STATE} is damaged"
        damaged = damaged_file(path, state)
        if damaged is not None:
            return f"checkpoint file {damaged} is missing, truncated or altered"
        try:
            method_state = torch.load(path / METHOD_STATE, map_location="cpu", weights_only=False)
        except Exception as exc:
            return f"checkpoint file {path / METHOD_STATE} cannot be read ({type(exc).__name__})"
        self.method.load_state_dict(method_state)
        self.offline_steps = int(state["offline_steps"])
        self.agent = self._build_agent()
        if state.get("agent_saved"):
            try:
                self.agent.load(str(path))
            except Exception as exc:
                return f"the agent files of checkpoint {path} cannot be read ({type(exc).__name__})"
        self.checkpointed_steps = int(state["policy_steps"])
        return None

    def _restore(self) -> bool:
        """Continue from the latest readable checkpoint: load it and cut the run's files back to it."""
        latest = self.load_latest()
        if latest is None:
            self.run_dir.truncate_metrics(0)  # lines of a pretraining that was killed
            return False
        path, state = latest
        self.run_dir.make_latest(path)  # a damaged newer checkpoint goes
        self.run_dir.truncate_metrics(int(state["metrics_lines"]))
        self.run_dir.remove_stale_checkpoints()  # folders of writes a kill interrupted
        self.run_dir.log({"phase": "resume", "policy_steps": self.checkpointed_steps, "checkpoint": path.name})
        return True

    # --- phases -------------------------------------------------------------------------------
    @property
    def policy_budget(self) -> int:
        return self.exp.settings.total_steps - self.offline_steps

    def pretrain(self) -> None:
        s = self.exp.settings
        ctx = PretrainContext(self.sampler, self.sets["train"], budget=s.total_steps, seed=s.seed,
                              progress=self.progress, log=self.run_dir.log)
        self.offline_steps = self.method.pretrain(ctx)
        if self.policy_budget <= 0:
            raise ConfigError(
                f"experiment.total_steps={s.total_steps} leaves no policy steps after {self.offline_steps} "
                "offline transitions; raise experiment.total_steps or lower the method's offline budget"
            )
        self.run_dir.log({"phase": "pretrain", "offline_steps": self.offline_steps})

    def evaluate(self, episodes: int | None = None) -> dict[str, Any]:
        s = self.exp.settings
        return evaluate(self.agent, self.method, self.sampler, self.sets, action_kind=self.action_kind,
                        episodes=episodes or s.eval_episodes, seed=s.seed + 10_000)

    def log_eval(self, steps: int, results: dict[str, Any]) -> None:
        record = {"phase": "eval", "policy_steps": steps, "env_steps": steps + self.offline_steps}
        for regime, r in results.items():
            record[f"{regime}/mean"] = r["mean"]
            record[f"{regime}/std"] = r["std"]
            if "success" in r:
                record[f"{regime}/success"] = r["success"]
        self.run_dir.log(record)
        shown = {k.split("/")[0]: v for k, v in record.items() if k.endswith("/mean")}
        self.progress.message(f"[eval] {steps} policy steps: " + "  ".join(f"{k} {v:.4g}" for k, v in shown.items()))

    def checkpoint(self) -> None:
        """Write a checkpoint of the current step; a failure at any point keeps the previous one."""
        assert self.agent is not None
        self._check_finite()
        steps = self.agent.num_timesteps
        try:
            path = self.run_dir.new_checkpoint(steps)
            buffer = io.BytesIO()  # serialised in memory, so that a full disk raises a plain OSError
            torch.save(self.method.state_dict(), buffer)
            write_atomic(path / METHOD_STATE, buffer.getvalue())
            self.agent.save(str(path))
            self.run_dir.commit_checkpoint(path, {
                "policy_steps": steps, "offline_steps": self.offline_steps, "agent_saved": True,
                "metrics_lines": self.run_dir.metrics_line_count(), "time": time.time(),
            })
        except OSError as exc:
            self.run_dir.remove_stale_checkpoints()
            raise disk_error(exc, self.run_dir.checkpoints, f"writing the checkpoint at {steps} policy steps",
                             self.kept_checkpoint()) from None
        except BaseException:
            self.run_dir.remove_stale_checkpoints()
            raise
        self.checkpointed_steps = steps

    def kept_checkpoint(self) -> str:
        """Which checkpoint a failed run leaves behind, for its error message."""
        latest = self.run_dir.latest_checkpoint()
        if latest is None:
            return "no checkpoint was written yet"
        path, state = latest
        return f"the last good checkpoint {path} ({state['policy_steps']} policy steps) is kept"

    def _weights_finite(self) -> bool:
        model = getattr(self.agent, "model", None)
        params = list(model.policy.parameters()) if model is not None else []
        return all(bool(torch.isfinite(p).all()) for p in params) and _all_finite(self.method.state_dict())

    def _check_finite(self) -> None:
        if not self._weights_finite():
            raise TrainingDivergedError(
                f"agent or method weights became NaN or infinite after {self.agent.num_timesteps} policy steps; "
                "lower agent.learning_rate"
            )

    def check_losses(self, logged: dict[str, Any]) -> None:
        """Stop on a NaN or infinite loss among the values the agent logged (``train/..._loss``).

        Only losses: other logged figures (SB3's explained variance, say) may be NaN in a healthy run.
        """
        for key, value in logged.items():
            if key.startswith("train/") and "loss" in key and isinstance(value, int | float) \
                    and not math.isfinite(value):
                raise TrainingDivergedError(
                    f"agent loss {key} became {value} after {self.agent.num_timesteps} policy steps; "
                    "lower agent.learning_rate"
                )

    def run(self) -> dict[str, Any]:
        """Train (or continue) the run to its full budget, evaluate it and write ``results.json``.

        A NaN or infinite loss or weight stops it with TrainingDivergedError (exit code 3), whose
        message names the checkpoint that is kept. The run directory's lock is given back at the end.
        """
        try:
            return self._run()
        except TrainingDivergedError as exc:
            raise TrainingDivergedError(f"{exc}; {self.kept_checkpoint()}") from None
        finally:
            self.run_dir.unlock()

    def _learn(self, steps: int) -> None:
        try:
            self.agent.learn(steps, [*self.method.callbacks(), _Loop(self)])
        except TrainingDivergedError:
            raise
        except Exception as exc:  # e.g. torch refusing a NaN distribution: report the cause, not the symptom
            if not self._weights_finite():
                raise TrainingDivergedError(
                    f"agent or method weights became NaN or infinite after {self.agent.num_timesteps} policy "
                    f"steps ({type(exc).__name__} in the agent); lower agent.learning_rate"
                ) from None
            raise

    def _run(self) -> dict[str, Any]:
        started = Stopwatch()
        if not self._restore():
            self.pretrain()
            self.agent = self._build_agent()
            self.checkpoint()
        remaining = self.policy_budget - self.agent.num_timesteps - self.method.extra_env_steps
        self.progress.start("policy", total=self.policy_budget, done=self.agent.num_timesteps)
        if remaining > 0:
            self._learn(remaining)
        self.progress.finish("policy")
        if self.checkpointed_steps != self.agent.num_timesteps:
            self.checkpoint()
        results = self.results(self.evaluate(), started)
        with guard_disk(self.run_dir.results_path, "writing the results", "the final checkpoint is kept; "
                        "`metazoo evaluate RUN_DIR` evaluates it again"):
            write_json(self.run_dir.results_path, results)
        self.progress.message(f"[done] {self.run_dir.path}: {summary_line(results)}")
        return results

    def results(self, regimes: dict[str, Any], clock: Stopwatch) -> dict[str, Any]:
        """The run's ``results.json``. Times are this process's (a resumed run counts from its resume);
        ``cpu_time_s`` is the process's CPU time, which other jobs on the machine do not inflate."""
        s = self.exp.settings
        policy_steps = self.agent.num_timesteps
        return {
            "method": self.exp.method_cls.name, "agent": self.exp.agent_cls.name,
            "family": self.exp.family_cls.name, "preset": s.preset, "seed": s.seed,
            "metric": self.sampler.metric,
            "env_steps": {"offline": self.offline_steps, "policy": policy_steps,
                          "method": self.method.extra_env_steps,
                          "total": self.offline_steps + policy_steps + self.method.extra_env_steps,
                          "budget": s.total_steps},
            "eval_episodes": s.eval_episodes,
            "method_summary": self.method.summary(),
            "regimes": regimes,
            "wall_time_s": round(clock.wall(), 1),
            "cpu_time_s": round(clock.cpu(), 1),
        }


class Stopwatch:
    """Wall-clock and CPU seconds (this process, every thread) since it was made."""

    def __init__(self) -> None:
        self._wall, self._cpu = time.monotonic(), time.process_time()

    def wall(self) -> float:
        return time.monotonic() - self._wall

    def cpu(self) -> float:
        return time.process_time() - self._cpu


def check_budget(exp: Experiment) -> None:
    """Refuse, before anything runs or is written, a budget that leaves the agent nothing to learn from.

    The offline phase of a method is its config's ``offline_steps`` (the convention of every built-in
    method); the policy budget is what remains of ``experiment.total_steps``.
    """
    s = exp.settings
    offline = int(getattr(exp.method, "offline_steps", 0) or 0)
    policy = s.total_steps - offline
    if policy <= 0:
        raise ConfigError(f"experiment.total_steps={s.total_steps} leaves no policy steps after "
                          f"method.offline_steps={offline} offline transitions; raise experiment.total_steps "
                          "or lower method.offline_steps")
    batch = getattr(exp.agent, "batch_size", None)
    if isinstance(batch, int) and batch > policy:
        raise ConfigError(f"agent.batch_size={batch} is larger than the {policy} policy steps of the budget; "
                          "lower agent.batch_size or raise experiment.total_steps")


def _all_finite(state: Any) -> bool:
    """Whether every floating-point tensor in a (nested) state dict is finite."""
    if isinstance(state, torch.Tensor):
        return not state.is_floating_point() or bool(torch.isfinite(state).all())
    if isinstance(state, dict):
        return all(_all_finite(v) for v in state.values())
    if isinstance(state, list | tuple):
        return all(_all_finite(v) for v in state)
    return True


def reevaluate(path: str | Path, episodes: int | None = None, progress: Progress | None = None) -> dict[str, Any]:
    """Evaluate the latest checkpoint of a saved run again; written to ``evaluation.json``."""
    trainer = Trainer.resume(path, progress)
    try:
        if not trainer.load_latest():
            raise RunDirError(f"{path} has no checkpoint to evaluate; train it first")
        started = Stopwatch()
        results = trainer.results(trainer.evaluate(episodes), started)
        write_json(trainer.run_dir.path / "evaluation.json", results)
    finally:
        trainer.run_dir.unlock()
    return results


__all__ = ["Trainer", "check_budget", "reevaluate", "summary_line"]
