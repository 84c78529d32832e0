"""What the policy's belief input carries: the task, the time in the trial, or neither (VariBAD, VI-HN).

    python benchmarks/belief_probe.py benchmarks/ablation-v2/vi-hn-ppo-pendulum-cpu-s2-blind

Loads each run's last checkpoint, replays the trained policy for one whole trial on every training task
(deterministic actions, the method's own observation pipeline) and splits the variance of the belief
coordinates of the observation, standardised as the policy standardises them (VI-HN's running statistics;
per coordinate over the replayed steps for VariBAD, whose policy reads the raw belief), into

- ``task``: the spread of each task's trial mean (what a task-inferring input should carry),
- ``time``: the spread over the trial's steps of the mean over tasks (where in the trial, the same for every
  task: the belief's narrowing as data come in),
- ``rest``: what is left (how each task's trial wanders around both).

The three shares sum to 1 per coordinate; the table gives their mean over the coordinates, the task SNR
(task spread over the within-task spread, time and rest together) and the mean square of the standardised
belief, which is what the hypernetwork's first layer reads (1 if the running statistics match the trials).

``--segments 0,100,500`` adds, per stretch of the trial ([0, 100), [100, 500), [500, end)), how far apart the
tasks' beliefs are there: per coordinate, the spread of the tasks' means over the stretch divided by the mean
spread within a task over it, the largest and the mean over the coordinates; and the raw belief's scale (mean
absolute value and spread over tasks and steps), which is what a policy that reads the raw belief sees.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from metazoo.apps.report import rollout_observations
from metazoo.progress import Progress
from metazoo.train import Trainer


def variance_split(beliefs: np.ndarray) -> dict[str, float]:
    """Shares of task, time and rest in the variance of ``beliefs`` (tasks, steps, coordinates), mean over
    coordinates; the task SNR; the mean square of the coordinates."""
    total = beliefs.var(axis=(0, 1))
    task = beliefs.mean(axis=1).var(axis=0)
    time = beliefs.mean(axis=0).var(axis=0)
    rest = total - task - time
    within = np.maximum(total - task, 1e-12)
    keep = total > 1e-12
    return {"task": float((task[keep] / total[keep]).mean()), "time": float((time[keep] / total[keep]).mean()),
            "rest": float((rest[keep] / total[keep]).mean()), "snr": float((task[keep] / within[keep]).mean()),
            "mean_square": float((beliefs**2).mean())}


def separation(beliefs: np.ndarray, bounds: Sequence[int]) -> list[dict[str, float]]:
    """Per stretch [bounds[i], bounds[i+1]) of the trial: the largest and the mean over coordinates of the
    tasks' spread of means over their mean within-task spread (``beliefs``: tasks, steps, coordinates)."""
    rows = []
    for lo, hi in zip(bounds, [*bounds[1:], beliefs.shape[1]], strict=True):
        part = beliefs[:, lo:hi]
        between = part.mean(axis=1).std(axis=0)
        within = part.std(axis=1).mean(axis=0) + 1e-8
        rows.append({"from": lo, "to": hi, "max": float((between / within).max()),
                     "mean": float((between / within).mean())})
    return rows


def standardiser(trainer: Trainer):
    """The map the policy applies to the belief columns: VI-HN's ``BeliefNormalizer`` statistics, or None."""
    extractor = getattr(trainer.agent.model.policy, "features_extractor", None)
    mean, var = getattr(extractor, "belief_mean", None), getattr(extractor, "belief_var", None)
    if mean is None:
        return None
    mean, std = mean.numpy().astype(np.float64), np.sqrt(var.numpy().astype(np.float64) + 1e-8)
    return lambda b: (b - mean) / std


def probe_run(path: str | Path, segments: Sequence[int] = ()) -> dict[str, object]:
    trainer = Trainer.resume(path, Progress(enabled=False), lock=False)  # reads the run, writes nothing
    if trainer.load_latest() is None:
        raise SystemExit(f"error: {path} has no checkpoint to load; rerun it (checkpoints are not committed)")
    state_dim = trainer.method.spec.obs_dim
    steps = trainer.method.trial_length
    seed = trainer.exp.settings.seed + 20_000
    tasks = [t for d in trainer.sets["train"] for t in d.tasks]
    beliefs = np.stack([rollout_observations(trainer, t, steps, seed)[:, state_dim:] for t in tasks])
    flat = beliefs.reshape(-1, beliefs.shape[-1])
    raw = {"raw_abs": float(np.abs(beliefs).mean()), "raw_spread": float(flat.std(axis=0).mean())}
    stretches = separation(beliefs, list(segments)) if segments else []
    scale = standardiser(trainer)
    beliefs = scale(beliefs) if scale else (beliefs - flat.mean(axis=0)) / (flat.std(axis=0) + 1e-8)
    s = trainer.exp.settings
    return {"run": str(path), "method": s.method, "agent": s.agent, "tasks": len(tasks), "steps": steps,
            "standardised_by": "the policy's running statistics" if scale else "the replayed steps",
            **variance_split(beliefs), **raw, "segments": stretches}


def markdown(rows: Sequence[dict[str, object]], command: str) -> str:
    lines = [f"Belief variance split (`{command}`): shares of the standardised belief's variance, mean over its "
             "coordinates, one trial per training task.", "",
             "| run | tasks x steps | task | time in trial | rest | task SNR | mean square |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['run']} | {r['tasks']} x {r['steps']} | {r['task']:.3f} | {r['time']:.3f} | "
                     f"{r['rest']:.3f} | {r['snr']:.3f} | {r['mean_square']:.3g} |")
    for r in rows:
        if r["segments"]:
            lines += ["", f"{r['run']}: the raw belief's mean absolute value {r['raw_abs']:.2f}, its spread per "
                      f"coordinate {r['raw_spread']:.3f} (mean over coordinates). Tasks apart, per stretch of the "
                      "trial (spread of the tasks' means over the mean within-task spread, per coordinate):", "",
                      "| steps | largest over coordinates | mean over coordinates |", "|---|---|---|"]
            lines += [f"| {s['from']}-{s['to']} | {s['max']:.2f} | {s['mean']:.2f} |" for s in r["segments"]]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders of VariBAD or VI-HN with a checkpoint")
    parser.add_argument("--out", help="also write the table to this file")
    parser.add_argument("--segments", help="comma-separated first steps of the trial's stretches, e.g. 0,100,500: "
                        "how far apart the tasks' beliefs are in each")
    args = parser.parse_args(argv)
    segments = [int(s) for s in args.segments.split(",")] if args.segments else []
    command = "python benchmarks/belief_probe.py " + " ".join(args.runs)
    command += f" --segments {args.segments}" if args.segments else ""
    text = markdown([probe_run(r, segments) for r in args.runs], command)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
