"""Progress lines for long work: what is running, how far, the latest figures, and an ETA.

Writes at most one line every ``interval`` seconds to stderr (plain lines, so logs stay readable).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TextIO


def _duration(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    return f"{seconds // 60}m{seconds % 60:02d}s"


@dataclass
class _Bar:
    total: int
    unit: str
    started: float
    done: int = 0


@dataclass
class Progress:
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    interval: float = 5.0
    enabled: bool = True
    bars: dict[str, _Bar] = field(default_factory=dict)
    _last: float = 0.0

    def start(self, label: str, total: int, unit: str = "steps", done: int = 0) -> None:
        self.bars[label] = _Bar(total, unit, time.monotonic(), done)
        self._print(label, {}, force=True)

    def update(self, label: str, done: int, **figures: float | str) -> None:
        bar = self.bars.get(label)
        if bar is None:
            return
        bar.done = done
        self._print(label, figures)

    def finish(self, label: str, **figures: float | str) -> None:
        bar = self.bars.get(label)
        if bar is not None:
            bar.done = bar.total
            self._print(label, figures, force=True)
            del self.bars[label]

    def warn(self, text: str) -> None:
        """A line the user must see, printed even when progress is off (``--quiet``)."""
        print(text, file=self.stream, flush=True)

    def message(self, text: str) -> None:
        if self.enabled:
            print(text, file=self.stream, flush=True)

    def _print(self, label: str, figures: dict, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not force and now - self._last < self.interval):
            return
        self._last = now
        bar = self.bars[label]
        frac = bar.done / bar.total if bar.total else 1.0
        elapsed = now - bar.started
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        parts = [f"[{label}] {bar.done}/{bar.total} {bar.unit} {100 * frac:3.0f}%"]
        parts += [f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in figures.items()]
        parts.append(f"elapsed {_duration(elapsed)}" + (f" ETA {_duration(eta)}" if eta == eta else ""))
        print("  ".join(parts), file=self.stream, flush=True)
