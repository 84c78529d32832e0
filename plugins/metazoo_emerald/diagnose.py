"""What a trained EMERALD ARM gives the policy: state information in x, task information in z.

    python -m metazoo_emerald.diagnose RUN [RUN ...] [--tasks 8] [--steps 4000] [--min-history 50]

For each run directory (its latest checkpoint), on fresh random-policy data from its training tasks,
every sample paired with its own trailing window as at policy time (Algorithm 3):

- ``R2(s | x)``: the share of each state coordinate a linear read-out of x recovers (1: nothing lost);
- ``x spread``: the mean squared distance between the x of two random samples (the regulariser's
  exp(-C_d d^2) reads this d^2; a spread far below the state's says x has collapsed);
- ``z task SNR``: the spread of the per-task means of z over the mean within-task spread of z
  (histories of at least ``--min-history`` steps). Above 1, z says more about the task than about where
  in the episode it was computed;
- the shortcut test: the ARM's transition and reward losses when the window is the sample's own;
  when only its last row is swapped with another sample's of the same task; when the window comes
  from another time of the same task; and when it comes from another task. A task-level z ignores the
  first two changes and suffers from the last; a z that copies the previous step (s_t, r_{t-1})
  suffers from the first.

Then one verdict line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from metazoo.datasets import TransitionDataset, collect_random
from metazoo.errors import MetazooError, RunDirError
from metazoo.interfaces import ARM
from metazoo_emerald.networks import EmeraldARM

CONTEXTS = ("own", "last row shuffled", "same task, other time", "other task")


def state_r2(x: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """R^2 of each column of ``obs`` from an affine read-out of ``x``."""
    design = np.c_[x, np.ones(len(x))]
    coef, *_ = np.linalg.lstsq(design, obs, rcond=None)
    residual = ((design @ coef - obs) ** 2).sum(0)
    return 1 - residual / np.maximum(((obs - obs.mean(0)) ** 2).sum(0), 1e-12)


def task_snr(z: np.ndarray, task: np.ndarray) -> float:
    """Spread of the per-task means of z over the mean within-task spread (per coordinate, averaged)."""
    tasks = np.unique(task)
    means = np.stack([z[task == t].mean(0) for t in tasks])
    within = np.mean([z[task == t].std(0).mean() for t in tasks])
    return float(means.std(0).mean() / within) if within > 0 else float("nan")


def pair_spread(x: np.ndarray, rng: np.random.Generator) -> float:
    """Mean squared distance between the representations of random pairs of samples."""
    return float(((x - x[rng.permutation(len(x))]) ** 2).sum(-1).mean())


def _with_history(data: TransitionDataset, min_history: int) -> np.ndarray:
    return np.flatnonzero(np.arange(data.size) - data.start >= min_history)


def _donors(data: TransitionDataset, index: np.ndarray, pool: np.ndarray, same_task: bool, length: int,
            rng: np.random.Generator) -> np.ndarray:
    """For each sample, a transition of ``pool`` of the same (or another) task, over ``length`` steps away."""
    out = np.empty_like(index)
    for k, i in enumerate(index):
        same = data.task[pool] == data.task[i]
        ok = pool[(same & (np.abs(pool - i) > length)) if same_task else ~same]
        out[k] = rng.choice(ok) if len(ok) else i
    return out


def context_batches(data: TransitionDataset, index: np.ndarray, length: int, min_history: int,
                    rng: np.random.Generator) -> dict[str, dict[str, torch.Tensor]]:
    """The samples at ``index``, each under the four contexts of ``CONTEXTS``."""
    own = data.batch(index, length)
    rows = data.rows()
    last = own["mask"].sum(1).long() - 1
    shuffled = own["window"].clone()
    at = torch.arange(len(index))
    perm = np.arange(len(index))
    for t in np.unique(data.task[index]):  # within a task: the row keeps the task, loses the sample
        members = np.flatnonzero(data.task[index] == t)
        perm[members] = rng.permutation(members)
    shuffled[at, last] = own["window"][perm, last[perm]]
    out = {"own": own, "last row shuffled": {**own, "window": shuffled}}
    pool = _with_history(data, min_history)
    for name, same in (("same task, other time", True), ("other task", False)):
        donor = data.batch(_donors(data, index, pool, same, length, rng), length, rows)
        out[name] = {**own, "window": donor["window"], "mask": donor["mask"]}
    return out


@torch.no_grad()
def shortcut_losses(arm: EmeraldARM, data: TransitionDataset, index: np.ndarray, *, length: int,
                    min_history: int, rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Transition, reward and model (their weighted sum) losses of ``arm`` under each context."""
    c = arm.config
    out = {}
    for name, batch in context_batches(data, index, length, min_history, rng).items():
        losses = arm.losses(batch)
        t, r = float(losses["transition"]), float(losses["reward"])
        out[name] = {"transition": t, "reward": r, "model": c.transition_weight * t + c.reward_weight * r}
    return out


@torch.no_grad()
def diagnose_arm(arm: ARM, data: TransitionDataset, *, min_history: int = 50, samples: int = 2000,
                 seed: int = 0) -> dict[str, Any]:
    """Every figure of the module docstring for ``arm`` on ``data``."""
    if not isinstance(arm, EmeraldARM):
        raise MetazooError(f"diagnose reads EMERALD ARMs, not {type(arm).__name__}; pass an EMERALD run")
    rng = np.random.default_rng(seed)
    length = arm.config.history_length
    min_history = min(min_history, length // 2)  # short episodes (point-goal: 20 steps) keep samples
    all_rows = data.batch(np.arange(data.size), length)
    x = arm.represent(all_rows["obs"], all_rows["window"], all_rows["mask"]).numpy()
    late = _with_history(data, min_history)
    z = arm.task_embedding(all_rows["window"][late], all_rows["mask"][late]).numpy()
    index = rng.choice(late, size=min(samples, len(late)), replace=False)
    return {
        "latent": arm.output_dim,
        "r2": state_r2(x, data.obs).tolist(),
        "x_spread": pair_spread(x, rng),
        "snr": task_snr(z, data.task[late]) if arm.config.task_aware else float("nan"),
        "losses": shortcut_losses(arm, data, index, length=length, min_history=min_history, rng=rng),
    }


def verdict(report: dict[str, Any]) -> str:
    """One plain line: does x keep the state, and does z carry the task rather than the previous step."""
    worst = min(report["r2"])
    losses = {k: v["model"] for k, v in report["losses"].items()}
    own = max(losses["own"], 1e-12)
    shortcut = losses["last row shuffled"] / own - 1
    task_gain = losses["other task"] / own
    parts = [f"x keeps the state (worst R2 {worst:.2f})" if worst >= 0.95 else
             f"x loses state information (worst R2 {worst:.2f} < 0.95)"]
    if np.isnan(report["snr"]):
        parts.append("z = 0 (task-agnostic ARM)")
    elif shortcut > 0.1:
        parts.append(f"z copies the previous step (last-row shuffle raises the loss {100 * shortcut:.0f} %)")
    elif report["snr"] > 1 and task_gain >= 1.1:
        parts.append(f"z carries the task (SNR {report['snr']:.2f}; another task's context: loss x{task_gain:.2f})")
    else:
        parts.append(f"z carries little task information (SNR {report['snr']:.2f}; another task's context: "
                     f"loss x{task_gain:.2f})")
    return "verdict: " + "; ".join(parts)


def diagnose_run(path: str, *, tasks: int, steps: int, min_history: int, seed: int) -> dict[str, Any]:
    """Load the latest checkpoint of the run at ``path`` and diagnose its ARM on fresh random-policy data."""
    from metazoo.progress import Progress
    from metazoo.train import Trainer

    trainer = Trainer.resume(path, Progress(enabled=False))
    if not trainer.load_latest():
        raise RunDirError(f"{path} has no checkpoint yet; diagnose a run after its first checkpoint")
    pool = [t for d in trainer.sets["train"] for t in d.tasks]
    chosen = [pool[i] for i in np.random.default_rng(seed).choice(len(pool), size=min(tasks, len(pool)),
                                                                    replace=False)]
    data = collect_random(trainer.sampler, chosen, steps, trainer.spec, seed=seed)
    return {"run": path, **diagnose_arm(trainer.method.arm, data, min_history=min_history, seed=seed)}


def format_report(report: dict[str, Any]) -> str:
    """The report of one run as plain lines."""
    lines = [f"run {report['run']} (latent {report['latent']})",
             "  R2(s | x) per state coordinate: " + " ".join(f"{v:.3f}" for v in report["r2"]),
             f"  x spread (mean squared pair distance): {report['x_spread']:.3g}",
             f"  z task SNR: {report['snr']:.3f}",
             "  shortcut test (transition / reward loss by context):"]
    lines += [f"    {name:<22} {v['transition']:.4g} / {v['reward']:.4g}" for name, v in report["losses"].items()]
    return "\n".join(lines + ["  " + verdict(report)])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m metazoo_emerald.diagnose", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="EMERALD run directories")
    parser.add_argument("--tasks", type=int, default=8, help="training tasks to collect fresh data on")
    parser.add_argument("--steps", type=int, default=4000, help="random-policy transitions to collect")
    parser.add_argument("--min-history", type=int, default=50, help="shortest history a z is measured on")
    parser.add_argument("--seed", type=int, default=123, help="seed of the fresh data and the shuffles")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        for path in args.runs:
            print(format_report(diagnose_run(path, tasks=args.tasks, steps=args.steps,
                                             min_history=args.min_history, seed=args.seed)), flush=True)
    except MetazooError as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
