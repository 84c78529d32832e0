# ruff: noqa: E501 - the paper's numbers, one row per method as in its tables
"""The ledger's comparison table: metazoo's runs beside the paper's Table 1 (and Table 2).

    python benchmarks/paper_table.py benchmarks/runs --families pendulum,cartpole

Cells are mean ± std over seeds of each run's regime mean, with the number of seeds; the paper's
numbers (8 seeds, paper budget: Table 1's moderate / extreme, Table 2's single test number; Meta-World:
success rates in %, Table 4's one number per ML1 task, Table 3's train / test for ML10) stand last.
A family with ``oracle`` runs also gets, per regime, each row's gap closed, (method - plain) /
(oracle - plain) in % against the plain row of the same agent (blank unless the oracle beats plain at
Welch p < 0.05), and its Welch p against plain.
"""

from __future__ import annotations

import argparse
import statistics

from metazoo.apps.report import (
    ORACLE_METHOD,
    Entry,
    Run,
    collect,
    gap_cells,
    load_runs,
    mark_gap_closed,
    mean_spread_text,
)
from metazoo.errors import MetazooError

#: Paper Table 1 (moderate, extreme) and Table 2 (HalfCheetah direction, one number).
PAPER = {
    ("ppo", "none"): {"cartpole": (198.2, 187.8), "pendulum": (-1113.2, -1356.8), "halfcheetah-volume": (807.7, 574.0),
                      "halfcheetah-direction": (-219.7,)},
    ("ppo", "stacked"): {"cartpole": (197.8, 189.2), "pendulum": (-475.7, -488.2), "halfcheetah-volume": (361.1, 5.7)},
    ("ppo", "ep"): {"cartpole": (196.3, 184.5), "pendulum": (-374.3, -256.7), "halfcheetah-volume": (895.3, 674.2)},
    ("ppo", "cadm"): {"cartpole": (197.9, 193.0), "pendulum": (-279.8, -426.4), "halfcheetah-volume": (1224.2, 1021.1)},
    ("ppo", "varibad"): {"cartpole": (199.1, 192.0), "pendulum": (-318.5, -643.1),
                         "halfcheetah-volume": (2964.0, 1618.3), "halfcheetah-direction": (2112.5,)},
    ("ppo", "rmf"): {"cartpole": (198.3, 191.9), "pendulum": (-505.6, -899.3), "halfcheetah-volume": (2303.5, 1037.0)},
    ("ppo", "vi-hn"): {"cartpole": (197.7, 194.5), "pendulum": (-421.1, -531.3), "halfcheetah-volume": (1882.1, 1167.9)},
    ("ppo", "rnn-hn"): {"cartpole": (198.7, 193.7), "pendulum": (-444.9, -497.8), "halfcheetah-volume": (1982.9, 984.2)},
    ("ppo", "emerald"): {"cartpole": (199.1, 199.3), "pendulum": (-312.4, -313.7),
                         "halfcheetah-volume": (2942.5, 1401.4), "halfcheetah-direction": (2259.9,)},
    ("sac", "none"): {"cartpole": (199.2, 199.4), "pendulum": (-402.0, -1274.2), "halfcheetah-volume": (1998.3, 177.4),
                      "halfcheetah-direction": (-173.9,)},
    ("sac", "pearl"): {"cartpole": (198.0, 187.5), "pendulum": (-645.3, -1136.6), "halfcheetah-volume": (642.1, 462.1)},
    ("sac", "varibad"): {"cartpole": (194.7, 189.6), "pendulum": (-1001.3, -1193.8),
                         "halfcheetah-volume": (1755.6, 1424.9), "halfcheetah-direction": (2806.3,)},
    ("sac", "rmf"): {"cartpole": (198.4, 197.2), "pendulum": (-769.3, -1058.5), "halfcheetah-volume": (4419.1, 2142.2)},
    ("sac", "vi-hn"): {"cartpole": (199.2, 196.2), "pendulum": (-657.4, -1098.6), "halfcheetah-volume": (4365.4, 2744.3)},
    ("sac", "rnn-hn"): {"cartpole": (196.3, 194.7), "pendulum": (-738.4, -991.3), "halfcheetah-volume": (2837.7, 2539.3)},
    ("sac", "emerald"): {"cartpole": (194.6, 196.2), "pendulum": (-198.3, -749.4), "halfcheetah-volume": (5101.1, 3271.8),
                         "halfcheetah-direction": (3343.2,)},
}
#: Paper Tables 4 and 8 (ML1, one success rate in % per task) and Tables 3 and 9 (ML10, train / test %).
ML1_TASKS = ["door-open", "basketball", "window-open", "pick-place", "button-press-topdown"]
PAPER_ML1 = {
    ("ppo", "rmf"): (0.0, 0.0, 34.0, 0.0, 0.0), ("ppo", "varibad"): (91.0, 0.0, 100.0, 28.0, 98.0),
    ("ppo", "vi-hn"): (0.0, 0.0, 100.0, 33.0, 0.0), ("ppo", "rnn-hn"): (0.0, 0.0, 95.0, 0.0, 0.0),
    ("ppo", "emerald"): (92.0, 4.0, 65.0, 0.0, 99.0),
    ("sac", "rmf"): (99.0, 40.0, 96.0, 0.0, 98.0), ("sac", "varibad"): (0.0,) * 5, ("sac", "vi-hn"): (0.0,) * 5,
    ("sac", "rnn-hn"): (0.0,) * 5, ("sac", "emerald"): (100.0, 2.0, 64.0, 0.0, 99.0),
    ("sac", "pearl"): (0.0, 0.0, 36.0, 0.0, 43.0),
}
PAPER_ML10 = {
    ("ppo", "rmf"): (16.7, 13.8), ("ppo", "varibad"): (52.4, 16.1), ("ppo", "vi-hn"): (44.3, 14.2),
    ("ppo", "rnn-hn"): (14.7, 12.3), ("ppo", "emerald"): (46.7, 15.3), ("sac", "rmf"): (48.5, 10.7),
    ("sac", "varibad"): (16.6, 13.1), ("sac", "vi-hn"): (20.8, 14.0), ("sac", "rnn-hn"): (0.0, 0.0),
    ("sac", "emerald"): (53.9, 17.6), ("sac", "pearl"): (23.1, 13.4),
}
for _key, _rates in PAPER_ML1.items():
    for _task, _rate in zip(ML1_TASKS, _rates, strict=True):
        PAPER.setdefault(_key, {})[f"metaworld-ml1-{_task}"] = (_rate,)
for _key, _rates in PAPER_ML10.items():
    PAPER.setdefault(_key, {})["metaworld-ml10"] = _rates
ORDER = ["none", "stacked", "ep", "cadm", "pearl", "varibad", "rmf", "vi-hn", "rnn-hn", "emerald", ORACLE_METHOD]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="+")
    p.add_argument("--families", default="pendulum,cartpole")
    p.add_argument("--regimes", default="moderate,extreme")
    p.add_argument("--times", action="store_true",
                   help="add each row's CPU and wall minutes per run (mean over its seeds, from results.json)")
    return p


def run_minutes(runs: list[Run]) -> dict[tuple[str, str, str], tuple[float, float]]:
    """(family, agent, method) -> mean CPU and wall minutes per run, over the runs that record both."""
    spent: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    for run in runs:
        cpu, wall = run.results.get("cpu_time_s"), run.results.get("wall_time_s")
        if cpu is not None and wall is not None:
            agent, method, _ = run.row
            spent.setdefault((run.family, agent, method), []).append((cpu / 60.0, wall / 60.0))
    return {key: (statistics.fmean(c for c, _ in v), statistics.fmean(w for _, w in v)) for key, v in spent.items()}


def _cells(entry: Entry | None, scale: float, gapped: bool) -> list[str]:
    """A row's cells of one regime: mean ± std (the mean alone for one seed), then (with an oracle row) gap closed and p against plain."""
    shown = [mean_spread_text(scale * entry.mean, scale * entry.std, entry.n) if entry else ""]
    if gapped:
        shown += gap_cells(entry)
    return shown


def with_variants(present: set[str]) -> list[str]:
    """``ORDER``'s methods, each followed by its variant rows among ``present`` (``emerald [method.x=y]``)."""
    return [m for base in ORDER for m in [base, *sorted(v for v in present if v.startswith(f"{base} ["))]]


def table(paths: list[str], families: str, regimes: str, times: bool = False) -> str:
    """The Markdown tables, one per family with runs in ``paths``, beside the paper's numbers; with ``times``,
    each row's CPU and wall minutes per run."""
    columns = regimes.split(",")
    runs = load_runs(paths)
    minutes = run_minutes(runs) if times else {}
    found = collect(runs)
    mark_gap_closed(found)
    entries = {(e.family, e.regime, e.agent, e.method): e for e in found}
    lines: list[str] = []
    for family in families.split(","):
        if not any(key[0] == family and key[1] in columns for key in entries):
            continue
        gapped = any(key[0] == family and key[3] == ORACLE_METHOD for key in entries)
        heads = [h for r in columns for h in ([f"{r} (metazoo, cpu)"]
                                              + ([f"{r} gap closed", f"{r} p vs plain"] if gapped else []))]
        lines += ["", f"### {family}", ""]
        heads += ["CPU min / run", "wall min / run"] if times else []
        lines.append("| method | " + " | ".join(heads) + " | seeds | paper |")
        lines.append("|---" * (len(heads) + 3) + "|")
        present = {key[3] for key in entries if key[0] == family}
        for agent in ("ppo", "sac"):
            for method in with_variants(present):
                cells = [entries.get((family, r, agent, method)) for r in columns]
                paper = PAPER.get((agent, method), {}).get(family)  # none for a variant: the paper has no such row
                if all(c is None for c in cells):
                    continue
                name = agent.upper() if method == "none" else f"{method} ({agent.upper()})"
                scale = 100.0 if family.startswith("metaworld") else 1.0  # success rates in %, as the paper
                shown = [x for c in cells for x in _cells(c, scale, gapped)]
                if times:
                    spent = minutes.get((family, agent, method))
                    shown += [f"{spent[0]:.0f}", f"{spent[1]:.0f}"] if spent else ["", ""]
                seeds = max(c.n for c in cells if c)
                ref = " / ".join(f"{v:.1f}" for v in paper) if paper else "—"
                lines.append(f"| {name} | " + " | ".join(shown) + f" | {seeds} | {ref} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    try:
        print(table(args.paths, args.families, args.regimes, args.times))
    except MetazooError as exc:
        raise SystemExit(f"error: {exc}") from None


if __name__ == "__main__":
    main()
