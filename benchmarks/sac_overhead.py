"""metazoo's SAC with the EMERALD observation against raw SB3 SAC: env steps per second.

Both learn on Pendulum with the same SAC settings and the same [64, 64] networks for the same number
of steps; metazoo's side goes through its whole pipeline (multi-task env, per-env history, batched
LSTM task encoder and psi at every step, Monitor). The runs alternate, ``--repeats`` times, and the
median ratio is reported, so that load from other processes hits both sides alike. Learning starts
after 100 steps on both sides, so the rate is that of SAC training, not of random-action collection.

    python benchmarks/sac_overhead.py --steps 3000 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import torch
from stable_baselines3 import SAC

from metazoo.experiment import resolve
from metazoo.train import Trainer

SAC_SETTINGS = {"learning_rate": 3e-4, "buffer_size": 50_000, "batch_size": 256, "learning_starts": 100,
                "gamma": 0.99, "tau": 0.005, "train_freq": 1, "gradient_steps": 1}


def raw_sb3(steps: int, seed: int) -> float:
    env = gym.make("Pendulum-v1")
    model = SAC("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                policy_kwargs={"net_arch": [64, 64], "activation_fn": torch.nn.ReLU}, **SAC_SETTINGS)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def metazoo_emerald(steps: int, seed: int, tmp: str) -> float:
    exp = resolve(method="emerald", agent="sac", family="pendulum", seed=seed, overrides=[
        "method.offline_steps=500", "method.epochs=1", f"experiment.total_steps={steps + 500}",
        "experiment.eval_every=100000000", "experiment.checkpoint_every=100000000",
        *(f"agent.{k}={v}" for k, v in SAC_SETTINGS.items()), "agent.net_arch=[64, 64]",
    ])
    trainer = Trainer.start(exp, f"{tmp}/run-{seed}-{time.monotonic_ns()}")
    trainer.progress.enabled = False
    trainer.pretrain()
    trainer.agent = trainer._build_agent()
    start = time.perf_counter()
    trainer.agent.learn(steps)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tmp", default="/tmp/metazoo-sac-overhead")
    args = parser.parse_args()
    torch.set_num_threads(1)
    raw, ours = [], []
    for r in range(args.repeats):
        raw.append(raw_sb3(args.steps, r))
        ours.append(metazoo_emerald(args.steps, r, args.tmp))
        print(f"repeat {r}: raw SB3 {raw[-1]:.0f} steps/s, metazoo EMERALD {ours[-1]:.0f} steps/s", flush=True)
    ratios = [o / w for o, w in zip(ours, raw, strict=True)]
    print("| side | steps/s (median) |\n|---|---|")
    print(f"| raw SB3 SAC, Pendulum-v1 | {statistics.median(raw):.0f} |")
    print(f"| metazoo SAC + EMERALD observation (H=100) | {statistics.median(ours):.0f} |")
    print(f"\nmedian ratio metazoo / raw: {statistics.median(ratios):.3f} (per repeat: "
          + ", ".join(f"{x:.3f}" for x in ratios) + ")")


if __name__ == "__main__":
    main()
