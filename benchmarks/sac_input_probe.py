"""Does SAC on HalfCheetah stall on any 10-d linear compression of the state, or on EMERALD's x only?

    python benchmarks/sac_input_probe.py --seeds 0 --steps 50000 \
        --runs benchmarks/measurements/sac-input-probe-halfcheetah.jsonl \
        --out benchmarks/measurements/sac-input-probe-halfcheetah.md

EMERALD-SAC does not learn to run on HalfCheetah-volume at the cpu preset, even with an ARM whose 10-d x
keeps every state coordinate at R^2 >= 0.5 (`method.reconstruction_weight=10`; the ledger). This probe trains
SB3's SAC, with metazoo's HalfCheetah cpu-preset SAC settings, on HalfCheetah-v5 (one task) under three
observations of the same 17-d state s:

- ``state``: s itself, what plain SAC sees;
- ``random-linear``: A s' standardised per coordinate, s' the state standardised by random-policy statistics
  and A a random 17 x 10 Gaussian matrix: a 10-d linear compression with no learning in it;
- ``emerald-x``: psi(s, z = 0) of a task-agnostic EMERALD ARM fitted by metazoo on the halfcheetah-volume
  cpu preset's offline data (the same seed), with ``--arm-set`` overrides (default: the reconstruction
  weight of 10 that keeps every coordinate).

Each is scored by 4 deterministic episodes after training; ``--runs`` keeps one JSON line per finished
(condition, seed, steps), so a killed probe resumes; emerald-x under other ARM settings is its own condition,
``emerald-x [settings]``. If the random compression stalls SAC as x does, the
latent size at this budget explains EMERALD-SAC's HalfCheetah rows; if only x does, psi adds a problem.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from metazoo.experiment import resolve

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ppo_input_probe import (  # noqa: E402 - the sibling probe's wrapper, ARM fit and resumable grid
    Embed,
    Embedded,
    emerald_psi,
    publish,
    random_states,
    returns_table,
    run_grid,
    standardised_projection,
)
from throughput import raw_sb3_model  # noqa: E402 - the sibling script's SB3 model with metazoo's agent settings

ENV_ID = "HalfCheetah-v5"
FAMILY = "halfcheetah-volume"
CONDITIONS = ("state", "random-linear", "emerald-x")
ARM_SETTINGS = ("method.reconstruction_weight=10",)


def embedding(condition: str, seed: int, dim: int = 10, arm_settings: tuple[str, ...] = ARM_SETTINGS
              ) -> tuple[Embed, int]:
    """The observation map of ``condition`` for ``seed``, and its output size."""
    if condition == "emerald-x":
        return emerald_psi(seed, FAMILY, arm_settings)
    if condition == "state":
        return (lambda s: s), gym.make(ENV_ID).observation_space.shape[0]
    if condition == "random-linear":
        states = random_states(5000, seed, ENV_ID)
        a = np.random.default_rng(seed).normal(size=(states.shape[1], dim)).astype(np.float32)
        return standardised_projection(states, a, eps=1e-6), dim
    raise ValueError(f"unknown condition {condition!r}; choose from {', '.join(CONDITIONS)}")


def label(condition: str, arm_settings: tuple[str, ...]) -> str:
    """The name ``condition`` is recorded under: emerald-x with other than the default ARM settings carries them,
    so a ``--runs`` file never answers for an ARM it did not fit."""
    if condition == "emerald-x" and arm_settings != ARM_SETTINGS:
        return f"emerald-x [{' '.join(arm_settings)}]"
    return condition


def trainer(arm_settings: tuple[str, ...], episodes: int = 4):
    """``train(name, seed, steps)``: SAC on ``ENV_ID`` under the condition ``label`` named ``name``; its mean
    return and CPU seconds."""

    def train(name: str, seed: int, steps: int) -> tuple[float, float]:
        condition = next(c for c in CONDITIONS if label(c, arm_settings) == name)
        torch.set_num_threads(1)
        started = time.process_time()
        embed, dim = embedding(condition, seed, arm_settings=arm_settings)
        exp = resolve(method="none", agent="sac", family=FAMILY, preset="cpu", seed=seed)

        def wrap(env: gym.Env) -> gym.Env:
            return Embedded(env, embed, dim)

        model = raw_sb3_model(exp, ENV_ID, seed, wrapper_class=wrap)
        model.learn(steps)
        eval_env = make_vec_env(ENV_ID, n_envs=1, seed=seed + 10_000, wrapper_class=wrap)
        mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=episodes, deterministic=True)
        return float(mean), time.process_time() - started

    return train


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--steps", type=int, default=50_000, help="SAC transitions per run (default: 50000)")
    p.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=CONDITIONS)
    p.add_argument("--arm-set", dest="arm_settings", action="append", metavar="KEY=VALUE",
                   help=f"emerald-x's ARM overrides (repeatable; default: {' '.join(ARM_SETTINGS)})")
    p.add_argument("--runs", help="JSON-lines file of finished runs: read to skip them, appended to")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    arm_settings = tuple(args.arm_settings or ARM_SETTINGS)
    names = [label(c, arm_settings) for c in args.conditions]
    returns = run_grid(trainer(arm_settings), names, args.seeds, args.steps, args.runs)
    seeds = " ".join(map(str, args.seeds))
    text = returns_table(f"SAC on {ENV_ID} under {len(returns)} observations of its state, {args.steps} transitions, "
                         f"seeds {seeds} (`python benchmarks/sac_input_probe.py --seeds {seeds} --steps {args.steps}`;"
                         f" emerald-x's ARM: {' '.join(arm_settings)}); mean return of 4 deterministic episodes.",
                         returns)
    publish(text, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
