"""The evaluation protocol (DESIGN §9): per test environment, N deterministic episodes.

Each of N episodes belongs to a trial of ``episodes_per_trial`` episodes on one task; trials run
side by side in one vector env, their tasks drawn round-robin from the environment's task list
(shuffled with the evaluation seed). Histories start empty at each trial.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from metazoo.envs import make_vec_env
from metazoo.interfaces import ActionKind, Agent, Method, TaskDistribution, TaskSampler, TaskSets


def evaluate_distribution(
    agent: Agent, method: Method, sampler: TaskSampler, dist: TaskDistribution, *,
    action_kind: ActionKind, episodes: int, seed: int,
) -> dict[str, Any]:
    """Returns (and success rates) of ``episodes`` deterministic episodes on ``dist``."""
    k = method.episodes_per_trial
    n_trials = math.ceil(episodes / k)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(dist.tasks))
    schedules = [[dist.tasks[order[i % len(order)]]] for i in range(n_trials)]
    venv = method.wrap_env(
        make_vec_env(sampler, [dist], n_envs=n_trials, action_kind=action_kind, episodes_per_trial=k,
                     schedules=schedules, seed=seed),
        training=False,
    )
    obs = venv.reset()
    done_episodes = np.zeros(n_trials, dtype=np.int64)
    returns = np.zeros((n_trials, k))
    successes = np.zeros((n_trials, k))
    state = None
    starts = np.ones(n_trials, dtype=bool)
    while (done_episodes < k).any():
        actions, state = agent.predict(obs, state=state, episode_start=starts, deterministic=True)
        obs, _, dones, infos = venv.step(actions)
        starts = dones
        for i in np.flatnonzero(dones):
            j = done_episodes[i]
            if j < k:
                returns[i, j] = infos[i]["episode"]["r"]
                successes[i, j] = infos[i].get("episode_success", 0.0)
                done_episodes[i] += 1
    venv.close()
    flat = returns.reshape(-1)[:episodes]
    result = {
        "mean": float(flat.mean()),
        "std": float(flat.std()),
        "returns": flat.tolist(),
        "tasks": [schedules[i][0].id for i in range(n_trials)],
        "by_episode_in_trial": returns.mean(axis=0).tolist(),
    }
    if sampler.metric == "success":
        s = successes.reshape(-1)[:episodes]
        result["success"] = float(s.mean())
    return result


def evaluate(
    agent: Agent, method: Method, sampler: TaskSampler, sets: TaskSets, *, action_kind: ActionKind,
    episodes: int, seed: int, regimes: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Per regime: each environment's result, and the regime mean / std over all its episodes."""
    out: dict[str, Any] = {}
    for r, (regime, dists) in enumerate(sets.items()):
        if regimes is not None and regime not in regimes:
            continue
        envs = {
            d.name: evaluate_distribution(agent, method, sampler, d, action_kind=action_kind,
                                          episodes=episodes, seed=seed + 1000 * r + i)
            for i, d in enumerate(dists)
        }
        every = np.concatenate([np.asarray(e["returns"]) for e in envs.values()])
        summary: dict[str, Any] = {"mean": float(every.mean()), "std": float(every.std()), "envs": envs}
        if sampler.metric == "success":
            summary["success"] = float(np.mean([e["success"] for e in envs.values()]))
        out[regime] = summary
    return out
