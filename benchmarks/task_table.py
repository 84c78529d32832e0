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

from metazoo.apps.report import Entry, Run, label, load_runs, mean_spread_text, table_rows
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


def task_entries(runs: Sequence[Run], regimes: Sequence[str]) -> list[Entry]:
    """One ``Entry`` per row, regime and task (its ``env``), its values the runs' means on that task."""
    entries: dict[tuple, Entry] = {}
    for run in sorted(runs, key=lambda r: r.results["seed"]):
        for regime in (g for g in regimes if g in run.results["regimes"]):
            for task, value in task_returns(run, regime).items():
                key = (regime, task, *run.row)
                entry = entries.setdefault(key, Entry(run.family, regime, task, *run.row, metric="return"))
                entry.values.append(value)
    return list(entries.values())


def table(runs: Sequence[Run], regimes: Sequence[str]) -> str:
    """The markdown table of every row's per-task returns on ``regimes`` (a regime no run has is left out)."""
    entries = {(e.regime, e.env, e.agent, e.method, e.preset): e for e in task_entries(runs, regimes)}
    columns = sorted({(g, t) for g, t, *_ in entries}, key=lambda c: (regimes.index(c[0]), c[1]))
    if not columns:
        raise SystemExit("error: no finished run with those regimes; pass run folders with a results.json")
    lines = ["| method | " + " | ".join(f"{g} {short_task(t)}" for g, t in columns) + " | seeds |",
             "|---" * (len(columns) + 2) + "|"]
    for agent, method, preset in table_rows(list(entries.values())):
        cells = [entries.get((g, t, agent, method, preset)) for g, t in columns]
        shown = [mean_spread_text(e.mean, e.std, e.n) if e else "" for e in cells]
        lines.append(f"| {label(agent, method)} | " + " | ".join(shown) + f" | {max(e.n for e in cells if e)} |")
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
