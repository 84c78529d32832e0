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
- ``readout``: the R² of the goals from the features the policy network is given at the episode's last
  step (its features extractor's output: the state and whatever the method derives from the history,
  EMERALD's x and z, VariBAD's belief, PEARL's sampled z, the recurrent methods' readout of their hidden
  state), by a ridge regression fitted on the training goals' trials. Where it is high and ``follow`` is
  not, the policy is given the goal and does not use it; where both are low, nothing about the goal
  reached the policy.

A method whose return beats plain SAC's without ``follow`` rising has found a better blind path, not
the goal; one whose second episode follows and first does not explores first and exploits after.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo.errors import MetazooError, RunDirError
from metazoo.evaluate import evaluate_distribution
from metazoo.interfaces import TaskDistribution
from metazoo.progress import Progress
from metazoo_pointgoal.envs import goal_of


class EndPoints(VecEnvWrapper):
    """Records (trial row, episode in trial, final position) of every episode the raw env finishes."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.ends: list[tuple[int, int, np.ndarray]] = []

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            self.ends.append((int(i), int(infos[i]["episode_in_trial"]),
                              np.asarray(infos[i]["terminal_observation"], dtype=np.float64)))
        return obs, rewards, dones, infos


class InputRecorder:
    """An agent that records, at every step, the features its policy network is given, then lets ``agent`` act.

    The features are the output of the actor's features extractor (SAC's actor, PPO's policy), on the
    observation as the agent receives it and, for the recurrent methods, with the hidden state the
    evaluation carries: the state and whatever the method derives from its history (EMERALD's x and z,
    VariBAD's belief, PEARL's sampled z, RMF-RL's and the hypernetworks' recurrent readout).
    """

    def __init__(self, agent: Any) -> None:
        self.agent, self.inputs = agent, []

    def predict(self, obs: np.ndarray, **kwargs: Any) -> tuple[np.ndarray, Any]:
        self.inputs.append(policy_features(self.agent.model.policy, obs, kwargs.get("state")))
        return self.agent.predict(obs, **kwargs)


@torch.no_grad()
def policy_features(policy: Any, obs: np.ndarray, state: Any) -> np.ndarray:
    """What the policy network of an SB3 ``policy`` reads for ``obs`` (and a carried ``state``), (n, d)."""
    extractor = policy.actor.features_extractor if hasattr(policy, "actor") else policy.pi_features_extractor
    flat = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
    if state is not None and hasattr(extractor, "layout") and hasattr(extractor.layout, "with_hidden"):
        flat = extractor.layout.with_hidden(flat, state)
    out = extractor(torch.as_tensor(np.asarray(flat, dtype=np.float32), device=policy.device))
    return out.cpu().numpy().astype(np.float64).reshape(len(obs), -1)


class Trials(NamedTuple):
    """One evaluation trial per goal: goals (n, 2), end points (n, k, 2), the policy's input at the last step
    of each episode (n, k, d)."""

    goals: np.ndarray
    ends: np.ndarray
    inputs: np.ndarray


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


def readout_r2(fit_x: np.ndarray, fit_y: np.ndarray, x: np.ndarray, y: np.ndarray, ridge: float = 1.0) -> float:
    """R² on (x, y) of a ridge regression of y on x fitted on (fit_x, fit_y), features standardised on fit_x.

    Constant features get unit scale, so a policy input that never varies predicts the mean goal of the
    fit set and scores at most 0.
    """
    mu, sd = fit_x.mean(axis=0), fit_x.std(axis=0)
    sd = np.where(sd > 1e-8, sd, 1.0)
    a = np.hstack([(fit_x - mu) / sd, np.ones((len(fit_x), 1))])
    penalty = ridge * np.eye(a.shape[1])
    penalty[-1, -1] = 0.0  # the intercept is not shrunk
    w = np.linalg.solve(a.T @ a + penalty, a.T @ fit_y)
    pred = np.hstack([(x - mu) / sd, np.ones((len(x), 1))]) @ w
    return float(1.0 - ((y - pred) ** 2).sum() / ((y - y.mean(axis=0)) ** 2).sum())


def run_trials(trainer: Any, dist: TaskDistribution, seed: int) -> Trials:
    """One evaluation trial per task of ``dist`` through metazoo's evaluation, watched from both sides."""
    watchers: list[EndPoints] = []

    def watch(venv: VecEnv) -> VecEnv:
        watchers.append(EndPoints(venv))
        return watchers[-1]

    k, horizon = trainer.method.episodes_per_trial, trainer.sampler.horizon
    agent = InputRecorder(trainer.agent)
    result = evaluate_distribution(agent, trainer.method, trainer.sampler, dist, action_kind=trainer.action_kind,
                                   episodes=len(dist.tasks) * k, seed=seed, watch=watch)
    by_id = {t.id: goal_of(t) for t in dist.tasks}
    goals = np.array([by_id[task] for task in result["tasks"]])
    ends = np.zeros((len(goals), k, 2))
    for row, episode, end in watchers[-1].ends:
        if episode < k:
            ends[row, episode] = end
    # point-goal episodes never end early, so every trial is at step t of its episode at the same time.
    inputs = np.stack([agent.inputs[(e + 1) * horizon - 1] for e in range(k)], axis=1)
    return Trials(goals, ends, inputs)


def probe_run(path: str | Path, regimes: Sequence[str] = ("train", "test", "extrapolation"),
              seed: int = 0) -> list[dict[str, Any]]:
    """One row per regime and episode of the trial for the run at ``path`` (its latest checkpoint).

    ``readout`` is the R² of the regime's goals from the policy's input at the last step of the episode,
    by a ridge regression fitted on the training goals' trials (so on ``train`` it is a fit, elsewhere a
    held-out score).
    """
    from metazoo.train import Trainer

    trainer = Trainer.resume(path, Progress(enabled=False))
    try:
        if not trainer.sampler.name.startswith("point-goal"):
            raise MetazooError(f"{path} is a {trainer.sampler.name} run; the probe reads point-goal runs")
        if not trainer.load_latest():
            raise RunDirError(f"{path} has no checkpoint to probe; train it first")
        trials = {regime: [run_trials(trainer, d, seed + 1000 * i) for i, d in enumerate(trainer.sets[regime])]
                  for regime in dict.fromkeys(["train", *regimes]) if regime in trainer.sets}
        fit = Trials(*(np.concatenate(parts) for parts in zip(*trials["train"], strict=True)))
        rows = []
        for regime in regimes:
            for t in trials.get(regime, ()):
                for e in range(trainer.method.episodes_per_trial):
                    rows.append({"run": Path(path).name, "method": trainer.exp.settings.method,
                                 "agent": trainer.exp.settings.agent, "regime": regime, "episode": e + 1,
                                 **summarise(t.goals, t.ends[:, e]),
                                 "readout": readout_r2(fit.inputs[:, e], fit.goals, t.inputs[:, e], t.goals)})
        return rows
    finally:
        trainer.run_dir.unlock()


METRICS = ("follow", "distance", "radius", "readout")
LEGEND = ("`follow` is the slope of the end point's angle on the goal's (1: turns with the goal, 0: task-blind), "
          "`distance` the mean distance to the goal, `radius` the mean distance from the origin, `readout` the "
          "R² of the goals from the features the policy network is given at the episode's last step (ridge "
          "regression fitted on the training goals).")


def by_method(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows averaged over the runs of each (method, agent, regime, episode): mean and std of every metric."""
    groups: dict[tuple[str, str, str, int], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["agent"], r["regime"], r["episode"]), []).append(r)
    out = []
    for (method, agent, regime, episode), members in groups.items():
        row: dict[str, Any] = {"method": method, "agent": agent, "regime": regime, "episode": episode,
                               "runs": len(members)}
        for m in METRICS:
            values = np.array([r[m] for r in members])
            row[m], row[f"{m}_std"] = float(values.mean()), float(values.std(ddof=1)) if len(values) > 1 else 0.0
        out.append(row)
    return out


def markdown(rows: list[dict[str, Any]], command: str, *, grouped: bool = False) -> str:
    """The probe's table: one row per run, or per method (mean ± std over its runs) when ``grouped``."""
    lines = [f"Where each episode ends on point-goal (`{command}`): {LEGEND}", ""]
    if grouped:
        lines += ["| method | agent | runs | regime | episode | " + " | ".join(METRICS) + " |",
                  "|---|---|---|---|---|" + "---|" * len(METRICS)]
        for r in by_method(rows):
            cells = " | ".join(f"{r[m]:.2f} ± {r[m + '_std']:.2f}" for m in METRICS)
            lines.append(f"| {r['method']} | {r['agent']} | {r['runs']} | {r['regime']} | {r['episode']} | {cells} |")
    else:
        lines += ["| run | regime | episode | " + " | ".join(METRICS) + " |", "|---|---|---|" + "---|" * len(METRICS)]
        for r in rows:
            cells = " | ".join(f"{r[m]:.2f}" for m in METRICS)
            lines.append(f"| {r['run']} | {r['regime']} | {r['episode']} | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run folders of point-goal runs")
    p.add_argument("--regimes", default="train,test,extrapolation", help="comma-separated regimes")
    p.add_argument("--by-method", action="store_true", help="one row per method: mean ± std over its runs")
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
    command = f"python -m metazoo_pointgoal.probe --regimes {args.regimes}" + (" --by-method" if args.by_method else "")
    text = markdown(rows, f"{command}, {len(args.runs)} runs", grouped=args.by_method)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
