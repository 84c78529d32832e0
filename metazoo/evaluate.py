"""The evaluation protocol (DESIGN §9): per test environment, N deterministic episodes.

Episodes come in trials of ``episodes_per_trial`` (k) episodes on one task; trials run side by side in
one vector env and histories start empty at each trial. Every task of an environment is weighted
equally: an environment with T tasks gets ``ceil(N / k)`` trials rounded up to a multiple of T, the
same number of trials on each task, or, when that is fewer than T, as many distinct tasks drawn
without replacement (shuffled with the evaluation seed). Every episode of every trial is counted;
``by_episode_in_trial`` separates the first episode of a trial from the later ones.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from metazoo.envs import make_vec_env
from metazoo.interfaces import ActionKind, Agent, Method, TaskDistribution, TaskSampler, TaskSets


def trial_schedule(n_tasks: int, episodes: int, episodes_per_trial: int, rng: np.random.Generator) -> list[int]:
    """Task indices, one per trial: at least ``episodes`` episodes, every task in it equally often."""
    if n_tasks < 1 or episodes < 1 or episodes_per_trial < 1:
        raise ValueError("evaluation needs at least one task, one episode and one episode per trial")
    trials = math.ceil(episodes / episodes_per_trial)
    order = rng.permutation(n_tasks)
    if trials < n_tasks:
        return order[:trials].tolist()
    per_task = math.ceil(trials / n_tasks)
    return np.tile(order, per_task).tolist()


def distribution_seed(seed: int, regime_index: int, dist_index: int) -> int:
    """The evaluation seed of the ``dist_index``-th environment of the ``regime_index``-th regime."""
    return seed + 1000 * regime_index + dist_index


def evaluate_distribution(
    agent: Agent, method: Method, sampler: TaskSampler, dist: TaskDistribution, *,
    action_kind: ActionKind, episodes: int, seed: int, watch: Callable[[VecEnv], VecEnv] | None = None,
) -> dict[str, Any]:
    """Returns (and success rates) of at least ``episodes`` deterministic episodes on ``dist``.

    ``watch``, if given, wraps the raw vector env under the method's wrappers, so that a probe sees
    what the env does (positions, final observations) while the agent sees what it always sees.
    """
    k = method.episodes_per_trial
    task_of_trial = trial_schedule(len(dist.tasks), episodes, k, np.random.default_rng(seed))
    n_trials = len(task_of_trial)
    schedules = [[dist.tasks[t]] for t in task_of_trial]
    raw = make_vec_env(sampler, [dist], n_envs=n_trials, action_kind=action_kind, episodes_per_trial=k,
                       schedules=schedules, seed=seed)
    venv = method.wrap_env(watch(raw) if watch else raw, training=False)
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
    flat = returns.reshape(-1)
    result = {
        "mean": float(flat.mean()),
        "std": float(flat.std()),
        "returns": flat.tolist(),
        "tasks": [schedules[i][0].id for i in range(n_trials)],
        "trials_per_task": n_trials // len(set(task_of_trial)),
        "counted": "every episode of every trial",
        "by_episode_in_trial": returns.mean(axis=0).tolist(),
    }
    if sampler.metric == "success":
        result["success"] = float(successes.mean())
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
                                          episodes=episodes, seed=distribution_seed(seed, r, i))
            for i, d in enumerate(dists)
        }
        every = np.concatenate([np.asarray(e["returns"]) for e in envs.values()])
        summary: dict[str, Any] = {"mean": float(every.mean()), "std": float(every.std()), "envs": envs}
        if sampler.metric == "success":
            summary["success"] = float(np.mean([e["success"] for e in envs.values()]))
        out[regime] = summary
    return out
