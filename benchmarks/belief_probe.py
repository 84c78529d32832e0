"""What the policy's belief input carries: the task, the time in the trial, or neither.

VariBAD, VI-HN, PEARL, RMF-RL and RNN-HN (the belief each reads is defined at the end).

    python benchmarks/belief_probe.py benchmarks/ablation-v2/vi-hn-ppo-pendulum-cpu-s2-blind

Loads each run's last checkpoint, replays the trained policy for one whole trial on every training task
(deterministic actions, the method's own observation pipeline) and splits the variance of the belief the
policy reads, standardised as the policy standardises it (VI-HN's running statistics; per coordinate over
the replayed steps for VariBAD, whose policy reads the raw belief, and for PEARL), into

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
``--state-column 8`` adds, per stretch and task, the mean of that column of the state (HalfCheetah's forward
velocity), to see whether the behaviour follows the belief.

The belief is the observation's columns after the state (VariBAD's and VI-HN's belief); for a policy whose
features extractor infers it from a context window in the observation (PEARL), the posterior mean it computes;
for a recurrent policy (RMF-RL, RNN-HN), the actor's hidden state carried through the trial.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from metazoo.apps.report import rollout_observations
from metazoo.progress import Progress
from metazoo.recurrent import ACTOR_SLOT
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


def task_input(trainer: Trainer, observations: np.ndarray, carried: Sequence[Any] = ()) -> np.ndarray:
    """What the policy reads of the task at each replayed step (steps, k): a recurrent policy's actor hidden
    state after each observation (``carried``, RMF-RL's and RNN-HN's), the posterior mean of a features
    extractor that infers it from the observation (``posterior``, PEARL's), else the columns after the state."""
    policy = trainer.agent.model.policy
    if hasattr(policy, "carry_extractors"):
        layout = policy.carry_extractors()[0].layout
        states = np.stack([np.asarray(c, dtype=np.float64).reshape(layout.slots, layout.hidden) for c in carried])
        return states[:, ACTOR_SLOT]
    reader = next((m for m in policy.modules() if callable(getattr(m, "posterior", None))), None)
    if reader is None:
        return observations[:, trainer.method.spec.obs_dim:]
    with torch.no_grad():
        _, mean, _ = reader.posterior(torch.as_tensor(observations, dtype=torch.float32), graph=False)
    return mean.numpy().astype(np.float64)


def state_means(states: np.ndarray, column: int, bounds: Sequence[int]) -> list[list[float]]:
    """Per stretch [bounds[i], bounds[i+1]) of the trial, each task's mean of state ``column`` (``states``:
    tasks, steps, state coordinates)."""
    ends = [*bounds[1:], states.shape[1]]
    return [states[:, lo:hi, column].mean(axis=1).tolist() for lo, hi in zip(bounds, ends, strict=True)]


def standardiser(trainer: Trainer):
    """The map the policy applies to the belief columns: VI-HN's ``BeliefNormalizer`` statistics, or None."""
    extractor = getattr(trainer.agent.model.policy, "features_extractor", None)
    mean, var = getattr(extractor, "belief_mean", None), getattr(extractor, "belief_var", None)
    if mean is None:
        return None
    mean, std = mean.numpy().astype(np.float64), np.sqrt(var.numpy().astype(np.float64) + 1e-8)
    return lambda b: (b - mean) / std


def replay(trainer: Trainer, tasks: Sequence[Any], steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(beliefs (tasks, steps, k), states (tasks, steps, state_dim)) of one trial per task under ``seed``."""
    carried: list[list[Any]] = [[] for _ in tasks]
    observations = []
    for task, states in zip(tasks, carried, strict=True):
        torch.manual_seed(seed)  # the same draws for every task, whatever ran before (PEARL samples z when acting)
        observations.append(rollout_observations(trainer, task, steps, seed, states))
    beliefs = np.stack([task_input(trainer, o, c) for o, c in zip(observations, carried, strict=True)])
    return beliefs, np.stack([o[:, : trainer.method.spec.obs_dim] for o in observations])


def measure(beliefs: np.ndarray, states: np.ndarray, segments: Sequence[int], state_column: int | None,
            scale: Callable[[np.ndarray], np.ndarray] | None) -> dict[str, Any]:
    """The variance split, the raw scale and the per-stretch separation of one replay's beliefs; ``scale``: the
    policy's own standardisation (``standardiser``), or None to standardise over the replayed steps."""
    flat = beliefs.reshape(-1, beliefs.shape[-1])
    raw = {"raw_abs": float(np.abs(beliefs).mean()), "raw_spread": float(flat.std(axis=0).mean())}
    stretches = separation(beliefs, list(segments)) if segments else []
    if stretches and state_column is not None:
        for stretch, means in zip(stretches, state_means(states, state_column, list(segments)), strict=True):
            stretch["state"] = means
    beliefs = scale(beliefs) if scale else (beliefs - flat.mean(axis=0)) / (flat.std(axis=0) + 1e-8)
    return {"standardised_by": "the policy's running statistics" if scale else "the replayed steps",
            **variance_split(beliefs), **raw, "segments": stretches}


def mean_of(measured: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The mean over replays of every figure of ``measure`` (per stretch, and per task for the state means);
    what is not a figure (labels, stretch bounds) is the first replay's."""
    def mean(dicts: Sequence[dict[str, Any]]) -> dict[str, Any]:
        first = dicts[0]
        return {k: np.mean([d[k] for d in dicts], axis=0).tolist() if isinstance(v, float | list) else v
                for k, v in first.items()}

    stretches = [mean([m["segments"][i] for m in measured]) for i in range(len(measured[0]["segments"]))]
    return {**mean([{k: v for k, v in m.items() if k != "segments"} for m in measured]), "segments": stretches}


def probe_run(path: str | Path, segments: Sequence[int] = (), state_column: int | None = None,
              trials: int = 1) -> dict[str, object]:
    trainer = Trainer.resume(path, Progress(enabled=False), lock=False)  # reads the run, writes nothing
    if trainer.load_latest() is None:
        raise SystemExit(f"error: {path} has no checkpoint to load; rerun it (checkpoints are not committed)")
    steps = trainer.method.trial_length
    seed = trainer.exp.settings.seed + 20_000
    tasks = [t for d in trainer.sets["train"] for t in d.tasks]
    if list(segments) != sorted(set(segments)) or any(b < 0 or b >= steps for b in segments):
        raise SystemExit(f"error: --segments {','.join(map(str, segments))} must rise from 0 and stay below the "
                         f"trial's {steps} steps; write e.g. --segments 0,100,{steps // 2}")
    scale = standardiser(trainer)
    measured = [measure(*replay(trainer, tasks, steps, seed + r), segments, state_column, scale)
                for r in range(trials)]
    s = trainer.exp.settings
    return {"run": str(path), "method": s.method, "agent": s.agent, "tasks": len(tasks), "steps": steps,
            "trials": trials, **mean_of(measured), "state_column": state_column if segments else None,
            "task_labels": [",".join(f"{k}={v}" for k, v in t.params) for t in tasks]}


def markdown(rows: Sequence[dict[str, object]], command: str) -> str:
    lines = [f"Belief variance split (`{command}`): shares of the standardised belief's variance, mean over its "
             f"coordinates, one trial per training task, mean over {rows[0]['trials']} replay(s).", "",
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
                      "| steps | largest over coordinates | mean over coordinates |"
                      + (f" state column {r['state_column']}, mean per task ({' / '.join(r['task_labels'])}) |"
                         if r["state_column"] is not None else ""),
                      "|---|---|---|" + ("---|" if r["state_column"] is not None else "")]
            lines += [f"| {s['from']}-{s['to']} | {s['max']:.2f} | {s['mean']:.2f} |"
                      + (" " + " / ".join(f"{v:.2f}" for v in s["state"]) + " |" if "state" in s else "")
                      for s in r["segments"]]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders of VariBAD, VI-HN, PEARL, RMF-RL or RNN-HN with a "
                        "checkpoint")
    parser.add_argument("--out", help="also write the table to this file")
    parser.add_argument("--segments", help="comma-separated first steps of the trial's stretches, e.g. 0,100,500: "
                        "how far apart the tasks' beliefs are in each")
    parser.add_argument("--trials", type=int, default=1, help="replays of one trial per task, each with its own "
                        "seed; every figure is their mean (default: 1)")
    parser.add_argument("--state-column", type=int, help="with --segments: also each task's mean of this state "
                        "column per stretch (8: HalfCheetah's forward velocity)")
    args = parser.parse_args(argv)
    if args.state_column is not None and not args.segments:
        parser.error("--state-column needs --segments: write e.g. --segments 0,100 --state-column 8")
    segments = [int(s) for s in args.segments.split(",")] if args.segments else []
    command = "python benchmarks/belief_probe.py " + " ".join(args.runs)
    command += f" --segments {args.segments}" if args.segments else ""
    command += f" --state-column {args.state_column}" if args.state_column is not None else ""
    command += f" --trials {args.trials}" if args.trials != 1 else ""
    if args.trials < 1:
        parser.error(f"--trials {args.trials}: replay at least one trial, e.g. --trials 3")
    text = markdown([probe_run(r, segments, args.state_column, args.trials) for r in args.runs], command)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
