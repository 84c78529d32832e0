"""Success of Meta-World's scripted policies through metazoo's own evaluation path.

    python -m metazoo_metaworld.reference --family metaworld-ml1-door-open --episodes 10

A learned agent's 0 % success says nothing until the same path is shown to count a success that
happens. This runs each env class's hand-written policy (``metaworld.policies.ENV_POLICY_MAP``) as the
agent of ``metazoo.evaluate.evaluate_distribution``, on the family's train and test goals, with the
observations a policy trained by metazoo sees (Meta-World's ML setting: the goal zeroed). Policies that
steer by the goal therefore fail here by design; the door, window and button policies read only the
object's position. The table is the reference success of each family's regimes at the family's horizon.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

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
    args = p.parse_args(argv)
    cls = plugins.registry().get("task_sampler", args.family)
    if cls.metric != "success":
        print(f"error: {args.family!r} is not a Meta-World family; use a metaworld-* family", file=sys.stderr)
        return 2
    sampler = cls(cls.config_model(), seed=args.seed)
    print(markdown(scripted_success(sampler, args.episodes, args.seed), args.family, sampler.horizon))
    return 0


if __name__ == "__main__":
    sys.exit(main())
