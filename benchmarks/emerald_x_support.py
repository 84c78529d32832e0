"""Does EMERALD's x keep Pendulum's state where the policy goes, not only where the random ARM data lies?

    python benchmarks/emerald_x_support.py RUN [RUN ...]

For each EMERALD run on Pendulum (its latest checkpoint): fresh random-policy data from the training
tasks, as `metazoo_emerald.diagnose` draws it, and states drawn uniformly over Pendulum's whole state
space (theta in [-pi, pi], theta-dot in [-8, 8]), each paired with the z of a random data sample. It
prints the R^2 of (cos, sin, theta-dot) from an affine read-out of x fitted on the random data, scored on
that data, on the whole state space, and on its upright part (cos theta > 0.7, where the swing-up ends).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from metazoo_emerald.diagnose import fresh_data

from metazoo.progress import Progress
from metazoo.train import Trainer


def r2(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    return 1 - ((pred - target) ** 2).mean(0) / target.var(0)


def affine(x: np.ndarray) -> np.ndarray:
    return np.c_[x, np.ones(len(x))]


@torch.no_grad()
def probe(run: str, samples: int = 4000) -> str:
    trainer = Trainer.resume(run, Progress(enabled=False))
    trainer.load_latest()
    arm = trainer.method.arm
    data = fresh_data(trainer.sampler, trainer.sets["train"], trainer.spec, tasks=8, steps=samples, seed=0)
    batch = data.batch(np.arange(data.size), arm.config.history_length)
    z = arm.task_embedding(batch["window"], batch["mask"])
    x = arm.psi(batch["obs"], z).numpy()
    rng = np.random.default_rng(0)
    theta, speed = rng.uniform(-np.pi, np.pi, samples), rng.uniform(-8, 8, samples)
    states = np.c_[np.cos(theta), np.sin(theta), speed].astype(np.float32)
    x_states = arm.psi(torch.as_tensor(states), z[rng.integers(len(z), size=samples)]).numpy()
    readout = np.linalg.lstsq(affine(x), data.obs, rcond=None)[0]
    up = states[:, 0] > 0.7
    cells = [r2(affine(x) @ readout, data.obs), r2(affine(x_states) @ readout, states),
             r2(affine(x_states[up]) @ readout, states[up])]
    return f"{run}: " + " | ".join(f"{name} {' '.join(f'{v:.3f}' for v in c)}" for name, c in
                                  zip(("random data", "whole state space", "upright"), cells, strict=True))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="RUN", help="EMERALD run folders on Pendulum, with checkpoints")
    for path in parser.parse_args().runs:
        print(probe(path))
