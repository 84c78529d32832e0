"""Env steps per second of every task family: the raw env, and through metazoo's multi-task vec env.

    python benchmarks/env_throughput.py                      # every registered family
    python benchmarks/env_throughput.py --families pendulum halfcheetah-volume --steps 5000 --n-envs 4

"raw" steps one ``TaskEnv`` of the family (``sampler.make_env``) in a plain loop, resetting at the
family's horizon; "metazoo" steps ``metazoo.envs.make_vec_env`` (time limit, task switching per
episode, SB3's Monitor and DummyVecEnv) with ``--n-envs`` sub-envs. Both use uniform random actions
drawn in advance, so the figures are the envs' cost alone, without any policy. Steps per second are
per CPU-second of this process (``time.process_time``), so that other work on a shared machine does
not distort them. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from metazoo import plugins
from metazoo.envs import make_vec_env
from metazoo.errors import MetazooError
from metazoo.interfaces import TaskSampler


def raw_steps_per_second(sampler: TaskSampler, kind: str, steps: int, seed: int) -> float:
    env = sampler.make_env(kind)
    tasks = sampler.task_sets()["train"][0].tasks
    env.set_task(tasks[0])
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    t, start = 0, time.process_time()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        t += 1
        if terminated or truncated or t >= sampler.horizon:
            env.reset()
            t = 0
    elapsed = time.process_time() - start
    env.close()
    return steps / elapsed


def metazoo_steps_per_second(sampler: TaskSampler, kind: str, steps: int, n_envs: int, seed: int) -> float:
    venv = make_vec_env(sampler, sampler.task_sets()["train"], n_envs=n_envs, action_kind=kind, seed=seed)
    venv.reset()
    space = venv.action_space
    space.seed(seed)
    batches = [np.stack([space.sample() for _ in range(n_envs)]) for _ in range(max(1, steps // n_envs))]
    start = time.process_time()
    for a in batches:
        venv.step(a if kind == "continuous" else a.reshape(n_envs))
    elapsed = time.process_time() - start
    venv.close()
    return len(batches) * n_envs / elapsed


def row(name: str, steps: int, n_envs: int, seed: int) -> str:
    cls = plugins.registry().get("task_sampler", name)
    sampler = cls(cls.config_model(), seed=seed)
    kind = cls.action_kinds[-1]  # continuous where offered (what SAC sees)
    try:
        sampler.task_sets()  # builds (and caches) what the family needs before the clock starts
        raw = raw_steps_per_second(sampler, kind, steps, seed)
        vec = metazoo_steps_per_second(sampler, kind, steps, n_envs, seed)
    except MetazooError as exc:
        return f"| {name} | {kind} | {sampler.horizon} | n/a | n/a | n/a ({exc}) |"
    return f"| {name} | {kind} | {sampler.horizon} | {raw:,.0f} | {vec:,.0f} | {vec / raw:.2f} |"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", nargs="*", help="family names (default: every registered family)")
    parser.add_argument("--steps", type=int, default=3000, help="env steps per measurement")
    parser.add_argument("--n-envs", type=int, default=4, help="sub-envs of the metazoo vec env")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    names = args.families or plugins.registry().names("task_sampler")
    print(f"{args.steps} random-action steps per cell, per CPU-second; "
          f"metazoo = make_vec_env with {args.n_envs} sub-envs.\n")
    print("| family | actions | horizon | raw steps/s | metazoo steps/s | metazoo / raw |")
    print("|---|---|---|---|---|---|")
    for name in names:
        print(row(name, args.steps, args.n_envs, args.seed), flush=True)


if __name__ == "__main__":
    main()
