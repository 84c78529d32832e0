"""``metazoo bench``: a grid of runs over methods x agents x families x seeds, then the report.

    metazoo bench --methods emerald,varibad,sac --agents sac --families pendulum --seeds 8 --preset cpu

Each cell (method, agent, family, seed, preset) has a fixed run directory under ``--out``, so the grid
is resumable: a finished cell (``results.json`` present) is skipped, a half-finished one continues from
its latest checkpoint (``metazoo train --resume``), a new one starts. Every cell runs in its own
subprocess, so a crash or a kill of one leaves the others running.

Two workers never take the same cell: a worker claims a cell with an exclusive ``flock`` on
``OUT/.bench/locks/<cell>.lock`` and hands that lock's file descriptor to the training process, so the
claim lasts exactly as long as either of them lives (a killed worker frees its cell; an orphaned
training process keeps it). The same locks let several ``metazoo bench`` processes on machines that
share ``--out`` split one grid between them. Executors: ``local`` (threads driving subprocesses,
``--workers N``) and ``ray`` (one Ray task per cell, on a local instance or an existing cluster).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from metazoo.errors import ConfigError, MetazooError
from metazoo.rundir import RESULTS, lock_file, read_json, write_json

STATE_DIR = ".bench"
MANIFEST = "bench.json"
EVENTS = "events.jsonl"
#: The method that trains an agent on the raw observation: ``--methods ppo`` means it with PPO.
PLAIN_METHOD = "none"


@dataclass(frozen=True)
class Cell:
    """One run of the grid."""

    method: str
    agent: str
    family: str
    seed: int
    preset: str

    @property
    def name(self) -> str:
        return f"{self.method}-{self.agent}-{self.family}-{self.preset}-s{self.seed}"


@dataclass(frozen=True)
class GridSettings:
    """What every cell shares besides its coordinates: config file, ``--set`` overrides, retries."""

    out: str
    overrides: tuple[str, ...] = ()
    config_file: str | None = None
    retries: int = 1

    @property
    def fingerprint(self) -> dict[str, Any]:
        text = Path(self.config_file).read_text() if self.config_file else ""
        return {"overrides": list(self.overrides),
                "config_sha256": hashlib.sha256(text.encode()).hexdigest() if self.config_file else None}


# --- the grid ---------------------------------------------------------------------------------
def parse_seeds(text: str) -> list[int]:
    """``8`` -> seeds 0..7; ``0,3,5`` -> those (``4,`` -> seed 4 alone); ``10-13`` -> 10..13."""
    try:
        if "," in text:
            seeds = [int(s) for s in text.split(",") if s.strip()]
        elif "-" in text.strip("-"):
            lo, hi = (int(s) for s in text.split("-", 1))
            if lo > hi:
                raise ConfigError(f"--seeds {text!r} is a range from high to low; write it low-high, "
                                  f"e.g. --seeds {hi}-{lo}")
            seeds = list(range(lo, hi + 1))
        else:
            count = int(text)
            if count == 0:
                raise ConfigError("--seeds 0 is a count of no seeds; for seed 0 alone pass a list "
                                  "(--seeds 0,) or a range (--seeds 0-0)")
            seeds = list(range(count))
    except ValueError:
        raise ConfigError(f"--seeds {text!r} is not a count (8), a list (0,3,5) or a range (10-13)") from None
    if not seeds or min(seeds) < 0:
        raise ConfigError(f"--seeds {text!r} gives no non-negative seed; pass e.g. --seeds 8")
    return sorted(set(seeds))


def _names(text: str) -> list[str]:
    return [s.strip() for s in text.split(",") if s.strip()]


def expand_grid(methods: Iterable[str], agents: Iterable[str], families: Iterable[str], seeds: Iterable[int],
                preset: str) -> tuple[list[Cell], list[str]]:
    """The cells of the grid and a note for each combination that cannot run (and is left out).

    An agent name among the methods (``ppo``, ``sac``) is the plain baseline of that agent: method
    ``none`` with that agent only.
    """
    from metazoo import plugins
    from metazoo.errors import IncompatibleError
    from metazoo.experiment import choose_action_kind

    reg = plugins.registry()
    agents = list(agents)
    for a in agents:
        reg.get("agent", a)
    pairs: list[tuple[str, str]] = []
    for m in methods:
        if m not in reg.names("method") and m in reg.names("agent"):
            pairs.append((PLAIN_METHOD, m))
            continue
        pairs += [(m, a) for a in agents]
    cells: list[Cell] = []
    skipped: list[str] = []
    for family in families:
        family_cls = reg.get("task_sampler", family)
        for m, a in dict.fromkeys(pairs):
            method_cls, agent_cls = reg.get("method", m), reg.get("agent", a)
            if method_cls.agents is not None and a not in method_cls.agents:
                skipped.append(f"{m} with {a}: the method works with {', '.join(method_cls.agents)} only")
                continue
            try:
                choose_action_kind(family_cls, agent_cls)
            except IncompatibleError as exc:
                skipped.append(f"{m} with {a} on {family}: {exc}")
                continue
            cells += [Cell(m, a, family, s, preset) for s in seeds]
    return cells, skipped


def cell_dir(out: str | Path, cell: Cell) -> Path:
    return Path(out) / cell.name


def cell_state(run_dir: Path) -> str:
    """``done`` (results written), ``partial`` (a run directory to resume) or ``new``."""
    if (run_dir / RESULTS).is_file():
        return "done"
    if (run_dir / "config.yaml").is_file():
        return "partial"
    return "new"


def train_command(cell: Cell, settings: GridSettings, state: str) -> list[str]:
    """The ``metazoo train`` command line that runs (or resumes) ``cell``."""
    run_dir = str(cell_dir(settings.out, cell))
    base = [sys.executable, "-m", "metazoo.cli", "train"]
    if state == "partial":
        return [*base, "--resume", run_dir]
    cmd = [*base, "--method", cell.method, "--agent", cell.agent, "--family", cell.family,
           "--preset", cell.preset, "--seed", str(cell.seed), "--run-dir", run_dir]
    if settings.config_file:
        cmd += ["--config", settings.config_file]
    for item in overrides_for(cell.method, settings.overrides):
        cmd += ["--set", item]
    return cmd


def overrides_for(method: str, overrides: Iterable[str]) -> list[str]:
    """The ``--set`` items that apply to ``method``: plain ones, and ``METHOD:section.key=value`` ones."""
    out = []
    for item in overrides:
        key, sep, value = item.partition("=")
        target, colon, key = key.rpartition(":")
        if not colon or target == method:
            out.append(f"{key}{sep}{value}")
    return out


def check_manifest(settings: GridSettings) -> None:
    """Record the shared settings in ``OUT/bench.json``; refuse to mix cells made with other settings."""
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / MANIFEST
    mine = settings.fingerprint
    if path.is_file():
        theirs = read_json(path)
        if theirs != mine:
            raise ConfigError(
                f"{out} holds a grid made with other --set/--config settings ({theirs['overrides']}); "
                "pass another --out or the same settings"
            )
        return
    write_json(path, mine)


# --- one cell -----------------------------------------------------------------------------------
_LIVE: set[subprocess.Popen] = set()
_LIVE_LOCK = threading.Lock()


def _event(out: Path, **record: Any) -> None:
    """Append one line to ``OUT/.bench/events.jsonl`` (one short write, atomic on POSIX)."""
    line = json.dumps({"time": round(time.time(), 3), **record}) + "\n"
    fd = os.open(out / STATE_DIR / EVENTS, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line.encode())
    finally:
        os.close(fd)


def _claim(out: Path, cell: Cell) -> int | None:
    """An open fd holding the cell's exclusive lock, or None if another worker holds it."""
    locks = out / STATE_DIR / "locks"
    locks.mkdir(parents=True, exist_ok=True)
    return lock_file(locks / f"{cell.name}.lock")


def _train(cell: Cell, settings: GridSettings, state: str, lock_fd: int) -> int:
    """Run one attempt in its own session; the child inherits the lock. Returns its exit status."""
    out = Path(settings.out)
    logs = out / STATE_DIR / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    with open(logs / f"{cell.name}.log", "ab") as log:
        proc = subprocess.Popen(train_command(cell, settings, state), stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, pass_fds=(lock_fd,))
        with _LIVE_LOCK:
            _LIVE.add(proc)
        _event(out, cell=cell.name, event="resume" if state == "partial" else "start", pid=proc.pid)
        try:
            return proc.wait()
        finally:
            with _LIVE_LOCK:
                _LIVE.discard(proc)


def run_cell(cell: Cell, settings: GridSettings) -> dict[str, Any]:
    """Claim, run (or resume, retrying after a kill) and release one cell; returns its outcome.

    Outcome ``status``: ``done`` (finished now), ``skipped`` (finished before), ``busy`` (another
    worker holds it) or ``failed`` (with the exit status and the log file).
    """
    out = Path(settings.out)
    (out / STATE_DIR).mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    outcome: dict[str, Any] = {"cell": cell.name, "run_dir": str(cell_dir(out, cell))}
    fd = _claim(out, cell)
    if fd is None:
        return {**outcome, "status": "busy"}
    try:
        rc = 0
        for attempt in range(settings.retries + 1):
            state = cell_state(cell_dir(out, cell))
            if state == "done":
                return {**outcome, "status": "skipped" if attempt == 0 else "done",
                        "seconds": round(time.monotonic() - started, 1)}
            rc = _train(cell, settings, state, fd)
            done = cell_state(cell_dir(out, cell)) == "done"
            _event(out, cell=cell.name, event="done" if done and rc == 0 else "failed", rc=rc)
            if rc == 0 and done:
                return {**outcome, "status": "done", "seconds": round(time.monotonic() - started, 1)}
            if rc >= 0:  # an error of the run itself (bad config, divergence): retrying will not help
                break
        log = out / STATE_DIR / "logs" / f"{cell.name}.log"
        return {**outcome, "status": "failed", "rc": rc, "log": str(log)}
    finally:
        os.close(fd)


def stop_live_runs() -> None:
    """Terminate the training processes this process started (on Ctrl-C)."""
    with _LIVE_LOCK:
        procs = list(_LIVE)
    for proc in procs:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            continue


# --- executors ----------------------------------------------------------------------------------
def run_local(cells: Sequence[Cell], settings: GridSettings, workers: int,
              on_outcome: Callable[[dict[str, Any]], None]) -> list[dict[str, Any]]:
    """Run the cells with ``workers`` threads, each driving one training subprocess at a time."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    outcomes = []
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        futures = [pool.submit(run_cell, c, settings) for c in cells]
        for future in as_completed(futures):
            outcomes.append(future.result())
            on_outcome(outcomes[-1])
    except KeyboardInterrupt:
        pool.shutdown(wait=False, cancel_futures=True)
        stop_live_runs()
        raise
    pool.shutdown()
    return outcomes


def run_ray(cells: Sequence[Cell], settings: GridSettings, address: str | None, workers: int,
            cpus_per_cell: float, on_outcome: Callable[[dict[str, Any]], None]) -> list[dict[str, Any]]:
    """One Ray task per cell. ``address``: a cluster (``auto``, ``ray://host:10001``) or ``local``.

    On a cluster, ``--out`` must be a folder every node sees at the same path (NFS, a shared disk).
    An already initialised Ray (``ray.init`` by the caller) is used as it is.
    """
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs Ray: pip install 'metazoo[ray]'") from None
    if not ray.is_initialized():
        if address in (None, "", "local"):
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    task = ray.remote(run_cell).options(num_cpus=cpus_per_cell, max_retries=settings.retries)
    pending = {task.remote(c, settings): c for c in cells}
    outcomes = []
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                cell = pending.pop(ref)
                try:
                    outcomes.append(ray.get(ref))
                except Exception as exc:  # the task's worker died more often than max_retries
                    outcomes.append({"cell": cell.name, "status": "failed", "rc": None, "error": repr(exc),
                                     "run_dir": str(cell_dir(settings.out, cell))})
                on_outcome(outcomes[-1])
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    return outcomes


# --- the command --------------------------------------------------------------------------------
class _Ticker:
    """Progress lines: each finished cell, how many are left, and an ETA."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total, self.quiet = total, quiet
        self.count = 0
        self.started = time.monotonic()

    def __call__(self, outcome: dict[str, Any]) -> None:
        self.count += 1
        if self.quiet:
            return
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.count * (self.total - self.count)
        extra = f" (rc {outcome.get('rc')}, log {outcome.get('log')})" if outcome["status"] == "failed" else ""
        print(f"[bench] {self.count}/{self.total} {outcome['status']:7s} {outcome['cell']}{extra}  "
              f"elapsed {elapsed:.0f}s ETA {eta:.0f}s", file=sys.stderr, flush=True)


def run_grid(cells: Sequence[Cell], settings: GridSettings, *, executor: str = "local", workers: int = 2,
             address: str | None = None, cpus_per_cell: float = 1.0, quiet: bool = False) -> list[dict[str, Any]]:
    """Run every cell not finished yet; returns one outcome per cell."""
    check_manifest(settings)
    ticker = _Ticker(len(cells), quiet)
    if executor == "local":
        return run_local(cells, settings, workers, ticker)
    if executor == "ray":
        return run_ray(cells, settings, address, workers, cpus_per_cell, ticker)
    raise ConfigError(f"unknown executor {executor!r}; valid executors: local, ray")


def validate_cells(cells: Sequence[Cell], settings: GridSettings) -> None:
    """Resolve every cell's config and check its budget, so that a bad one stops the grid before anything is written."""
    from metazoo.experiment import resolve
    from metazoo.train import check_budget

    for cell in cells:
        try:
            check_budget(resolve(method=cell.method, agent=cell.agent, family=cell.family, preset=cell.preset,
                                 seed=cell.seed, config_file=settings.config_file,
                                 overrides=overrides_for(cell.method, settings.overrides)))
        except MetazooError as exc:
            raise type(exc)(f"cell {cell.name}: {exc}") from None


def cmd_bench(args: argparse.Namespace) -> int:
    seeds = parse_seeds(args.seeds)
    cells, skipped = expand_grid(_names(args.methods), _names(args.agents), _names(args.families), seeds,
                                 args.preset)
    for note in skipped:
        print(f"[bench] left out: {note}", file=sys.stderr)
    if not cells:
        raise ConfigError("the grid is empty; check --methods, --agents and --families (see `metazoo list`)")
    # Absolute paths: a cell may run in another working directory (a Ray worker, another machine).
    config = str(Path(args.config).resolve()) if args.config else None
    settings = GridSettings(out=str(Path(args.out).resolve()), overrides=tuple(args.overrides), config_file=config,
                            retries=args.retries)
    validate_cells(cells, settings)
    if args.dry_run:
        for c in cells:
            print(f"{cell_state(cell_dir(args.out, c)):8s} {cell_dir(args.out, c)}")
        return 0
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers} must be at least 1")
    try:
        outcomes = run_grid(cells, settings, executor=args.executor, workers=args.workers, address=args.address,
                            cpus_per_cell=args.cpus_per_cell, quiet=args.quiet)
    except KeyboardInterrupt:
        raise MetazooError("interrupted; rerun the same command to resume the unfinished cells") from None
    finished = [cell_dir(args.out, c) for c in cells if cell_state(cell_dir(args.out, c)) == "done"]
    if args.report and finished:
        from metazoo.apps.report import write_report

        text = write_report(finished, Path(args.out) / "report", figures=args.figures, pca=args.figures,
                            iqm=args.iqm)
        print(text)
    bad = [o for o in outcomes if o["status"] in ("failed", "busy")]
    if bad:
        listed = ", ".join(f"{o['cell']} ({o['status']})" for o in bad[:5])
        raise MetazooError(f"{len(bad)} of {len(cells)} cells are not finished: {listed}; rerun the same "
                           "command to resume them (logs in " + str(Path(args.out) / STATE_DIR / "logs") + ")")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="run a grid of methods x agents x families x seeds (resumable, parallel), then report",
        description="Run every cell of the grid that is not finished yet, each in its own process, then "
                    "write the paper-style tables and figures to OUT/report. Rerunning the same command "
                    "skips finished cells and resumes killed ones from their last checkpoint.",
    )
    p.add_argument("--methods", required=True,
                   help="comma-separated methods, e.g. emerald,varibad,sac; an agent name (ppo, sac) means "
                        f"the plain baseline, method {PLAIN_METHOD!r} with that agent")
    p.add_argument("--agents", default="sac", help="comma-separated agents for the methods (default: sac)")
    p.add_argument("--families", default="pendulum", help="comma-separated task families (default: pendulum)")
    p.add_argument("--seeds", default="8", help="a count (8: seeds 0-7), a list (0,3,5) or a range (10-17)")
    p.add_argument("--preset", default="cpu", help="budget preset: cpu (minutes) or paper (default: cpu)")
    p.add_argument("--config", help="YAML file of settings every cell shares")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one setting in every cell (repeatable); METHOD:SECTION.KEY=VALUE only in "
                        "that method's cells, e.g. --set emerald:method.epochs=5")
    p.add_argument("--out", default="runs/bench", help="folder of the grid's run directories (default: runs/bench)")
    p.add_argument("--workers", type=int, default=2, help="cells run at once by the local executor (default: 2)")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local processes (default) or Ray tasks (pip install 'metazoo[ray]')")
    p.add_argument("--address", help="Ray cluster address (auto, ray://host:10001); default or 'local': "
                                     "start a local Ray instance with --workers CPUs")
    p.add_argument("--cpus-per-cell", type=float, default=1.0, help="CPUs Ray reserves per cell (default: 1)")
    p.add_argument("--retries", type=int, default=1,
                   help="resume a cell killed by a signal this many times in the same bench (default: 1)")
    p.add_argument("--dry-run", action="store_true", help="list the cells and their state; run nothing")
    p.add_argument("--no-report", dest="report", action="store_false", help="do not write the report")
    p.add_argument("--no-figures", dest="figures", action="store_false", help="tables only, no PNG figures")
    p.add_argument("--iqm", action="store_true", help="add IQM tables with bootstrap confidence intervals")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_bench)


__all__ = ["Cell", "GridSettings", "add_parser", "cell_dir", "cell_state", "expand_grid", "parse_seeds",
           "run_cell", "run_grid"]
