"""Each row's return per task, as a markdown table: which tasks a method solves, not only how many.

    python benchmarks/task_table.py benchmarks/grid-halfcheetah-direction --regimes train

One row per method x agent (as in ``paper_table.py``), one column per regime and task. A cell is the mean ± std
over the row's seeds of a run's mean return on that task (every evaluation episode on it, over the regime's
test environments). On a family with few tasks it tells a policy that solves every task from one that solves
some and fails the rest at the same mean (HalfCheetah-direction: running one way only).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from metazoo.apps.report import PLAIN_METHOD, Run, label, load_runs, mean_spread_text
from metazoo.errors import MetazooError


def task_returns(run: Run, regime: str) -> dict[str, float]:
    """The run's mean return on each task of ``regime``, over every episode evaluated on it (``returns`` lists
    each trial's episodes in turn, ``tasks`` each trial's task)."""
    episodes: dict[str, list[float]] = {}
    for env in run.results["regimes"][regime]["envs"].values():
        by_trial = np.asarray(env["returns"]).reshape(len(env["tasks"]), -1)
        for task, values in zip(env["tasks"], by_trial, strict=True):
            episodes.setdefault(task, []).extend(values.tolist())
    return {task: float(np.mean(values)) for task, values in episodes.items()}


def short_task(task: str) -> str:
    """``halfcheetah-direction[direction=1.0]`` -> ``direction=1.0``: the family is in the section."""
    return task.partition("[")[2].rstrip("]") or task


def table(runs: Sequence[Run], regimes: Sequence[str]) -> str:
    """The markdown table of every row's per-task returns on ``regimes`` (a regime no run has is left out)."""
    rows: dict[tuple[str, str, str], list[Run]] = {}
    for run in sorted(runs, key=lambda r: (r.row[0], r.row[1] != PLAIN_METHOD, r.row, r.results["seed"])):
        rows.setdefault(run.row, []).append(run)  # by agent, plain first, as paper_table.py
    per_run = {id(r): {g: task_returns(r, g) for g in regimes if g in r.results["regimes"]} for r in runs}
    columns = sorted({(g, t) for by_regime in per_run.values() for g, tasks in by_regime.items() for t in tasks},
                     key=lambda c: (regimes.index(c[0]), c[1]))
    if not columns:
        raise SystemExit("error: no finished run with those regimes; pass run folders with a results.json")
    lines = ["| method | " + " | ".join(f"{g} {short_task(t)}" for g, t in columns) + " | seeds |",
             "|---" * (len(columns) + 2) + "|"]
    for (agent, method, _), group in rows.items():
        cells = []
        for g, t in columns:
            values = [per_run[id(r)][g][t] for r in group if t in per_run[id(r)].get(g, {})]
            cells.append(mean_spread_text(float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1
                                          else 0.0, len(values)) if values else "")
        lines.append(f"| {label(agent, method)} | " + " | ".join(cells) + f" | {len(group)} |")
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+", help="run folders, or folders that hold them")
    p.add_argument("--regimes", default="train,test", help="comma-separated regimes (default: train,test)")
    return p


def main(argv: Sequence[str] | None = None) -> None:
    args = parser().parse_args(argv)
    try:
        print(table(load_runs(args.paths), [g for g in args.regimes.split(",") if g]))
    except MetazooError as exc:
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
