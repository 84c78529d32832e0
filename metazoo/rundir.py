"""The run directory (DESIGN §11): config, provenance, metrics, checkpoints and results.

Checkpoints are written into a fresh folder, completed by ``state.json``, and only then named in
``checkpoints/LATEST`` (an atomic rename), so a crash mid-write never leaves an unreadable one.
The sealed checkpoint before the latest is kept as well, and ``state.json`` records each file's size
and hash, so that a file damaged later is found and the previous checkpoint used instead. A process
that works on a run holds an exclusive ``flock`` on its ``.lock`` file (``RunDir.lock``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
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
LOCK = ".lock"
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


def check_new_path(path: Path) -> Path:
    """``path`` if it can name a new run folder: a real name, valid UTF-8, not too long for the filesystem."""
    if path.name in ("", ".", ".."):
        raise RunDirError(f"--run-dir {str(path)!r} names an existing folder, not a new one; pass a new folder "
                          "name, e.g. --run-dir runs/my-run")
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        raise RunDirError(f"--run-dir {str(path).encode('utf-8', 'replace').decode()!r} is not valid UTF-8; "
                          "choose a name of UTF-8 characters") from None
    limit = os.pathconf(_existing_parent(path), "PC_NAME_MAX")
    if len(path.name.encode()) + len(".creating") + 1 > limit:
        raise RunDirError(f"--run-dir name {path.name[:20]}... is longer than the {limit} bytes the filesystem "
                          "allows (less 10 for the folder made while it is created); choose a shorter name")
    return path


def _existing_parent(path: Path) -> Path:
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    return parent if parent.is_dir() else parent.parent


def lock_file(path: Path) -> int | None:
    """An open descriptor holding an exclusive ``flock`` on ``path`` (created if needed), or None if taken.

    The lock lasts as long as the descriptor stays open (in this process or a child that inherits it),
    and the kernel drops it when the holder dies, so a killed process never leaves a stale lock.
    """
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd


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
        """A new run folder holding the config and provenance, all or nothing (built aside, then renamed)."""
        path = check_new_path(Path(path))
        tmp = path.with_name(f".{path.name}.creating")
        try:
            if path.exists() and not path.is_dir():
                raise RunDirError(f"run directory {path} is a file, not a folder; pass another --run-dir")
            if path.exists() and any(path.iterdir()):
                raise RunDirError(f"run directory {path} already exists and is not empty; pass another "
                                  "--run-dir or resume it with --resume")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir(parents=True)
            (tmp / CONFIG).write_text(config_yaml)
            (tmp / "command.txt").write_text(provenance.get("command", "") + "\n")
            write_json(tmp / PROVENANCE, provenance)
            (tmp / METRICS).touch()
            if path.exists():
                path.rmdir()
            os.replace(tmp, path)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            raise RunDirError(f"cannot create run directory {path}: {exc.strerror or exc}; pass a --run-dir in "
                              "a writable folder") from None
        return cls(path)

    @classmethod
    def open(cls, path: str | Path) -> RunDir:
        run = cls(path)
        if not run.path.is_dir():
            raise RunDirError(f"run directory {run.path} does not exist; check the path")
        if not run.config_path.is_file():
            raise RunDirError(f"{run.path} is not a metazoo run directory (no {CONFIG}); check the path")
        return run

    def lock(self) -> None:
        """Hold this run for the life of the process, or refuse in one line naming the process that holds it."""
        lock_path = self.path / LOCK
        with guard_disk(lock_path, "locking the run"):
            fd = lock_file(lock_path)
            if fd is None:
                holder = lock_path.read_text().strip() or "unknown"
                raise RunDirError(f"run directory {self.path} is in use by process {holder} (train, resume or "
                                  "evaluate); wait for it to finish or stop it, then try again")
            os.ftruncate(fd, 0)
            self._lock = os.fdopen(fd, "w")  # closed, and the lock dropped, with this RunDir or the process
            self._lock.write(f"{os.getpid()}\n")
            self._lock.flush()

    def unlock(self) -> None:
        """Let another process use the run (``lock`` again to take it back)."""
        lock = self.__dict__.pop("_lock", None)
        if lock is not None:
            lock.close()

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
        """Seal ``path`` with its state and make it the latest; only it and the one before it are kept.

        Order matters for a crash at any moment: the files, then ``state.json`` (with each file's size
        and hash, so that a later read can tell a damaged file), each flushed to disk, then the atomic
        rename of ``LATEST``; until that rename the previous checkpoint is the latest, and folders that
        ``LATEST`` does not name are only leftovers.
        """
        fsync_tree(path)
        write_json(path / STATE, {**state, "files": manifest(path)})
        write_atomic(self.checkpoints / LATEST, path.name + "\n")
        fsync_dir(self.checkpoints)
        self.remove_stale_checkpoints()

    def latest_name(self) -> str | None:
        """The checkpoint folder ``LATEST`` names, or None before the first checkpoint."""
        marker = self.checkpoints / LATEST
        if not marker.is_file():
            return None
        return marker.read_text(errors="replace").strip()

    def sealed_checkpoints(self) -> list[Path]:
        """The folders a resume may use, newest first: the one ``LATEST`` names, then sealed older ones.

        Folders named after ``LATEST``'s are writes a crash interrupted, never candidates.
        """
        latest = self.latest_name()
        if latest is None:
            return []
        older = sorted((p for p in self.checkpoints.iterdir() if p.is_dir() and p.name < latest
                        and (p / STATE).is_file()), reverse=True)
        named = self.checkpoints / latest
        return ([named] if latest and named.is_dir() else []) + older

    def remove_stale_checkpoints(self) -> None:
        """Delete every checkpoint folder but the latest and the sealed one before it (partial writes included)."""
        if not self.checkpoints.is_dir():
            return
        keep = {p.name for p in self.sealed_checkpoints()[:2]}
        for other in self.checkpoints.iterdir():
            if other.is_dir() and other.name not in keep:
                shutil.rmtree(other, ignore_errors=True)

    def make_latest(self, path: Path) -> None:
        """Name ``path`` in ``LATEST`` and delete the newer checkpoints it replaces (damaged ones)."""
        for other in self.sealed_checkpoints():
            if other.name > path.name:
                shutil.rmtree(other, ignore_errors=True)
        write_atomic(self.checkpoints / LATEST, path.name + "\n")

    def latest_checkpoint(self) -> tuple[Path, dict[str, Any]] | None:
        """The checkpoint ``LATEST`` names and its state, without checking its files."""
        latest = self.latest_name()
        if latest is None:
            return None
        path = self.checkpoints / latest
        if not latest or not path.is_dir():
            raise RunDirError(f"{self.checkpoints / LATEST} names {latest!r}, which is missing; the run "
                              "directory is corrupt")
        return path, read_json(path / STATE)


def manifest(path: Path) -> dict[str, dict[str, Any]]:
    """Size and SHA-256 of every file in a checkpoint folder but ``state.json``."""
    return {f.name: {"size": f.stat().st_size, "sha256": _sha256(f)}
            for f in sorted(path.iterdir()) if f.is_file() and f.name != STATE}


def damaged_file(path: Path, state: dict[str, Any]) -> Path | None:
    """The first file of checkpoint ``path`` that is missing or differs from ``state``'s manifest, if any."""
    for name, expected in state.get("files", {}).items():
        file = path / name
        if not file.is_file() or file.stat().st_size != expected["size"] or _sha256(file) != expected["sha256"]:
            return file
    return None


def _sha256(file: Path) -> str:
    digest = hashlib.sha256()
    with open(file, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
