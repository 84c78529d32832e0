"""What EMERALD's task encoder costs per acting step: the LSTM over the whole window against two streams.

    python benchmarks/lstm_acting.py --out benchmarks/measurements/lstm-acting.md

At every step ``ARMObservation`` runs phi's ``nn.LSTM`` over each env's window of up to H rows (H = 100 at
EMERALD's Pendulum cpu preset). Once the window is full it slides, so no single recurrent state can be
continued; but H runs of the LSTM, one started at each row of the window, can: each new row advances every
run by one step, and the run started at the window's oldest row has read exactly the window. This script
plays one trial of 2H rows (the window growing, then sliding) for 1 and 4 envs and times, per step:

- ``window``: the code's path, ``nn.LSTM`` over the window (its CPU kernel is oneDNN's);
- ``stream, nn.LSTM``: the H runs advanced by one ``nn.LSTM`` call over a one-row sequence;
- ``stream, lstm_cell``: the H runs advanced by ``torch.lstm_cell`` (ATen's own kernel).

Each side's output after every step is compared with the window's (max absolute difference, and whether
every one is bit-equal); the sides alternate in one process, the order rotating every round, and the
medians of ``--rounds`` rounds are reported in CPU microseconds per env step of the vector env.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ppo_input_probe import publish  # noqa: E402 - the sibling scripts' helpers
from throughput import rotate  # noqa: E402

#: EMERALD's phi at the Pendulum cpu preset: [s, a, r, s'] rows of 8 numbers, 32 units, H = 100.
INPUT, HIDDEN, LENGTH = 8, 32, 100

Side = Callable[[torch.Tensor], list[torch.Tensor]]


def window_side(lstm: nn.LSTM, length: int) -> Side:
    """The code's path: the LSTM over the last ``length`` rows at every step, its last output."""

    def play(rows: torch.Tensor) -> list[torch.Tensor]:
        outs = []
        for t in range(rows.shape[1]):
            out, _ = lstm(rows[:, max(0, t + 1 - length):t + 1])
            outs.append(out[:, -1])
        return outs

    return play


def stream_side(lstm: nn.LSTM, length: int, *, cell: bool) -> Side:
    """H runs per env in a ring, each advanced by one step per row; the oldest live run gives the output."""
    params = (lstm.weight_ih_l0, lstm.weight_hh_l0, lstm.bias_ih_l0, lstm.bias_hh_l0)

    def play(rows: torch.Tensor) -> list[torch.Tensor]:
        n, steps, width = rows.shape
        h = torch.zeros(n, length, lstm.hidden_size)
        c = torch.zeros_like(h)
        envs, outs = torch.arange(n), []
        for t in range(steps):
            slot, live = t % length, min(t + 1, length)
            h[:, slot] = 0.0
            c[:, slot] = 0.0
            upto = length if t + 1 >= length else live
            x = rows[:, t, None].expand(n, upto, width).reshape(n * upto, width)
            hx, cx = h[:, :upto].reshape(n * upto, -1), c[:, :upto].reshape(n * upto, -1)
            if cell:
                hy, cy = torch.lstm_cell(x, (hx, cx), *params)
            else:
                _, (hy, cy) = lstm(x[:, None], (hx[None], cx[None]))
            h[:, :upto] = hy.reshape(n, upto, -1)
            c[:, :upto] = cy.reshape(n, upto, -1)
            outs.append(h[envs, (t + 1 - live) % length].clone())
        return outs

    return play


def timed(play: Side, rows: torch.Tensor) -> Callable[[], float]:
    """A round of ``play``: CPU microseconds per step of one trial."""

    def run() -> float:
        cpu = time.process_time()
        play(rows)
        return (time.process_time() - cpu) / rows.shape[1] * 1e6

    return run


def measure(n_envs: int, rounds: int) -> list[tuple[str, float, float, bool]]:
    """(side, median µs per step, max |difference| from the window path, bit-equal) for ``n_envs`` envs."""
    torch.manual_seed(0)
    lstm = nn.LSTM(INPUT, HIDDEN, batch_first=True)
    rows = torch.randn(n_envs, 2 * LENGTH, INPUT)
    sides = {"window": window_side(lstm, LENGTH), "stream, nn.LSTM": stream_side(lstm, LENGTH, cell=False),
             "stream, lstm_cell": stream_side(lstm, LENGTH, cell=True)}
    with torch.no_grad():
        outputs = {name: play(rows) for name, play in sides.items()}  # also the warm-up
        times = rotate({name: timed(play, rows) for name, play in sides.items()}, rounds)
    table = []
    for name, outs in outputs.items():
        pairs = list(zip(outs, outputs["window"], strict=True))
        diff = max(float((a - b).abs().max()) for a, b in pairs)
        table.append((name, statistics.median(times[name]), diff, all(torch.equal(a, b) for a, b in pairs)))
    return table


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=7, help="alternating rounds (default: 7)")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    lines = [f"EMERALD's phi per acting step over a {2 * LENGTH}-step trial (H = {LENGTH}, {INPUT} inputs, "
             f"{HIDDEN} units), {args.rounds} alternating rounds (`python benchmarks/lstm_acting.py --rounds "
             f"{args.rounds}`); {platform.machine()}, torch threads 1, torch {torch.__version__}.", "",
             "| envs | side | CPU µs per step | / window | max abs difference | bit-equal |",
             "|---|---|---|---|---|---|"]
    for n_envs in (1, 4):
        table = measure(n_envs, args.rounds)
        base = table[0][1]
        lines += [f"| {n_envs} | {name} | {us:.0f} | {us / base:.2f} | {diff:.1e} | {'yes' if equal else 'no'} |"
                  for name, us, diff, equal in table]
    publish("\n".join(lines) + "\n", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
