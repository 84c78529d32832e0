"""What a trained EMERALD ARM gives the policy: state information in x and task information in z.

For each run directory (its latest checkpoint), on fresh random-policy data from training tasks:

- ``R2(s | x)``: how much of each state coordinate a linear read-out of x recovers (1 = nothing lost);
- ``z task SNR``: the spread of the per-task means of z over the mean within-task spread of z
  (histories of at least ``--min-history`` steps). Above 1, z says more about the task than about
  where in the episode it was computed; below 1, z mostly injects noise into x.

    python benchmarks/emerald_diagnostics.py benchmarks/runs/emerald-sac-pendulum-cpu-s0 ...
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from metazoo.datasets import collect_random
from metazoo.progress import Progress
from metazoo.train import Trainer


def diagnose(path: str, tasks: int, steps: int, min_history: int, seed: int) -> dict[str, object]:
    trainer = Trainer.resume(path, Progress(enabled=False))
    if not trainer.load_latest():
        raise SystemExit(f"{path} has no checkpoint")
    arm = trainer.method.arm
    pool = [t for d in trainer.sets["train"] for t in d.tasks]
    tasks = min(tasks, len(pool))
    chosen = [pool[i] for i in np.random.default_rng(seed).choice(len(pool), size=tasks, replace=False)]
    data = collect_random(trainer.sampler, chosen, steps, trainer.spec, seed=seed)
    batch = data.batch(np.arange(data.size), arm.config.history_length)
    with torch.no_grad():
        x = arm.represent(batch["obs"], batch["window"], batch["mask"]).numpy()
        z = arm.task_embedding(batch["window"], batch["mask"]).numpy()
    design = np.c_[x, np.ones(len(x))]
    coef, *_ = np.linalg.lstsq(design, data.obs, rcond=None)
    r2 = 1 - ((design @ coef - data.obs) ** 2).sum(0) / ((data.obs - data.obs.mean(0)) ** 2).sum(0)
    late = np.arange(data.size) - data.start >= min_history
    means = np.stack([z[late & (data.task == t)].mean(0) for t in range(tasks)])
    within = np.mean([z[late & (data.task == t)].std(0).mean() for t in range(tasks)])
    snr = float(means.std(0).mean() / within) if within > 0 else float("nan")
    return {"run": path, "latent": arm.output_dim, "r2": np.round(r2, 3).tolist(), "snr": round(snr, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--tasks", type=int, default=8)
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--min-history", type=int, default=50)
    parser.add_argument("--seed", type=int, default=123)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| run | latent | R2(s \\| x) per state coordinate | z task SNR |\n|---|---|---|---|")
    for path in args.runs:
        d = diagnose(path, args.tasks, args.steps, args.min_history, args.seed)
        print(f"| {d['run']} | {d['latent']} | {d['r2']} | {d['snr']} |", flush=True)


if __name__ == "__main__":
    main()
