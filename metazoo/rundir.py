"""The run directory (DESIGN §11): config, provenance, metrics, checkpoints and results.

Checkpoints are written into a fresh folder, completed by ``state.json``, and only then named in
``checkpoints/LATEST`` (an atomic rename), so a crash mid-write never leaves an unreadable one.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import platform
import shutil
import subprocess
import sys
from collections.abc import Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

from metazoo.errors import RunDirError

CONFIG = "config.yaml"
PROVENANCE = "provenance.json"
METRICS = "metrics.jsonl"
RESULTS = "results.json"
CHECKPOINTS = "checkpoints"
LATEST = "LATEST"
STATE = "state.json"
TRACKED_PACKAGES = ("torch", "stable-baselines3", "gymnasium", "mujoco", "metaworld", "pydantic", "pluggy",
                    "optuna", "numpy", "metazoo")


DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def disk_error(exc: OSError, path: Path, doing: str, kept: str = "") -> RunDirError:
    """A one-line error for an OSError while ``doing`` something in ``path``: what to free, what is kept."""
    kept = f"; {kept}" if kept else ""
    if exc.errno in DISK_FULL:
        return RunDirError(
            f"no space left on the disk holding {path} while {doing}{kept}; free space there (old runs, "
            "tensorboard logs, replay buffers) and resume with `metazoo train --resume RUN_DIR`"
        )
    return RunDirError(f"cannot write {path} while {doing}: {exc.strerror or exc}{kept}; check the disk "
                       "and the folder's permissions, then resume with `metazoo train --resume RUN_DIR`")


@contextlib.contextmanager
def guard_disk(path: Path, doing: str, kept: str = "") -> Iterator[None]:
    """Turn an OSError raised inside the block into the one-line RunDirError of ``disk_error``."""
    try:
        yield
    except OSError as exc:
        raise disk_error(exc, path, doing, kept) from None


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write ``path`` through a temporary file and a rename: readers see the old or the new file."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(text.encode() if isinstance(text, str) else text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def fsync_tree(path: Path) -> None:
    """Flush every file under ``path`` and the folder itself to disk (a power cut keeps them whole)."""
    for file in path.iterdir():
        if file.is_file():
            with open(file, "rb") as fh:
                os.fsync(fh.fileno())
    fsync_dir(path)


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RunDirError(f"{path} is missing; the run directory is incomplete") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise RunDirError(f"{path} is corrupt (not valid JSON); the run cannot be read") from None


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in TRACKED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def command_line() -> str:
    return " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])


class RunDir:
    """One run's folder."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    # --- layout -------------------------------------------------------------------------------
    @property
    def config_path(self) -> Path:
        return self.path / CONFIG

    @property
    def metrics_path(self) -> Path:
        return self.path / METRICS

    @property
    def results_path(self) -> Path:
        return self.path / RESULTS

    @property
    def tensorboard(self) -> Path:
        return self.path / "tensorboard"

    @property
    def checkpoints(self) -> Path:
        return self.path / CHECKPOINTS

    # --- creation -----------------------------------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, config_yaml: str, provenance: dict[str, Any]) -> RunDir:
        path = Path(path)
        if path.exists() and any(path.iterdir()):
            raise RunDirError(f"run directory {path} already exists and is not empty; pass another "
                              "--run-dir or resume it with --resume")
        tmp = path.with_name(f".{path.name}.creating")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        (tmp / CONFIG).write_text(config_yaml)
        (tmp / "command.txt").write_text(provenance.get("command", "") + "\n")
        write_json(tmp / PROVENANCE, provenance)
        (tmp / METRICS).touch()
        if path.exists():
            path.rmdir()
        os.replace(tmp, path)
        return cls(path)

    @classmethod
    def open(cls, path: str | Path) -> RunDir:
        run = cls(path)
        if not run.path.is_dir():
            raise RunDirError(f"run directory {run.path} does not exist; check the path")
        if not run.config_path.is_file():
            raise RunDirError(f"{run.path} is not a metazoo run directory (no {CONFIG}); check the path")
        return run

    # --- metrics ------------------------------------------------------------------------------
    def log(self, record: dict[str, Any]) -> None:
        with guard_disk(self.metrics_path, "logging metrics", "the latest checkpoint is kept"), \
                open(self.metrics_path, "a") as fh:
            fh.write(json.dumps(record) + "\n")

    def metrics(self) -> list[dict[str, Any]]:
        if not self.metrics_path.exists():
            return []
        out = []
        for line in self.metrics_path.read_text().splitlines():
            if line.strip():
                try:
                    out.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a crash ends the readable record
        return out

    def metrics_line_count(self) -> int:
        return len(self.metrics())

    def truncate_metrics(self, lines: int) -> None:
        kept = self.metrics()[:lines]
        write_atomic(self.metrics_path, "".join(json.dumps(r) + "\n" for r in kept))

    # --- checkpoints --------------------------------------------------------------------------
    def new_checkpoint(self, steps: int) -> Path:
        """A fresh, empty folder for the checkpoint at ``steps``; never the one ``LATEST`` names."""
        self.checkpoints.mkdir(parents=True, exist_ok=True)
        base = f"step-{steps:010d}"
        path, k = self.checkpoints / base, 0
        while path.exists():
            k += 1
            path = self.checkpoints / f"{base}-{k}"
        path.mkdir()
        return path

    def commit_checkpoint(self, path: Path, state: dict[str, Any]) -> None:
        """Seal ``path`` with its state and make it the latest; older checkpoints are removed.

        Order matters for a crash at any moment: the files, then ``state.json``, each flushed to
        disk, then the atomic rename of ``LATEST``; until that rename the previous checkpoint is
        the latest, and folders that ``LATEST`` does not name are only leftovers.
        """
        fsync_tree(path)
        write_json(path / STATE, state)
        write_atomic(self.checkpoints / LATEST, path.name + "\n")
        fsync_dir(self.checkpoints)
        self.remove_stale_checkpoints()

    def remove_stale_checkpoints(self) -> None:
        """Delete every checkpoint folder except the one ``LATEST`` names (partial writes included)."""
        marker = self.checkpoints / LATEST
        keep = marker.read_text().strip() if marker.is_file() else None
        for other in self.checkpoints.iterdir():
            if other.is_dir() and other.name != keep:
                shutil.rmtree(other, ignore_errors=True)

    def latest_checkpoint(self) -> tuple[Path, dict[str, Any]] | None:
        marker = self.checkpoints / LATEST
        if not marker.is_file():
            return None
        path = self.checkpoints / marker.read_text().strip()
        if not path.is_dir():
            raise RunDirError(f"{marker} names {path.name}, which is missing; the run directory is corrupt")
        return path, read_json(path / STATE)
