"""Progress of long work: what is running, how far, the latest figures, and an ETA.

On a terminal each phase (``start`` ... ``finish``) is one in-place ``tqdm`` bar with its figures;
in a log (a stream that is not a TTY) it is a plain line at most every ``interval`` seconds, so logs
stay readable. ``message`` and ``warn`` lines go above any bar.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

from tqdm import tqdm


def _duration(seconds: float) -> str:
    seconds = int(max(seconds, 0))
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    return f"{seconds // 60}m{seconds % 60:02d}s"


def _figure(value: float | str) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


@dataclass
class _Bar:
    total: int
    unit: str
    started: float
    done: int = 0
    shown: Any = None  # the tqdm bar on a terminal


@dataclass
class Progress:
    """Progress of the phases of one process, on ``stream`` (stderr by default).

    ``bar``: None picks an in-place bar when ``stream`` is a terminal and periodic lines otherwise;
    True or False forces one of them.
    """

    stream: TextIO = field(default_factory=lambda: sys.stderr)
    interval: float = 5.0
    enabled: bool = True
    bar: bool | None = None
    bars: dict[str, _Bar] = field(default_factory=dict)
    _last: float = 0.0

    @property
    def in_place(self) -> bool:
        """Whether phases are drawn as in-place bars (a terminal) rather than periodic lines."""
        if self.bar is not None:
            return self.bar
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def start(self, label: str, total: int, unit: str = "steps", done: int = 0) -> None:
        state = self.bars[label] = _Bar(total, unit, time.monotonic(), done)
        if self.enabled and self.in_place:
            state.shown = tqdm(total=total, initial=done, desc=f"[{label}]", unit=f" {unit}", file=self.stream,
                               dynamic_ncols=True, mininterval=0.5, leave=True)
        else:
            self._print(label, {}, force=True)

    def update(self, label: str, done: int, **figures: float | str) -> None:
        state = self.bars.get(label)
        if state is None:
            return
        state.done = done
        if state.shown is not None:
            self._draw(state, figures)
        else:
            self._print(label, figures)

    def finish(self, label: str, **figures: float | str) -> None:
        state = self.bars.get(label)
        if state is None:
            return
        state.done = state.total
        if state.shown is not None:
            self._draw(state, figures)
            state.shown.close()
        else:
            self._print(label, figures, force=True)
        del self.bars[label]

    def warn(self, text: str) -> None:
        """A line the user must see, printed even when progress is off (``--quiet``)."""
        self._line(text)

    def message(self, text: str) -> None:
        if self.enabled:
            self._line(text)

    def _line(self, text: str) -> None:
        if any(state.shown is not None for state in self.bars.values()):
            tqdm.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    @staticmethod
    def _draw(state: _Bar, figures: dict[str, float | str]) -> None:
        shown = state.shown
        if figures:
            shown.set_postfix_str("  ".join(f"{k} {_figure(v)}" for k, v in figures.items()), refresh=False)
        shown.update(state.done - shown.n)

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
        parts += [f"{k} {_figure(v)}" for k, v in figures.items()]
        parts.append(f"elapsed {_duration(elapsed)}" + (f" ETA {_duration(eta)}" if eta == eta else ""))
        print("  ".join(parts), file=self.stream, flush=True)
