"""Learning curves as a markdown table: one row per evaluation, one column per run and regime.

    python benchmarks/curve_table.py benchmarks/runs-v2/*-metaworld-ml1-door-open-cpu-s*-300k --regimes train,test
    python benchmarks/curve_table.py benchmarks/runs-v2/*-metaworld-ml1-door-open-cpu-s*-300k --returns

Each cell is what the run's evaluation at that many env transitions (offline ones counted) gave: the success
rate in % on Meta-World, the mean return elsewhere (or everywhere, with ``--returns``). The last row of a run
is its final evaluation (``results.json``); a blank cell is a step at which that run did not evaluate (yet).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from metazoo.apps.report import Run, label, learning_curve, load_runs
from metazoo.errors import MetazooError


def column_name(run: Run, regime: str) -> str:
    agent, method, _ = run.row
    return f"{label(agent, method)} s{run.results['seed']} {regime}"


def cell(value: float | None, metric: str) -> str:
    """A table cell: a success rate in whole percent, a return to one decimal, blank where there is none."""
    if value is None:
        return ""
    return f"{100 * value:.0f}" if metric == "success" else f"{value:.1f}"


def table(runs: Sequence[Run], regimes: Sequence[str], returns: bool = False) -> str:
    """The markdown table of every run's curve on each of ``regimes`` (a regime a run lacks is left out);
    ``returns``: mean returns even where the family is scored by success."""
    metric = (lambda r: "return") if returns else (lambda r: r.metric)
    columns = [(r, g, learning_curve(r, g, metric(r))) for r in runs for g in regimes if g in r.results["regimes"]]
    if not columns:
        raise SystemExit("error: no finished run with those regimes; pass run folders with a results.json")
    steps = sorted({s for _, _, curve in columns for s in curve})
    unit = " (success, %)" if all(metric(r) == "success" for r, _, _ in columns) else ""
    lines = [f"| env transitions{unit} | " + " | ".join(column_name(r, g) for r, g, _ in columns) + " |",
             "|---" * (len(columns) + 1) + "|"]
    for s in steps:
        lines.append(f"| {s:,} | " + " | ".join(cell(curve.get(s), metric(r)) for r, _, curve in columns) + " |")
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+", help="run folders, or folders that hold them")
    p.add_argument("--regimes", default="train,test", help="comma-separated regimes (default: train,test)")
    p.add_argument("--returns", action="store_true", help="mean returns, also on families scored by success")
    return p


def runs_in(paths: Sequence[str]) -> list[Run]:
    """The finished runs under ``paths``, by row and then seed."""
    return sorted(load_runs(paths), key=lambda r: (r.row, r.results["seed"]))


def main(argv: Sequence[str] | None = None) -> None:
    args = parser().parse_args(argv)
    try:
        print(table(runs_in(args.paths), [g for g in args.regimes.split(",") if g], args.returns))
    except MetazooError as exc:
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
