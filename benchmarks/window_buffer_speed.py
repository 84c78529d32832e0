"""``WindowReplayBuffer`` sampling under this tree's code against another version of ``metazoo/sequences.py``.

    git show <commit>:metazoo/sequences.py > /tmp/old_sequences.py
    python benchmarks/window_buffer_speed.py /tmp/old_sequences.py --rounds 9 --chunk-steps 1024

Two measurements, each alternating the two codes in one process (the order rotating every round), so that
load from other processes hits both alike:

- the buffer alone: ``sample(256)`` of a buffer holding 30k Pendulum transitions with PEARL's cpu-preset
  windows (16 rows), with and without the shared rows, in ms per call;
- one SAC learner of ``--method`` (PEARL or Stacked, Pendulum, cpu preset) whose replay buffer samples with
  the other code's ``_get_samples`` and ``_attach`` in its rounds and with this tree's in its own, and raw
  SB3 beside it as in ``benchmarks/throughput.py``: steps per CPU-second and the medians of the per-round
  ratios. The two codes must sample the same batches (checked first).
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import tempfile
import time
import types
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import gymnasium as gym
import numpy as np
import torch

import metazoo.sequences as current
from metazoo.experiment import resolve
from metazoo.progress import Progress
from metazoo.train import Trainer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from throughput import offline_phase, raw_sb3_model, rotate, timed_chunk  # noqa: E402 - the sibling script's learners


def load_module(path: str) -> ModuleType:
    """The other version of ``metazoo/sequences.py``, imported under its own name beside this tree's."""
    spec = importlib.util.spec_from_file_location("other_sequences", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"error: cannot import {path!r}; pass the path of a sequences.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def filled_buffer(module: ModuleType, share_rows: bool, length: int = 16, steps: int = 30000) -> object:
    """A buffer of ``module``'s ``WindowReplayBuffer`` holding 200-step Pendulum-shaped episodes of random rows."""
    layout = module.WindowLayout(3, length, 8)  # Pendulum: s 3, a 1, r 1, s' 3
    buffer = module.WindowReplayBuffer(50000, layout.space(), gym.spaces.Box(-2, 2, (1,), np.float32), "cpu",
                                       n_envs=1, layout=layout, share_rows=share_rows)
    rng = np.random.default_rng(0)
    count = 0
    for t in range(steps):
        obs = rng.normal(size=(1, layout.size)).astype(np.float32)
        obs[:, -length:] = np.arange(length) < count
        after = obs.copy()
        after[:, -length:] = np.arange(length) < min(count + 1, length)
        done = np.array([t % 200 == 199])
        buffer.add(obs, after, rng.uniform(-1, 1, (1, 1)).astype(np.float32), rng.normal(size=1).astype(np.float32),
                   done, [{}])
        count = 0 if done[0] else min(count + 1, length)
    return buffer


def buffer_alone(other: ModuleType, rounds: int, calls: int = 2000, steps: int = 30000) -> None:
    for share_rows in (True, False):
        buffers = {"other": filled_buffer(other, share_rows, steps=steps),
                   "this": filled_buffer(current, share_rows, steps=steps)}
        np.random.seed(0)
        a = buffers["other"].sample(256)
        np.random.seed(0)
        b = buffers["this"].sample(256)
        if not (torch.equal(a.observations, b.observations) and torch.equal(a.next_observations, b.next_observations)):
            raise SystemExit("error: the two codes sample different batches")

        def timed(buffer: object) -> Callable[[], tuple[float, float]]:
            def run() -> tuple[float, float]:
                cpu, wall = time.process_time(), time.perf_counter()
                for _ in range(calls):
                    buffer.sample(256)
                return (time.process_time() - cpu) / calls * 1e3, (time.perf_counter() - wall) / calls * 1e3
            return run

        got = rotate({name: timed(buffer) for name, buffer in buffers.items()}, rounds)
        cpu = {name: statistics.median(c for c, _ in v) for name, v in got.items()}
        wall = {name: statistics.median(w for _, w in v) for name, v in got.items()}
        print(f"buffer alone, share_rows={share_rows}: sample(256) other {cpu['other']:.3f} ms CPU "
              f"({wall['other']:.3f} wall), this {cpu['this']:.3f} ms CPU ({wall['this']:.3f} wall); "
              f"this / other {cpu['this'] / cpu['other']:.2f} CPU, {wall['this'] / wall['other']:.2f} wall "
              f"(medians of {rounds} rounds of {calls} calls)", flush=True)


def learner(other: ModuleType, method: str, rounds: int, chunk_steps: int) -> None:
    exp = resolve(method=method, agent="sac", family="pendulum", preset="cpu",
                  overrides=["experiment.total_steps=100000000"])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer.start(exp, Path(tmp) / "run", Progress(enabled=False))
        offline_phase(trainer, 2000)
        trainer.agent = trainer._build_agent()
        ours, callbacks = trainer.agent, trainer.method.callbacks()
        raw = raw_sb3_model(exp, "Pendulum-v1", exp.settings.seed)
        warmup = int(exp.agent.learning_starts) + chunk_steps
        ours.learn(warmup, callbacks)
        raw.learn(warmup, reset_num_timesteps=False)
        buffer = ours.model.replay_buffer

        def sampling_with(code: str) -> Callable[[], tuple[float, float]]:
            def run() -> tuple[float, float]:
                for name in ("_get_samples", "_attach"):
                    buffer.__dict__.pop(name, None)  # this tree's methods
                    if code == "other":
                        setattr(buffer, name, types.MethodType(getattr(other.WindowReplayBuffer, name), buffer))
                n, cpu, wall = timed_chunk(lambda k: ours.learn(k, callbacks), lambda: ours.num_timesteps,
                                           chunk_steps)
                return n / cpu, n / wall
            return run

        def raw_round() -> tuple[float, float]:
            n, cpu, wall = timed_chunk(lambda k: raw.learn(k, reset_num_timesteps=False), lambda: raw.num_timesteps,
                                       chunk_steps)
            return n / cpu, n / wall

        got = rotate({"raw": raw_round, "other": sampling_with("other"), "this": sampling_with("this")}, rounds)
    print(f"{method}-sac learner, steps per CPU-second by round (raw / other / this): "
          + ", ".join(f"{r[0]:.0f} / {o[0]:.0f} / {t[0]:.0f}"
                      for r, o, t in zip(got["raw"], got["other"], got["this"], strict=True)), flush=True)
    for k, unit in ((0, "CPU"), (1, "wall")):
        def ratio(a: str, b: str, k: int = k) -> float:
            return statistics.median(x[k] / y[k] for x, y in zip(got[a], got[b], strict=True))
        rates = {name: statistics.median(x[k] for x in v) for name, v in got.items()}
        print(f"{method}-sac learner, {unit}: other / raw {ratio('other', 'raw'):.3f}, this / raw "
              f"{ratio('this', 'raw'):.3f}, this / other {ratio('this', 'other'):.3f}; steps per {unit}-second raw "
              f"{rates['raw']:.1f}, other {rates['other']:.1f}, this {rates['this']:.1f} (medians of {rounds} rounds "
              f"of {chunk_steps} steps)", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("other", help="path of the other version's metazoo/sequences.py")
    p.add_argument("--method", default="pearl", help="a method whose SAC agent uses WindowReplayBuffer")
    p.add_argument("--rounds", type=int, default=9, help="rounds per measurement (default: 9)")
    p.add_argument("--chunk-steps", type=int, default=1024, help="env steps per learner round (default: 1024)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    other = load_module(args.other)
    buffer_alone(other, args.rounds)
    learner(other, args.method, args.rounds, args.chunk_steps)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
