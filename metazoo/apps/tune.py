"""``metazoo tune`` (DESIGN §10): the paper's shared tuning grid, run with Optuna, scored on validation tasks.

Every method gets the same grid (the paper's Appendix N): ``agent.gamma`` in {0.9, 0.95, 0.99} times
``agent.learning_rate`` in {1e-3, 1e-4, 1e-5}. Each trial is one grid cell: it trains on the training
tasks minus a held-out validation split, once per seed, and its value is the mean validation score over
the seeds. The test regimes (moderate / extreme, or test) are never looked at::

    metazoo tune --method none --agent ppo --family cartpole --seeds 3 --workers 2
    metazoo tune ... --storage postgresql://user:password@host/db      # many machines, one study
    metazoo train --config tuning/<study>/best.yaml

Workers share one Optuna study (GridSampler) in any Optuna storage. On an RDB storage (SQLite, the
default, or PostgreSQL) trials send heartbeats, so a killed worker's trial is failed and retried
(Optuna's RetryHeartbeatStaleTrialCallback). Each cell is evaluated exactly once: a trial that finds
its cell claimed by a trial with a lower number (or the ``--max-trials`` budget used up) ends at once
as a skipped trial, without training.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import multiprocessing
import re
import shutil
import sys
import time
import warnings
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from metazoo.config import SECTIONS, to_yaml
from metazoo.errors import ConfigError, MetazooError, TrainingDivergedError
from metazoo.experiment import Experiment, add_experiment_arguments, resolve
from metazoo.interfaces import TaskDistribution, TaskSets
from metazoo.rundir import write_atomic, write_json

if TYPE_CHECKING:
    import optuna

#: The paper's Appendix N grid, the same for every method.
SHARED_SPACE: dict[str, list[Any]] = {"agent.gamma": [0.9, 0.95, 0.99], "agent.learning_rate": [1e-3, 1e-4, 1e-5]}
VALIDATION = "validation"
STUDY_ATTR = "metazoo"
SKIPPED = "metazoo.skipped"  # user attr of a trial that ended without training: "duplicate" / "max_trials"
DIVERGED = "metazoo.diverged"  # user attr of a trial whose training diverged (its cell counts as done)
DONE_STATES = ("COMPLETE", "PRUNED")


@dataclass
class TuneSpec:
    """Everything a tuning worker needs; plain data, so that worker processes can receive it."""

    method: str | None = None
    agent: str | None = None
    family: str | None = None
    preset: str | None = None
    seed: int | None = None
    config: str | None = None
    overrides: list[str] = field(default_factory=list)
    seeds: int = 3
    storage: str | None = None
    study_name: str | None = None
    out: str | None = None
    workers: int = 1
    max_trials: int | None = None
    space: str = "shared"
    validation_fraction: float = 0.2
    prune: bool = True
    heartbeat: int = 60
    plots: bool = True
    quiet: bool = False


# --- protocol: search space, validation split, cells ----------------------------------------------


def search_space(method: str, agent: str, family: str, extended: bool = False) -> tuple[dict[str, list], dict]:
    """The grid (axis -> values) and where each axis came from; plugin axes only when ``extended``."""
    from metazoo import plugins

    space = {k: list(v) for k, v in SHARED_SPACE.items()}
    sources = dict.fromkeys(space, "shared (paper App. N)")
    if not extended:
        return space, sources
    for plugin, axes in plugins.tune_search_space(method, agent, family, space):
        for key, values in dict(axes).items():
            if key in space:
                raise ConfigError(f"plugin {plugin!r} returns tuning axis {key!r}, which is already in the grid "
                                  f"(from {sources[key]}); a plugin may only add new axes")
            if key.split(".")[0] not in SECTIONS or "." not in key or not isinstance(values, list | tuple) \
                    or not values:
                raise ConfigError(f"plugin {plugin!r} returns tuning axis {key!r}: {values!r}; an axis is "
                                  "'section.key' with a non-empty list of values, e.g. {'method.beta': [0.1, 1.0]}")
            space[key] = list(values)
            sources[key] = f"plugin {plugin}"
    return space, sources


def cells(space: dict[str, list]) -> list[dict[str, Any]]:
    """Every grid cell as ``{axis: value}``, in a fixed order."""
    keys = sorted(space)
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(space[k] for k in keys))]


def cell_key(params: dict[str, Any]) -> tuple:
    return tuple(sorted(params.items()))


def validation_split(sets: TaskSets, fraction: float) -> dict[str, tuple[TaskDistribution, ...]]:
    """``{"train": ..., "validation": ...}``: per training environment, a fixed ``fraction`` of its tasks held out.

    The held-out tasks are drawn with a seed taken from the environment's name, so every trial and
    every seed of a study uses the same split. Tasks that also occur in a test regime are never
    chosen; the test regimes themselves are dropped.
    """
    if not 0 < fraction < 1:
        raise ConfigError(f"--validation-fraction {fraction} must lie strictly between 0 and 1, e.g. 0.2")
    test_ids = {t.id for regime, dists in sets.items() if regime != "train" for d in dists for t in d.tasks}
    train, held = [], []
    for dist in sets["train"]:
        pool = [i for i, t in enumerate(dist.tasks) if t.id not in test_ids]
        n_val = max(1, round(fraction * len(dist.tasks)))
        if n_val >= len(dist.tasks) or n_val > len(pool):
            raise ConfigError(f"training environment {dist.name!r} has {len(dist.tasks)} task(s), too few to hold "
                              f"out {fraction:g} of them for validation; lower --validation-fraction")
        rng = np.random.default_rng(zlib.crc32(dist.name.encode()))
        chosen = set(rng.choice(pool, size=n_val, replace=False).tolist())
        held.append(TaskDistribution(name=dist.name, tasks=tuple(t for i, t in enumerate(dist.tasks) if i in chosen)))
        train.append(TaskDistribution(name=dist.name,
                                      tasks=tuple(t for i, t in enumerate(dist.tasks) if i not in chosen)))
    return {"train": tuple(train), VALIDATION: tuple(held)}


def resolve_cell(spec: TuneSpec, params: dict[str, Any], seed: int | None = None) -> Experiment:
    """The experiment of one grid cell: the user's settings with the cell's values laid over them."""
    overrides = [*spec.overrides, *(f"{k}={v!r}" for k, v in params.items())]
    return resolve(method=spec.method, agent=spec.agent, family=spec.family, preset=spec.preset,
                   seed=spec.seed if seed is None else seed, config_file=spec.config, overrides=overrides)


def score_of(results: dict[str, Any], metric: str) -> float:
    """The validation figure of an evaluation: success rate or mean return."""
    r = results[VALIDATION]
    return float(r["success"] if metric == "success" else r["mean"])


# --- the study ---------------------------------------------------------------------------------------


#: Seconds a PostgreSQL connection may take before the storage counts as unreachable.
CONNECT_TIMEOUT_S = 10


def make_storage(url: str, heartbeat: int) -> Any:
    """An Optuna storage for ``url``: an RDB URL (with heartbeats and retries) or ``journal:PATH``."""

    if url.startswith("journal:") or url.endswith((".journal", ".log")):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        return JournalStorage(JournalFileBackend(url.removeprefix("journal:")))
    if "://" not in url:
        raise ConfigError(f"--storage {url!r} is neither an RDB URL (sqlite:///study.db, "
                          "postgresql://user:password@host/db) nor a journal file (journal:study.journal)")
    engine = ({"connect_args": {"timeout": 60}} if url.startswith("sqlite") else
              {"pool_pre_ping": True, "connect_args": {"connect_timeout": CONNECT_TIMEOUT_S}}
              if url.startswith("postgres") else {"pool_pre_ping": True})
    try:
        return _rdb_storage(url, engine, heartbeat)
    except (ImportError, ModuleNotFoundError) as exc:
        raise ConfigError(f"--storage {url.split('://')[0]}://...: driver missing ({exc}); for PostgreSQL "
                          "`pip install metazoo[postgres]`") from None
    except Exception as exc:  # SQLAlchemy's connection and URL errors
        raise ConfigError(f"--storage {_without_password(url)}: cannot open it ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0]}); check the URL and that the server runs") from None


def _without_password(url: str) -> str:
    """``url`` as it may be printed: scheme, user, host and database kept, the password masked."""
    return re.sub(r"(://[^:/@]*:)[^@]*@", r"\1***@", url)


def _rdb_storage(url: str, engine: dict[str, Any], heartbeat: int, attempts: int = 5) -> optuna.storages.RDBStorage:
    """An RDB storage; workers that start together race to create its tables, so the loser retries."""
    import optuna
    import sqlalchemy.exc

    for attempt in range(attempts):
        try:
            return optuna.storages.RDBStorage(
                url, engine_kwargs=engine, heartbeat_interval=heartbeat,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3),
            )
        except (sqlalchemy.exc.OperationalError, sqlalchemy.exc.IntegrityError) as exc:
            racing = "already exists" in str(exc) or "UNIQUE constraint failed: alembic_version" in str(exc)
            if not racing or attempt == attempts - 1:
                raise
            time.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")


def study_record(spec: TuneSpec, exp: Experiment, space: dict, sources: dict) -> dict[str, Any]:
    """What the study was run with; stored in the study, checked when it is resumed."""
    s = exp.settings
    return {
        "protocol": "shared grid (paper App. N), scored on validation tasks held out from the training tasks",
        "experiment": {"method": s.method, "agent": s.agent, "family": s.family, "preset": s.preset,
                       "seed": s.seed, "overrides": list(spec.overrides)},
        "space_name": spec.space, "space": space, "space_sources": sources,
        "seeds": spec.seeds, "validation_fraction": spec.validation_fraction,
    }


def open_study(spec: TuneSpec, record: dict[str, Any]) -> optuna.Study:
    """Create the study or load it; a study run with other settings is refused."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    pruner = optuna.pruners.MedianPruner() if spec.prune else optuna.pruners.NopPruner()
    study = optuna.create_study(
        study_name=spec.study_name, storage=make_storage(spec.storage, spec.heartbeat), load_if_exists=True,
        sampler=optuna.samplers.GridSampler(record["space"], seed=0), pruner=pruner, direction="maximize",
    )
    stored = study.user_attrs.get(STUDY_ATTR)
    if stored is None:
        study.set_user_attr(STUDY_ATTR, record)
        return study
    for key in ("experiment", "space", "seeds", "validation_fraction"):
        if _jsonish(stored.get(key)) != _jsonish(record[key]):
            raise ConfigError(f"study {spec.study_name!r} was run with {key} {stored.get(key)!r}, not "
                              f"{record[key]!r}; pass the same settings to resume it, or a new --study-name")
    return study


def _jsonish(value: Any) -> str:
    import json

    return json.dumps(value, sort_keys=True)


def cell_of(trial: optuna.trial.FrozenTrial, space: dict[str, list]) -> tuple | None:
    """A trial's cell: its params or its enqueued params; None until the trial has drawn them."""
    params = trial.params if len(trial.params) == len(space) else trial.system_attrs.get("fixed_params")
    return cell_key(params) if params and len(params) == len(space) else None


def _claimed(t: optuna.trial.FrozenTrial) -> bool:
    """Whether a trial holds its cell: done, running, waiting, or diverged (a result too)."""
    return t.state.name in (*DONE_STATES, "RUNNING", "WAITING") or DIVERGED in t.user_attrs


def verdict(study: optuna.Study, number: int, cell: tuple, space: dict, cap: float, wait_s: float = 10.0) -> str:
    """"run", or why trial ``number`` must not train: "duplicate" or "max_trials".

    Trials are ranked by number: going through the lower-numbered trials that hold a cell, the first
    one per cell holds it, and at most ``cap`` cells are held. Every worker computes the same answer,
    so two workers that drew the same cell never both train it.
    """
    deadline = time.monotonic() + wait_s
    while True:
        earlier = [t for t in study.get_trials(deepcopy=False) if t.number < number and _claimed(t)]
        unknown = [t for t in earlier if t.state.name == "RUNNING" and cell_of(t, space) is None]
        if not unknown or time.monotonic() > deadline:  # a trial created just now gets its cell at once
            break
        time.sleep(0.2)
    held: set[tuple] = set()
    for t in earlier:
        c = cell_of(t, space)
        if c is not None and c not in held and len(held) < cap:
            held.add(c)
    if cell in held:
        return "duplicate"
    return "max_trials" if len(held) >= cap else "run"


# --- one trial ---------------------------------------------------------------------------------------


class _Skip(Exception):
    """A trial that ends without training (its cell is taken, or the budget of trials is spent)."""


def _trainer_class() -> type:
    from metazoo.train import Trainer

    class ReportingTrainer(Trainer):
        """A Trainer whose periodic evaluations are also reported to the trial, for pruning."""

        report: Any = None

        def log_eval(self, steps: int, results: dict[str, Any]) -> None:
            super().log_eval(steps, results)
            if self.report is not None:
                self.report(steps, results)

    return ReportingTrainer


class Objective:
    """Trains one grid cell once per seed on the training split; returns the mean validation score."""

    def __init__(self, spec: TuneSpec, space: dict[str, list]) -> None:
        self.spec = spec
        self.space = space
        self.cap = math.inf if spec.max_trials is None else spec.max_trials
        self.trainer_cls = _trainer_class()
        self.skips_in_a_row = 0

    def __call__(self, trial: optuna.Trial) -> float:
        params = {k: trial.suggest_categorical(k, v) for k, v in self.space.items()}
        outcome = verdict(trial.study, trial.number, cell_key(params), self.space, self.cap)
        self.skips_in_a_row = self.skips_in_a_row + 1 if outcome != "run" else 0
        if outcome != "run":
            trial.set_user_attr(SKIPPED, outcome)
            raise _Skip(outcome)
        scores: list[float] = []
        for i in range(self.spec.seeds):
            try:
                scores.append(self._run_seed(trial, params, i))
            except TrainingDivergedError as exc:
                trial.set_user_attr(DIVERGED, str(exc))
                raise
            trial.set_user_attr("seed_scores", scores)
        value = float(np.mean(scores))
        _say(self.spec, f"[trial {trial.number}] {_fmt(params)}: validation {value:.4g} (seeds {_fmt(scores)})")
        return value

    def _run_seed(self, trial: optuna.Trial, params: dict[str, Any], i: int) -> float:
        import optuna

        from metazoo.progress import Progress

        seed = int(self.spec.seed or 0) + i
        exp = resolve_cell(self.spec, params, seed)
        sets = validation_split(exp.family_cls(exp.family, seed=seed).task_sets(), self.spec.validation_fraction)
        path = Path(self.spec.out) / "trials" / f"trial-{trial.number:04d}" / f"seed-{seed}"
        trainer = self.trainer_cls.start(exp, path, Progress(enabled=False), sets)
        metric = trainer.sampler.metric
        offset = i * exp.settings.total_steps  # seeds run one after another on the step axis

        def report(steps: int, results: dict[str, Any]) -> None:
            trial.report(score_of(results, metric), offset + steps)
            if trial.should_prune():
                raise optuna.TrialPruned(f"validation below the median at step {offset + steps}")

        trainer.report = report
        trial.set_user_attr(f"run_dir_seed{seed}", str(path))
        return score_of(trainer.run()["regimes"], metric)


def _fmt(values: Any) -> str:
    if isinstance(values, dict):
        return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items())
    return ", ".join(f"{v:.4g}" for v in values)


def _say(spec: TuneSpec, text: str) -> None:
    if not spec.quiet:
        print(text, flush=True)


# --- workers -------------------------------------------------------------------------------------------


def grid_status(study: optuna.Study, space: dict[str, list]) -> dict[str, Any]:
    """Which cells are done (complete, pruned or diverged), held by a running or waiting trial, or free."""
    done: set[tuple] = set()
    busy: set[tuple] = set()
    tried: set[tuple] = set()
    waiting = 0
    for t in study.get_trials(deepcopy=False):
        c = cell_of(t, space)
        tried.add(c)
        if t.state.name in DONE_STATES or DIVERGED in t.user_attrs:
            done.add(c)
        elif t.state.name in ("RUNNING", "WAITING") and c is not None:
            busy.add(c)
        waiting += t.state.name == "WAITING"
    every = {cell_key(c) for c in cells(space)}
    return {"done": done & every, "busy": (busy - done) & every, "free": every - done - busy,
            "untried": every - tried, "waiting": waiting,
            "running": sum(t.state.name == "RUNNING" for t in study.get_trials(deepcopy=False))}


def enqueue_failed_cells(study: optuna.Study, space: dict[str, list]) -> int:
    """Give cells whose every trial failed (a crash, a skip, retries used up) a new trial. Returns how many."""
    status = grid_status(study, space)
    again = [c for c in cells(space) if cell_key(c) in status["free"] - status["untried"]]
    for params in again:
        study.enqueue_trial(params)
    return len(again)


def work(spec: TuneSpec) -> None:
    """One worker: runs trials until the grid is done, the trial budget is spent, or no cell is left to it.

    New trials are asked for only while a trial waits in the queue or a cell was never tried (the
    cells GridSampler still draws from); otherwise the worker waits for the running trials of other
    workers, which either finish or, killed, go stale and come back as retries.
    """
    import optuna

    space, record = study_setup(spec)
    study = open_study(spec, record)
    objective = Objective(spec, space)
    cap = objective.cap
    while True:
        status = grid_status(study, space)
        if len(status["done"]) >= min(cap, len(cells(space))) or objective.skips_in_a_row > len(cells(space)):
            return  # or the sampler only draws cells other trials hold: stop rather than loop
        if status["waiting"] or status["untried"]:
            study.optimize(objective, n_trials=1, catch=(_Skip, TrainingDivergedError))
        elif status["running"] and isinstance(study._storage, optuna.storages.RDBStorage):
            time.sleep(min(spec.heartbeat, 5))  # cells held elsewhere: wait for them to finish or go stale
            optuna.storages.fail_stale_trials(study)
        else:
            return


def study_setup(spec: TuneSpec) -> tuple[dict[str, list], dict[str, Any]]:
    """The grid of the study and the record stored with it."""
    exp = resolve_cell(spec, {})
    s = exp.settings
    space, sources = search_space(s.method, s.agent, s.family, spec.space == "extended")
    return space, study_record(spec, exp, space, sources)


def _worker_main(spec: TuneSpec) -> None:
    """Entry point of a worker process."""
    warnings.filterwarnings("ignore", category=UserWarning, module="stable_baselines3")
    work(spec)


def run_workers(spec: TuneSpec) -> None:
    """``spec.workers`` local workers: this process alone, or as many worker processes."""
    if spec.workers <= 1:
        work(spec)
        return
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_worker_main, args=(spec,), name=f"metazoo-tune-{i}") for i in range(spec.workers)]
    for p in procs:
        p.start()
    try:
        for p in procs:
            p.join()
    except KeyboardInterrupt:
        for p in procs:
            p.terminate()
        raise
    failed = [p.name for p in procs if p.exitcode != 0]
    if failed:
        raise MetazooError(f"tuning workers {', '.join(failed)} failed (see above); run the same command again "
                           "to resume the study")


# --- results -------------------------------------------------------------------------------------------


def trial_rows(study: optuna.Study, space: dict[str, list]) -> list[dict[str, Any]]:
    """One row per trial: number, state, the cell, the value and the per-seed scores."""
    rows = []
    for t in study.get_trials(deepcopy=False):
        state = t.state.name.lower()
        if SKIPPED in t.user_attrs:
            state = f"skipped ({t.user_attrs[SKIPPED]})"
        elif DIVERGED in t.user_attrs:
            state = "diverged"
        params = dict(t.params or t.system_attrs.get("fixed_params") or {})
        duration = (t.datetime_complete - t.datetime_start).total_seconds() \
            if t.datetime_complete and t.datetime_start else None
        rows.append({"trial": t.number, "state": state, **{k: params.get(k) for k in space},
                     "value": t.value, "seed_scores": " ".join(f"{s:.4g}" for s in t.user_attrs.get("seed_scores", [])),
                     "duration_s": None if duration is None else round(duration, 1)})
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return "(no trials)"
    keys = list(rows[0])
    text = [[k for k in keys]] + [["" if r[k] is None else (f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]))
                                   for k in keys] for r in rows]
    widths = [max(len(row[i]) for row in text) for i in range(len(keys))]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)) for row in text)


PLOTS = ("optimization_history", "intermediate_values", "slice", "contour", "param_importances", "timeline")


def save_plots(study: optuna.Study, folder: Path) -> list[str]:
    """Optuna's matplotlib plots as PNG files; a plot the study cannot draw yet is left out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna.visualization.matplotlib as vis

    folder.mkdir(parents=True, exist_ok=True)
    saved = []
    for name in PLOTS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                ax = getattr(vis, f"plot_{name}")(study)
            except (ValueError, RuntimeError, ZeroDivisionError):
                continue
        figure = (ax.flat[0] if isinstance(ax, np.ndarray) else ax).figure
        figure.savefig(folder / f"{name}.png", dpi=100, bbox_inches="tight")
        plt.close(figure)
        saved.append(name)
    return saved


def export(spec: TuneSpec, study: optuna.Study, space: dict[str, list]) -> dict[str, Any]:
    """Write best.yaml (a ``metazoo train --config`` file), best.json, trials.csv and plots/ into ``spec.out``."""
    out = Path(spec.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = trial_rows(study, space)
    with open(out / "trials.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["trial"])
        writer.writeheader()
        writer.writerows(rows)
    status = grid_status(study, space)
    summary: dict[str, Any] = {"study": spec.study_name, "storage": _public_url(spec.storage),
                               "cells": len(cells(space)), "cells_done": len(status["done"]),
                               "trials": len(rows), **study.user_attrs.get(STUDY_ATTR, {})}
    complete = [t for t in study.get_trials(deepcopy=False) if t.state.name == "COMPLETE"]
    if complete:
        best = max(complete, key=lambda t: t.value)
        exp = resolve_cell(spec, best.params)
        header = (f"# metazoo tune: best cell of study {spec.study_name!r} ({spec.space} space): "
                  f"{_fmt(best.params)}, mean validation score {best.value:.4g} over {spec.seeds} seed(s)\n")
        write_atomic(out / "best.yaml", header + to_yaml(exp.to_dict()))
        summary["best"] = {"trial": best.number, "params": best.params, "value": best.value,
                           "seed_scores": best.user_attrs.get("seed_scores")}
    summary["plots"] = save_plots(study, out / "plots") if spec.plots else []
    write_json(out / "best.json", summary)
    return summary


def _public_url(url: str | None) -> str | None:
    """The storage URL without its password."""
    if url and "@" in url and "://" in url:
        scheme, rest = url.split("://", 1)
        return f"{scheme}://***@{rest.rsplit('@', 1)[1]}"
    return url


# --- command line ----------------------------------------------------------------------------------------


def prepare(spec: TuneSpec) -> TuneSpec:
    """Fill in the defaults that depend on the experiment, and validate every cell before anything runs."""
    if spec.seeds < 1 or spec.workers < 1 or (spec.max_trials is not None and spec.max_trials < 1):
        raise ConfigError("--seeds, --workers and --max-trials must be at least 1")
    if spec.heartbeat < 1:
        raise ConfigError("--heartbeat must be at least 1 second")
    s = resolve_cell(spec, {}).settings
    name = spec.study_name or f"{s.method}-{s.agent}-{s.family}-{s.preset}"
    out = spec.out or str(Path("tuning") / name)
    storage = spec.storage or f"sqlite:///{Path(out).resolve() / 'study.db'}"
    spec = TuneSpec(**{**asdict(spec), "study_name": name, "out": out, "storage": storage, "seed": s.seed})
    from metazoo.train import check_budget

    for params in cells(study_setup(spec)[0]):
        exp = resolve_cell(spec, params)
        check_budget(exp)
        validation_split(exp.family_cls(exp.family, seed=s.seed).task_sets(), spec.validation_fraction)
    _open_out_and_storage(spec)
    return spec


def _open_out_and_storage(spec: TuneSpec) -> None:
    """Create the output folder and open the storage once; on failure a folder made here is removed again."""
    out = Path(spec.out)
    created = not out.exists()
    try:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--out {out}: cannot create it ({exc.strerror or exc}); pass a writable "
                              "folder") from None
        make_storage(spec.storage, spec.heartbeat)
    except BaseException:
        if created:
            shutil.rmtree(out, ignore_errors=True)
        raise


def tune(spec: TuneSpec) -> dict[str, Any]:
    """Run (or resume) the study with ``spec.workers`` local workers and export its results."""
    spec = prepare(spec)
    space, record = study_setup(spec)
    study = open_study(spec, record)
    again = enqueue_failed_cells(study, space)
    if again:
        _say(spec, f"[tune] {again} cell(s) whose trials failed get a new trial")
    _say(spec, f"[tune] study {spec.study_name!r} in {_public_url(spec.storage)}: {len(cells(space))} cells x "
               f"{spec.seeds} seed(s), {spec.workers} worker(s); results in {spec.out}")
    run_workers(spec)
    summary = export(spec, study, space)
    _say(spec, format_table(trial_rows(study, space)))
    best = summary.get("best")
    _say(spec, f"[tune] {summary['cells_done']}/{summary['cells']} cells done"
         + (f"; best {_fmt(best['params'])}: {best['value']:.4g} -> {Path(spec.out) / 'best.yaml'}" if best else ""))
    return summary


def cmd_tune(args: argparse.Namespace) -> int:
    spec = TuneSpec(
        method=args.method, agent=args.agent, family=args.family, preset=args.preset, seed=args.seed,
        config=args.config, overrides=list(args.overrides), seeds=args.seeds, storage=args.storage,
        study_name=args.study_name, out=args.out, workers=args.workers, max_trials=args.max_trials,
        space=args.space, validation_fraction=args.validation_fraction, prune=not args.no_prune,
        heartbeat=args.heartbeat, plots=not args.no_plots, quiet=args.quiet,
    )
    try:
        summary = tune(spec)
    except KeyboardInterrupt:
        print("metazoo: interrupted; run the same command again to resume the study", file=sys.stderr)
        return 130
    return 0 if summary["cells_done"] >= min(summary["cells"], spec.max_trials or summary["cells"]) else 1


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """The ``tune`` subcommand."""
    p = subparsers.add_parser("tune", help="tune a method on the shared grid (paper App. N) with Optuna",
                              description="Tune gamma x learning rate (and plugin axes with --space extended) "
                              "on validation tasks held out from the training tasks; writes best.yaml.")
    add_experiment_arguments(p)
    p.add_argument("--seeds", type=int, default=3, help="seeds per trial; the score is their mean (default: 3)")
    p.add_argument("--storage", help="Optuna storage: an RDB URL (sqlite:///x.db, postgresql://user:pw@host/db) "
                   "or journal:FILE (default: sqlite in --out)")
    p.add_argument("--study-name", help="study name (default: <method>-<agent>-<family>-<preset>)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default: 1)")
    p.add_argument("--max-trials", type=int, help="cells evaluated by all workers together, at most")
    p.add_argument("--out", help="folder of results and trial runs (default: tuning/<study-name>)")
    p.add_argument("--space", choices=("shared", "extended"), default="shared",
                   help="shared: the paper's grid for every method (default); extended: plus plugin axes")
    p.add_argument("--validation-fraction", type=float, default=0.2,
                   help="share of each training environment's tasks held out for validation (default: 0.2)")
    p.add_argument("--no-prune", action="store_true", help="no median pruning on intermediate evaluations")
    p.add_argument("--heartbeat", type=int, default=60,
                   help="seconds between trial heartbeats; a trial silent for twice that is retried (default: 60)")
    p.add_argument("--no-plots", action="store_true", help="do not draw Optuna's plots into OUT/plots")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_tune)
