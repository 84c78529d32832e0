"""Does a trained policy go to the goal? A behavioural probe of task inference on point-goal.

    python -m metazoo_pointgoal.probe benchmarks/runs-v2/*-sac-point-goal-cpu-s0 --out probe.md

It reads no part of a method, so every method is probed the same way: it loads a run's latest
checkpoint, runs it through metazoo's evaluation on the goal sets (one trial per goal, with a watcher
under the method's wrappers) and records where each episode ends. Per run, regime and episode of the
trial:

- ``follow``: the least-squares slope of the end point's angle on the goal's angle. 1 when the end
  point turns with the goal, 0 for a task-blind policy, which ends in the same place for every goal.
- ``distance``: the mean distance from the end point to the goal.
- ``radius``: the mean distance of the end point from the origin (the goals lie at 1).

A method whose return beats plain SAC's without ``follow`` rising has found a better blind path, not
the goal; one whose second episode follows and first does not explores first and exploits after.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo.errors import MetazooError, RunDirError
from metazoo.evaluate import evaluate_distribution
from metazoo.interfaces import TaskDistribution
from metazoo.progress import Progress
from metazoo_pointgoal.envs import goal_of


class EndPoints(VecEnvWrapper):
    """Records (task id, episode in trial, final position) of every episode the raw env finishes."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.ends: list[tuple[str, int, np.ndarray]] = []

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            info = infos[i]
            self.ends.append((info["task"], int(info["episode_in_trial"]),
                              np.asarray(info["terminal_observation"], dtype=np.float64)))
        return obs, rewards, dones, infos


def follow_slope(goal_degrees: np.ndarray, end_degrees: np.ndarray) -> float:
    """Least-squares slope of end-point angles on goal angles (both in degrees); 0 if goals do not vary."""
    g = goal_degrees - goal_degrees.mean()
    if not np.any(g):
        return 0.0
    return float(np.dot(g, end_degrees - end_degrees.mean()) / np.dot(g, g))


def summarise(goals: np.ndarray, ends: np.ndarray) -> dict[str, float]:
    """``follow``, ``distance`` and ``radius`` of end points ``ends`` (n, 2) for goals ``goals`` (n, 2)."""
    goal_deg = np.degrees(np.arctan2(goals[:, 1], goals[:, 0]))
    # Every goal set lies within [-45, 225] degrees: angles are read on [-90, 270), and each end point's
    # angle within 180 degrees of its goal's, so that no set is cut in two at 180 degrees.
    goal_deg = np.where(goal_deg < -90.0, goal_deg + 360.0, goal_deg)
    end_deg = np.degrees(np.arctan2(ends[:, 1], ends[:, 0]))
    end_deg = goal_deg + (end_deg - goal_deg + 180.0) % 360.0 - 180.0
    return {"follow": follow_slope(goal_deg, end_deg),
            "distance": float(np.linalg.norm(ends - goals, axis=1).mean()),
            "radius": float(np.linalg.norm(ends, axis=1).mean())}


def end_points(trainer: Any, dist: TaskDistribution, seed: int) -> list[tuple[str, int, np.ndarray]]:
    """(task id, episode in trial, end point) of one evaluation trial per task of ``dist``."""
    watchers: list[EndPoints] = []

    def watch(venv: VecEnv) -> VecEnv:
        watchers.append(EndPoints(venv))
        return watchers[-1]

    evaluate_distribution(trainer.agent, trainer.method, trainer.sampler, dist, action_kind=trainer.action_kind,
                          episodes=len(dist.tasks) * trainer.method.episodes_per_trial, seed=seed, watch=watch)
    return watchers[-1].ends


def probe_run(path: str | Path, regimes: Sequence[str] = ("train", "test", "extrapolation"),
              seed: int = 0) -> list[dict[str, Any]]:
    """One row per regime and episode of the trial for the run at ``path`` (its latest checkpoint)."""
    from metazoo.train import Trainer

    trainer = Trainer.resume(path, Progress(enabled=False))
    try:
        if not trainer.sampler.name.startswith("point-goal"):
            raise MetazooError(f"{path} is a {trainer.sampler.name} run; the probe reads point-goal runs")
        if not trainer.load_latest():
            raise RunDirError(f"{path} has no checkpoint to probe; train it first")
        rows = []
        for regime in regimes:
            for i, dist in enumerate(trainer.sets.get(regime, ())):
                ends = end_points(trainer, dist, seed + 1000 * i)
                by_id = {t.id: goal_of(t) for t in dist.tasks}
                for episode in range(trainer.method.episodes_per_trial):
                    pairs = [(by_id[task], end) for task, j, end in ends if j == episode]
                    goals, points = (np.array(x) for x in zip(*pairs, strict=True))
                    rows.append({"run": Path(path).name, "regime": regime, "episode": episode + 1,
                                 **summarise(goals, points)})
        return rows
    finally:
        trainer.run_dir.unlock()


def markdown(rows: list[dict[str, Any]], command: str) -> str:
    lines = [f"Where each episode ends on point-goal (`{command}`): `follow` is the slope of the end point's "
             "angle on the goal's (1: turns with the goal, 0: task-blind), `distance` the mean distance "
             "to the goal, `radius` the mean distance from the origin.", "",
             "| run | regime | episode | follow | distance | radius |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['run']} | {r['regime']} | {r['episode']} | {r['follow']:.2f} | "
                     f"{r['distance']:.2f} | {r['radius']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run folders of point-goal runs")
    p.add_argument("--regimes", default="train,test,extrapolation", help="comma-separated regimes")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    rows: list[dict[str, Any]] = []
    try:
        for run in args.runs:
            rows += probe_run(run, args.regimes.split(","))
            print(f"[probe] {run}", file=sys.stderr, flush=True)
    except MetazooError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    text = markdown(rows, " ".join(["python -m metazoo_pointgoal.probe", *(argv or sys.argv[1:])]))
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
