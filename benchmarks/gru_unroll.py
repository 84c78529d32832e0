"""Forward and backward of a one-layer GRU: autograd through ``nn.GRU`` against ``metazoo.gru.unroll``.

    python benchmarks/gru_unroll.py --out benchmarks/measurements/gru-unroll.md

For each shape (batch x steps x inputs x hidden), one process alternates the two sides, ``--rounds``
times, each round timing ``--repeats`` forward-and-backward passes of a loss over every hidden state,
from a stored (non-zero) state as ``RecurrentFeatures`` unrolls. Reports the median CPU and wall
milliseconds per pass of each side and the median ratio nn.GRU / unroll (above 1: the hand-written
backward is faster). The shapes are those of the zoo's unrolls: RMF-RL's and RNN-HN's cpu preset (32
chunks x 8 steps, 32 units), 64-step chunks, the paper preset's (64 + 8 steps, 128 units) and VariBAD's
VAE (5 trials x 400 steps, 128 units).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from collections.abc import Callable

import torch
from torch import nn

from metazoo.gru import unroll

SHAPES = [(32, 8, 32, 32), (4, 64, 32, 32), (4, 72, 64, 128), (5, 400, 64, 128)]


def passes(batch: int, steps: int, inputs: int, hidden: int) -> dict[str, Callable[[], None]]:
    """One forward-and-backward pass of each side on the same GRU and data."""
    torch.manual_seed(0)
    gru = nn.GRU(inputs, hidden, batch_first=True)
    x = torch.randn(batch, steps, inputs, requires_grad=True)
    h0 = torch.randn(batch, hidden)

    def autograd() -> None:
        out, _ = gru(x, h0[None])
        out.sum().backward()

    def by_hand() -> None:
        unroll(gru, x, h0).sum().backward()

    return {"nn.GRU": autograd, "unroll": by_hand}


def timed(f: Callable[[], None], repeats: int) -> tuple[float, float]:
    """CPU and wall milliseconds per call of ``f``."""
    cpu, wall = time.process_time(), time.perf_counter()
    for _ in range(repeats):
        f()
    return (time.process_time() - cpu) / repeats * 1e3, (time.perf_counter() - wall) / repeats * 1e3


def measure(shape: tuple[int, int, int, int], rounds: int, repeats: int) -> dict[str, float]:
    sides = passes(*shape)
    for f in sides.values():
        f()  # warm-up
    cpu: dict[str, list[float]] = {name: [] for name in sides}
    wall: dict[str, list[float]] = {name: [] for name in sides}
    for r in range(rounds):
        for name in (list(sides) if r % 2 == 0 else list(reversed(sides))):
            c, w = timed(sides[name], repeats)
            cpu[name].append(c)
            wall[name].append(w)
    ratio_cpu = statistics.median(a / b for a, b in zip(cpu["nn.GRU"], cpu["unroll"], strict=True))
    ratio_wall = statistics.median(a / b for a, b in zip(wall["nn.GRU"], wall["unroll"], strict=True))
    return {"nn_cpu": statistics.median(cpu["nn.GRU"]), "unroll_cpu": statistics.median(cpu["unroll"]),
            "ratio_cpu": ratio_cpu, "ratio_wall": ratio_wall}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5, help="alternating rounds per shape (default: 5)")
    p.add_argument("--repeats", type=int, default=10, help="passes per side and round (default: 10)")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    lines = [f"GRU forward + backward, {args.rounds} alternating rounds of {args.repeats} passes "
             f"(`python benchmarks/gru_unroll.py --rounds {args.rounds} --repeats {args.repeats}`); "
             f"{platform.machine()}, torch threads {torch.get_num_threads()}, torch {torch.__version__}.", "",
             "| batch x steps x inputs x hidden | nn.GRU ms (CPU) | unroll ms (CPU) | nn.GRU / unroll, CPU | "
             "nn.GRU / unroll, wall |", "|---|---|---|---|---|"]
    for shape in SHAPES:
        m = measure(shape, args.rounds, args.repeats)
        lines.append(f"| {' x '.join(map(str, shape))} | {m['nn_cpu']:.2f} | {m['unroll_cpu']:.2f} | "
                     f"{m['ratio_cpu']:.2f} | {m['ratio_wall']:.2f} |")
        print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
