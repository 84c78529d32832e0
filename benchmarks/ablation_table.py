"""The EMERALD-SAC ablations on Pendulum beside plain SAC and the default EMERALD-SAC (CPU preset).

    python benchmarks/ablation_table.py      # reads benchmarks/runs and benchmarks/ablation
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import numpy as np

GROUPS = {
    "SAC (plain)": "benchmarks/runs/none-sac-pendulum-cpu-s*",
    "EMERALD-SAC, task-aware (default)": "benchmarks/runs/emerald-sac-pendulum-cpu-s[0-9]",
    "EMERALD-SAC, task-agnostic (z = 0)": "benchmarks/ablation/emerald-sac-pendulum-cpu-s*-agnostic",
    "EMERALD-SAC, task-aware, 150 ARM epochs": "benchmarks/ablation/emerald-sac-pendulum-cpu-s*-epochs150",
    "EMERALD-SAC, latent 2 (Table 10), ARM lr 1e-4": "benchmarks/ablation/emerald-sac-pendulum-cpu-s*-latent2*",
}


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()  # no options; --help says what it is
    print("| Pendulum, CPU preset | train | moderate | extreme | seeds |\n|---|---|---|---|---|")
    for name, pattern in GROUPS.items():
        runs = [json.loads(Path(f, "results.json").read_text()) for f in sorted(glob.glob(pattern))
                if Path(f, "results.json").is_file()]
        if not runs:
            continue
        cells = []
        for regime in ("train", "moderate", "extreme"):
            v = np.array([r["regimes"][regime]["mean"] for r in runs])
            cells.append(f"{v.mean():.1f} ± {v.std(ddof=1) if len(v) > 1 else 0:.1f}")
        print(f"| {name} | " + " | ".join(cells) + f" | {len(runs)} |")


if __name__ == "__main__":
    main()
