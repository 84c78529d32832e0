"""Is PPO hurt by EMERALD's x itself, or by any redundant 8-d embedding of Pendulum's 3-d state?

    python benchmarks/ppo_input_probe.py --seeds 0 1 2 3 4 --steps 100000 \
        --runs benchmarks/measurements/ppo-input-probe.jsonl --out benchmarks/measurements/ppo-input-probe.md

EMERALD-PPO is below plain PPO on Pendulum even when the policy sees x standardised, although an affine
read-out recovers the state from x at R^2 0.999 (the ledger). This probe trains SB3's PPO, with metazoo's
Pendulum cpu-preset PPO settings, on one Pendulum-v1 task under six observations of the same state s:

- ``state``: s itself, (cos theta, sin theta, theta-dot), what plain PPO sees in the ledger;
- ``random-affine``: A s' + b, s' the state standardised by random-policy statistics (as psi's input), A a
  random 3 x 8 Gaussian matrix and b uniform in [-6, 6], the offsets and spreads that EMERALD's x has;
- ``random-linear``: A s' standardised per coordinate (what ``method.policy_input=standardised`` does);
- ``emerald-x``: psi(s, z = 0) of a task-agnostic EMERALD ARM fitted by metazoo on its cpu-preset offline
  data (the same seed), the policy input of the ``method.task_aware=false`` ledger row;
- ``emerald-x-standardised``: that psi with each coordinate standardised by its random-policy statistics
  (what ``method.policy_input=standardised`` does with the offline data): psi's bends without its offsets;
- ``emerald-affine``: the least-squares affine map of the state closest to that psi on random-policy states:
  x's offsets, scales and correlations without what psi bends.

Each is scored by 10 deterministic episodes after training. ``--runs`` keeps one JSON line per finished
(condition, seed, steps), so a killed probe resumes where it stopped and more seeds can be added later.

If the random embeddings cost PPO as much as EMERALD's x, the input's geometry (8 correlated coordinates
for 3 degrees of freedom) explains the gap; if only ``emerald-x`` does, something psi adds beyond an
affine map does.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from scipy import stats
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from metazoo.experiment import resolve
from metazoo.progress import Progress
from metazoo.train import Trainer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from throughput import raw_sb3_model  # noqa: E402 - the sibling script's SB3 model with metazoo's agent settings

Embed = Callable[[np.ndarray], np.ndarray]
CONDITIONS = ("state", "random-affine", "random-linear", "emerald-x", "emerald-x-standardised", "emerald-affine")


class Embedded(gym.ObservationWrapper):
    """Pendulum with its observation replaced by ``embed(obs)``."""

    def __init__(self, env: gym.Env, embed: Embed, dim: int) -> None:
        super().__init__(env)
        self.embed = embed
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.embed(observation[None].astype(np.float32))[0].astype(np.float32)


def random_states(n: int, seed: int, env_id: str = "Pendulum-v1") -> np.ndarray:
    """Observations of ``env_id`` under a random policy (the ARM's data distribution)."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = []
    for _ in range(n):
        out.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    return np.asarray(out, dtype=np.float32)


@cache
def emerald_psi(seed: int, family: str = "pendulum", overrides: tuple[str, ...] = ()) -> tuple[Embed, int]:
    """psi(s, 0) of a task-agnostic EMERALD ARM fitted on the ``family`` cpu preset's offline data."""
    exp = resolve(method="emerald", agent="ppo", family=family, preset="cpu", seed=seed,
                  overrides=["method.task_aware=false", *overrides])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer.start(exp, Path(tmp) / "run", Progress(enabled=False))
        trainer.pretrain()
    arm = trainer.method.arm

    @torch.no_grad()
    def embed(obs: np.ndarray) -> np.ndarray:
        s = torch.as_tensor(obs)
        return arm.psi(s, s.new_zeros(len(s), exp.method.context_dim)).numpy()

    return embed, exp.method.latent_dim


def standardised(embed: Embed, states: np.ndarray) -> Embed:
    """``embed`` with each output coordinate shifted and scaled to mean 0 and std 1 on ``states``."""
    x = embed(states)
    x_mean, x_std = x.mean(0), x.std(0)
    return lambda s: (embed(s) - x_mean) / x_std


def standardised_projection(states: np.ndarray, a: np.ndarray, eps: float = 0.0) -> Embed:
    """s -> A s' with each output coordinate standardised, s' the state standardised per coordinate; every
    statistic is taken on ``states`` (``eps`` is added to the state's std, for coordinates that barely move)."""
    mean, std = states.mean(0), states.std(0) + eps
    return standardised(lambda s: (s - mean) / std @ a, states)


def embedding(condition: str, seed: int, dim: int = 8) -> tuple[Embed, int]:
    """The observation map of ``condition`` for ``seed``, and its output size."""
    if condition.startswith("emerald"):
        psi, latent = emerald_psi(seed)
        if condition == "emerald-x":
            return psi, latent
    states = random_states(5000, seed)
    mean, std = states.mean(0), states.std(0)
    if condition == "state":
        return (lambda s: s), 3
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(3, dim)).astype(np.float32)
    if condition == "random-affine":
        b = rng.uniform(-6, 6, size=dim).astype(np.float32)
        return (lambda s: (s - mean) / std @ a + b), dim
    if condition == "random-linear":
        return standardised_projection(states, a), dim
    if condition == "emerald-x-standardised":
        return standardised(psi, states), latent
    if condition == "emerald-affine":
        coef = np.linalg.lstsq(np.c_[states, np.ones(len(states))], psi(states), rcond=None)[0].astype(np.float32)
        return (lambda s: np.c_[s, np.ones(len(s), dtype=np.float32)] @ coef), latent
    raise ValueError(f"unknown condition {condition!r}; choose from {', '.join(CONDITIONS)}")


def states_of(theta: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Pendulum observations (cos theta, sin theta, theta-dot) of angles and angular velocities."""
    return np.stack([np.cos(theta), np.sin(theta), speed], axis=-1).astype(np.float32)


def upright_resolution(embed: Embed, points: int = 4000, eps: float = 1e-3) -> float:
    """How finely ``embed`` resolves states near upright, relative to the whole state space.

    At each state, the smallest singular value of the Jacobian of ``embed`` with respect to (theta,
    theta-dot) (finite differences) is the least distance in the embedding per unit of state change. The
    figure is its median over upright states (|theta| < 0.3, |theta-dot| < 1, where a swing-up must balance)
    over its median over states drawn uniformly from the whole space: below 1, the map squeezes the states
    the balance needs to tell apart.
    """
    rng = np.random.default_rng(0)
    theta, speed = rng.uniform(-np.pi, np.pi, points), rng.uniform(-8, 8, points)
    theta[: points // 2] *= 0.3 / np.pi  # half the points upright
    speed[: points // 2] /= 8
    base = embed(states_of(theta, speed))
    jac = np.stack([(embed(states_of(theta + eps, speed)) - base) / eps,
                    (embed(states_of(theta, speed + eps)) - base) / eps], axis=-1)  # (points, dim, 2)
    smallest = np.linalg.svd(jac, compute_uv=False)[:, -1]
    return float(np.median(smallest[: points // 2]) / np.median(smallest[points // 2:]))


def train_and_score(condition: str, seed: int, steps: int, episodes: int = 10) -> tuple[float, float]:
    """Mean return of ``episodes`` deterministic episodes after ``steps`` of PPO, and the CPU seconds."""
    torch.set_num_threads(1)
    started = time.process_time()
    embed, dim = embedding(condition, seed)
    exp = resolve(method="none", agent="ppo", family="pendulum", preset="cpu", seed=seed)

    def wrap(env: gym.Env) -> gym.Env:
        return Embedded(env, embed, dim)

    model = raw_sb3_model(exp, "Pendulum-v1", seed, wrapper_class=wrap)
    model.learn(steps)
    eval_env = make_vec_env("Pendulum-v1", n_envs=1, seed=seed + 10_000, wrapper_class=wrap)
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=episodes, deterministic=True)
    return float(mean), time.process_time() - started


def geometry_table(seeds: list[int], conditions: list[str]) -> str:
    """Markdown: ``upright_resolution`` of every condition's embedding for every seed."""
    rows = ["| observation | upright resolution, per seed | mean |", "|---|---|---|"]
    for condition in conditions:
        values = [upright_resolution(embedding(condition, seed)[0]) for seed in seeds]
        rows.append(f"| {condition} | {' / '.join(f'{v:.2f}' for v in values)} | {np.mean(values):.2f} |")
    return "\n".join(rows) + "\n"


def load_runs(path: str | None) -> dict[tuple[str, int, int], float]:
    """(condition, seed, steps) -> return of the runs ``path`` records (none if it does not exist yet)."""
    if not path or not Path(path).exists():
        return {}
    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return {(r["condition"], r["seed"], r["steps"]): r["return"] for r in rows}


def run_grid(train: Callable[[str, int, int], tuple[float, float]], conditions: list[str], seeds: list[int],
             steps: int, runs: str | None) -> dict[str, list[float]]:
    """Return per condition over ``seeds``: from ``runs`` where recorded, else ``train(condition, seed, steps)``
    (its return and CPU seconds), appended to ``runs`` as it finishes so a killed grid resumes."""
    done = load_runs(runs)
    returns: dict[str, list[float]] = {c: [] for c in conditions}
    for seed in seeds:
        for condition in conditions:
            key = (condition, seed, steps)
            if key not in done:
                ret, cpu = train(condition, seed, steps)
                done[key] = ret
                print(f"[probe] seed {seed} {condition}: return {ret:.1f} ({cpu / 60:.1f} CPU-min)", flush=True)
                if runs:
                    with open(runs, "a") as f:
                        f.write(json.dumps({"condition": condition, "seed": seed, "steps": steps,
                                            "return": ret, "cpu_s": round(cpu, 1)}) + "\n")
            returns[condition].append(done[key])
    return returns


def returns_table(caption: str, returns: dict[str, list[float]]) -> str:
    """Markdown: ``caption``, then each condition's return, mean ± std, per seed, Welch p against ``state``."""
    base = returns.get("state")
    lines = [caption, "", "| observation | return, mean ± std | per seed | Welch p against `state` |",
             "|---|---|---|---|"]
    for condition, values in returns.items():
        p_value = "" if base is None or condition == "state" or len(values) < 2 or len(base) < 2 else \
            f"{stats.ttest_ind(values, base, equal_var=False).pvalue:.2g}"
        lines.append(f"| {condition} | {np.mean(values):.0f} ± {np.std(values, ddof=1) if len(values) > 1 else 0:.0f} "
                     f"| {' / '.join(f'{v:.0f}' for v in values)} | {p_value} |")
    return "\n".join(lines) + "\n"


def publish(text: str, out: str | None) -> None:
    """Print ``text``, and write it to ``out`` if given."""
    print(text)
    if out:
        Path(out).write_text(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=100_000, help="PPO transitions per run (default: 100000)")
    p.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=CONDITIONS)
    p.add_argument("--geometry", action="store_true",
                   help="print each embedding's upright resolution instead of training (no PPO; one ARM fit a seed)")
    p.add_argument("--runs", help="JSON-lines file of finished runs: read to skip them, appended to")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    if args.geometry:
        print(geometry_table(args.seeds, [c for c in args.conditions if c != "state"]))
        return 0
    returns = run_grid(train_and_score, args.conditions, args.seeds, args.steps, args.runs)
    seeds = " ".join(map(str, args.seeds))
    text = returns_table(f"PPO on Pendulum-v1 under {len(returns)} observations of its state, {args.steps} "
                         f"transitions, seeds {seeds} (`python benchmarks/ppo_input_probe.py --seeds {seeds} "
                         f"--steps {args.steps}`); mean return of 10 deterministic episodes.", returns)
    publish(text, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
