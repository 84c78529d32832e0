"""Off-training returns at a matched training return: does a row carry over less than plain SAC, or only learn less?

    python benchmarks/matched_transfer.py benchmarks/runs-v2/*-halfcheetah-volume-cpu-s* \
        benchmarks/runs-v2-seeds5-9/none-sac-halfcheetah-volume-cpu-s* --band 700 1700

A row that ends lower on the training tasks also tends to end lower on the others, so comparing its
moderate and extreme returns with plain SAC's mixes two things: how far it learnt, and how well what it
learnt carries over. This script takes, for every run, its latest evaluation (the periodic ones of
``metrics.jsonl`` and the final one) whose training return lies in ``--band``, so every row is read
where it had learnt about as much, and prints per row the mean ± std over those runs of the training
return and of each other regime, with Welch's p against the reference row (plain SAC's by default) on
each. A run with no evaluation in the band is left out and named.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from metazoo.apps.report import PLAIN_METHOD, Run, label, learning_curve, load_runs, welch_p


class Reading(NamedTuple):
    """One run's evaluation inside the band: its env steps and its score on every regime."""

    run: Run
    steps: int
    scores: dict[str, float]


def matched(run: Run, regimes: Sequence[str], low: float, high: float) -> Reading | None:
    """The run's latest evaluation whose training return lies in [low, high], or None."""
    curves = {g: learning_curve(run, g, "return") for g in ("train", *regimes)}
    inside = [s for s, v in curves["train"].items() if low <= v <= high and all(s in curves[g] for g in regimes)]
    if not inside:
        return None
    step = max(inside)
    return Reading(run, step, {g: curves[g][step] for g in ("train", *regimes)})


def rows_of(runs: Sequence[Run], regimes: Sequence[str], low: float, high: float) -> tuple[
        dict[str, list[Reading]], list[Run]]:
    """Readings grouped by table row (agent, method and variant), and the runs with none in the band."""
    groups: dict[str, list[Reading]] = {}
    missed = []
    for run in sorted(runs, key=lambda r: (r.row, r.results["seed"])):
        reading = matched(run, regimes, low, high)
        if reading is None:
            missed.append(run)
        else:
            groups.setdefault(label(*run.row[:2]), []).append(reading)
    return groups, missed


def _mean_std(values: Sequence[float]) -> str:
    spread = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
    return f"{np.mean(values):.0f} ± {spread:.0f}"


def table(runs: Sequence[Run], regimes: Sequence[str], low: float, high: float, reference: str | None) -> str:
    groups, missed = rows_of(runs, regimes, low, high)
    if not groups:
        raise SystemExit(f"error: no run has an evaluation with a training return in [{low:g}, {high:g}]; "
                         "widen --band")
    plain = (name for name, readings in groups.items()
             if readings[0].run.results["method"] == PLAIN_METHOD and not readings[0].run.variant)
    ref = reference or next(plain, None)
    if ref is not None and ref not in groups:
        raise SystemExit(f"error: no reference row {ref!r} in the band; rows: {', '.join(groups)}")
    head = "| row | runs | train | " + " | ".join(regimes) + " | " + " | ".join(f"p {g}" for g in regimes) + " |"
    lines = [f"Each run's latest evaluation with a training return in [{low:g}, {high:g}]; Welch p against "
             f"{ref or 'no reference row'}.", "", head, "|---" * (3 + 2 * len(regimes)) + "|"]
    for name, readings in groups.items():
        cols = [_mean_std([r.scores[g] for r in readings]) for g in ("train", *regimes)]
        ps = [("" if ref is None or name == ref or min(len(readings), len(groups[ref])) < 2 else
               f"{welch_p([r.scores[g] for r in readings], [r.scores[g] for r in groups[ref]]):.2g}")
              for g in regimes]
        lines.append(f"| {name} | {len(readings)} | " + " | ".join(cols) + " | " + " | ".join(ps) + " |")
    lines += ["", "Runs read (folder, env steps, train / " + " / ".join(regimes) + "):", ""]
    for readings in groups.values():
        for r in readings:
            values = " / ".join(f"{r.scores[g]:.0f}" for g in ("train", *regimes))
            lines.append(f"- `{r.run.path.name}` at {r.steps:,}: {values}")
    if missed:
        lines += ["", "No evaluation in the band: " + ", ".join(f"`{r.path.name}`" for r in missed) + "."]
    return "\n".join(lines) + "\n"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+", help="run folders, or folders that hold them")
    p.add_argument("--band", type=float, nargs=2, metavar=("LOW", "HIGH"), required=True,
                   help="the training returns an evaluation must lie between to be read")
    p.add_argument("--regimes", default="moderate,extreme", help="comma-separated regimes (default: moderate,extreme)")
    p.add_argument("--reference", help="the row the p-values compare with (default: the plain agent's row)")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    args = parser().parse_args(argv)
    low, high = sorted(args.band)
    print(table(load_runs(args.paths), [g for g in args.regimes.split(",") if g], low, high, args.reference))


if __name__ == "__main__":
    main()
