"""Success of Meta-World's scripted policies through metazoo's own evaluation path.

    python -m metazoo_metaworld.reference --family metaworld-ml1-door-open --episodes 10
    python -m metazoo_metaworld.reference --run benchmarks/runs-v2/none-sac-metaworld-ml1-door-open-cpu-s0-300k

A learned agent's 0 % success says nothing until the same path is shown to count a success that
happens. This runs each env class's hand-written policy (``metaworld.policies.ENV_POLICY_MAP``) as the
agent of ``metazoo.evaluate.evaluate_distribution``, on the family's train and test goals, with the
observations a policy trained by metazoo sees (Meta-World's ML setting: the goal zeroed). Policies that
steer by the goal therefore fail here by design; the door, window and button policies read only the
object's position. The table is the reference success of each family's regimes at the family's horizon.

``--run RUN`` also replays a trained run's agent (its last checkpoint) through the same path and sets the
stages of the task beside the scripted policy's, from the env's own reward terms (``info``), each the
mean over episodes of its best value in the episode: ``reach`` (``near_object``), ``grasp`` (the share of
steps with ``grasp_success``) and ``in place`` (``in_place_reward``: 1 when the object is where the task
wants it, e.g. the door open). So a 0 % success rate says which stage the agent does not reach.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo import plugins
from metazoo.envs import spec_of
from metazoo.evaluate import distribution_seed, evaluate_distribution
from metazoo.interfaces import TaskSampler


class ScriptedPolicyAgent:
    """An ``Agent`` whose actions come from one Meta-World scripted policy, row by row."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        actions = np.stack([self.policy.get_action(np.asarray(o, dtype=np.float64)) for o in obs])
        return np.clip(actions, -1.0, 1.0).astype(np.float32), state


def scripted_policy(env_name: str) -> Any:
    """A fresh instance of Meta-World's scripted policy for ``env_name`` (e.g. ``door-open-v3``)."""
    from metaworld.policies import ENV_POLICY_MAP

    if env_name not in ENV_POLICY_MAP:
        raise KeyError(f"Meta-World has no scripted policy for {env_name!r}")
    return ENV_POLICY_MAP[env_name]()


def scripted_success(sampler: TaskSampler, episodes: int, seed: int = 0) -> dict[str, dict[str, dict[str, Any]]]:
    """Regime -> env class -> the scripted policy's success rate and mean return over ``episodes``."""
    none = plugins.registry().get("method", "none")
    method = none(none.config_model(), spec=spec_of(sampler, "continuous"))
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for r, (regime, dists) in enumerate(sampler.task_sets().items()):
        out[regime] = {}
        for i, dist in enumerate(dists):
            agent = ScriptedPolicyAgent(scripted_policy(dist.name))
            result = evaluate_distribution(agent, method, sampler, dist, action_kind="continuous",
                                           episodes=episodes, seed=distribution_seed(seed, r, i))
            out[regime][dist.name] = {"success": result["success"], "mean": result["mean"],
                                      "episodes": len(result["returns"])}
    return out


#: Meta-World's reward terms that ``StageWatch`` follows, and how an episode's value of each is taken.
STAGES: dict[str, tuple[str, Callable[[list[float]], Any]]] = {
    "reach": ("near_object", np.max), "grasp": ("grasp_success", np.mean), "in place": ("in_place_reward", np.max)}


class StageWatch(VecEnvWrapper):
    """Records, per finished episode of each sub-env, the stages of ``STAGES`` from the env's ``info``."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.episodes: list[dict[str, float]] = []
        self._open: list[dict[str, list[float]]] = [{} for _ in range(venv.num_envs)]

    def reset(self) -> np.ndarray:
        self._open = [{} for _ in range(self.num_envs)]
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            for name, (key, _) in STAGES.items():
                if key in info:
                    self._open[i].setdefault(name, []).append(float(info[key]))
            if dones[i]:
                self.episodes.append({name: float(STAGES[name][1](values)) for name, values in self._open[i].items()})
                self._open[i] = {}
        return obs, rewards, dones, infos


class StageWatches:
    """The ``watch`` of ``evaluate_distribution``: a ``StageWatch`` on each vector env it is given, all kept."""

    def __init__(self) -> None:
        self.watches: list[StageWatch] = []

    def __call__(self, venv: VecEnv) -> VecEnv:
        self.watches.append(StageWatch(venv))
        return self.watches[-1]

    def episodes(self) -> list[dict[str, float]]:
        return [e for w in self.watches for e in w.episodes]


def stages(agent_for: Callable[[str], Any], method: Any, sampler: TaskSampler, episodes: int,
           seed: int = 0) -> dict[str, dict[str, float]]:
    """Regime -> success rate and the mean stage values (``STAGES``) over every env class; ``agent_for``
    gives the agent of an env class (by name)."""
    out: dict[str, dict[str, float]] = {}
    for r, (regime, dists) in enumerate(sampler.task_sets().items()):
        watches = StageWatches()
        results = [evaluate_distribution(agent_for(dist.name), method, sampler, dist, action_kind="continuous",
                                         episodes=episodes, seed=distribution_seed(seed, r, i), watch=watches)
                   for i, dist in enumerate(dists)]
        recorded = watches.episodes()
        out[regime] = {"success": float(np.mean([x["success"] for x in results])),
                       **{name: float(np.mean([e[name] for e in recorded if name in e])) for name in STAGES}}
    return out


def run_agent(run: str) -> tuple[Any, Any, TaskSampler]:
    """The agent, method and sampler of a trained run's last checkpoint (read only)."""
    from metazoo.progress import Progress
    from metazoo.train import Trainer

    trainer = Trainer.resume(run, Progress(enabled=False), lock=False)
    if trainer.load_latest() is None:
        raise SystemExit(f"error: {run} has no checkpoint to load; rerun it (checkpoints are not committed)")
    return trainer.agent, trainer.method, trainer.sampler


def stages_markdown(rows: dict[str, dict[str, dict[str, float]]], episodes: int) -> str:
    lines = [f"Stages of the task, {episodes} episodes per env class and regime (mean over episodes of the best "
             "value in each; grasp: share of steps):", "",
             "| agent | regime | success % | reach | grasp | in place |", "|---|---|---|---|---|---|"]
    for who, by_regime in rows.items():
        for regime, v in by_regime.items():
            lines.append(f"| {who} | {regime} | {100 * v['success']:.0f} | {v['reach']:.3f} | {v['grasp']:.3f} | "
                         f"{v['in place']:.3f} |")
    return "\n".join(lines) + "\n"


def markdown(results: dict[str, dict[str, dict[str, Any]]], family: str, horizon: int) -> str:
    lines = [f"Meta-World's scripted policies through metazoo's evaluation, {family}, horizon {horizon} "
             "(goal hidden from the policy):", "",
             "| regime | env | episodes | success % | mean return |", "|---|---|---|---|---|"]
    for regime, envs in results.items():
        for env, r in envs.items():
            lines.append(f"| {regime} | {env} | {r['episodes']} | {100 * r['success']:.0f} | {r['mean']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", default="metaworld-ml1-door-open", help="a Meta-World family (default: door-open)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per env class and regime (default: 10)")
    p.add_argument("--seed", type=int, default=0, help="benchmark and evaluation seed (default: 0)")
    p.add_argument("--run", help="a trained run on a Meta-World family: set its stages beside the scripted "
                   "policy's (the family is the run's)")
    args = p.parse_args(argv)
    if args.run:
        agent, method, sampler = run_agent(args.run)
        if sampler.metric != "success":
            print(f"error: {args.run} is not a run on a Meta-World family; pass a metaworld-* run", file=sys.stderr)
            return 2
        none = plugins.registry().get("method", "none")
        blind = none(none.config_model(), spec=spec_of(sampler, "continuous"))
        rows = {"scripted": stages(lambda name: ScriptedPolicyAgent(scripted_policy(name)), blind, sampler,
                                   args.episodes, args.seed),
                args.run: stages(lambda _: agent, method, sampler, args.episodes, args.seed)}
        print(stages_markdown(rows, args.episodes))
        return 0
    cls = plugins.registry().get("task_sampler", args.family)
    if cls.metric != "success":
        print(f"error: {args.family!r} is not a Meta-World family; use a metaworld-* family", file=sys.stderr)
        return 2
    sampler = cls(cls.config_model(), seed=args.seed)
    print(markdown(scripted_success(sampler, args.episodes, args.seed), args.family, sampler.horizon))
    return 0


if __name__ == "__main__":
    sys.exit(main())
