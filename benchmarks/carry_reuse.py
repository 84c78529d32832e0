"""What reusing the forward pass's GRU step in ``carry`` saves RMF-RL and RNN-HN, alternating in one process.

    python benchmarks/carry_reuse.py --methods rmf,rnn-hn --agents ppo,sac --out carry-reuse.md

While acting, a carrying policy asks its ``RecurrentFeatures`` for each step's h_t twice: in the forward
pass that picks the action (PPO: and the value), then in ``carry``, which writes h_t into the next
observation. ``RecurrentFeatures.step`` returns the first result to the second request when it is exact
(the same observations and weights). Per method x agent this script holds three learners in one process:
``reuse`` (the code as it is), ``recompute`` (the same learner whose ``carry`` first drops the kept step,
so every request computes, as the code did before) and raw SB3 (``benchmarks/throughput.py``'s), and lets
them learn ``--chunk-steps`` env steps in turn, the one that goes first rotating every round. It reports
each metazoo side's median ratio of steps per CPU-second to raw SB3, and reuse over recompute.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ppo_input_probe import publish  # noqa: E402 - the sibling scripts' helpers
from throughput import RAW_ENVS, alternate, offline_phase, raw_sb3_model  # noqa: E402

from metazoo.experiment import resolve  # noqa: E402
from metazoo.progress import Progress  # noqa: E402
from metazoo.train import Trainer  # noqa: E402


def recompute_always(policy: Any) -> None:
    """Make ``policy.carry`` drop every kept acting step first: each request for h_t computes it."""
    carry = policy.carry

    def recomputing(observations: Any) -> Any:
        for extractor in policy.carry_extractors():
            extractor.forget()
        return carry(observations)

    policy.carry = recomputing


def measure(method: str, agent: str, chunk_steps: int, chunks: int, overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """The three sides' rates and ratios for ``method`` x ``agent`` on Pendulum at the cpu preset."""
    exp = resolve(method=method, agent=agent, family="pendulum", preset="cpu",
                  overrides=["experiment.total_steps=100000000", *overrides])
    with tempfile.TemporaryDirectory() as tmp:
        sides = {}
        for name in ("reuse", "recompute"):
            trainer = Trainer.start(exp, Path(tmp) / name, Progress(enabled=False))
            offline_phase(trainer, 0)
            trainer.agent = trainer._build_agent()
            if not hasattr(trainer.agent.model.policy, "carry_extractors"):
                raise SystemExit(f"{method} with {agent} carries no recurrent state; pass rmf or rnn-hn")
            if name == "recompute":
                recompute_always(trainer.agent.model.policy)
            sides[name] = (lambda n, a=trainer.agent, c=trainer.method.callbacks(): a.learn(n, c),
                           lambda a=trainer.agent: a.num_timesteps)
        raw = raw_sb3_model(exp, RAW_ENVS["pendulum"], exp.settings.seed)
        sides["raw"] = (lambda n: raw.learn(n, reset_num_timesteps=False), lambda: raw.num_timesteps)
        got = alternate(sides, chunk_steps, chunks, int(getattr(exp.agent, "learning_starts", 0)) + chunk_steps)
    return {"method": method, "agent": agent, **{f"{k}_{v}": got[k][v] for k in got for v in ("rate", "ratio_cpu")},
            "reuse_over_recompute": 1.0 / got["recompute"]["first_cpu"],  # per round: recompute / reuse
            "ratio_wall_reuse": got["reuse"]["ratio_wall"], "ratio_wall_recompute": got["recompute"]["ratio_wall"]}


def markdown(rows: list[dict[str, Any]], command: str) -> str:
    lines = [f"`{command}` ({platform.machine()}, torch {torch.__version__}, torch threads 1); medians over the "
             "rounds of each side's steps per CPU-second over raw SB3's.", "",
             "| method | agent | reuse steps / CPU-s | recompute steps / CPU-s | raw SB3 steps / CPU-s | "
             "reuse / raw, CPU | recompute / raw, CPU | reuse / recompute | reuse / raw, wall | "
             "recompute / raw, wall |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['method']} | {r['agent']} | {r['reuse_rate']:,.0f} | {r['recompute_rate']:,.0f} | "
                     f"{r['raw_rate']:,.0f} | {r['reuse_ratio_cpu']:.2f} | {r['recompute_ratio_cpu']:.2f} | "
                     f"{r['reuse_over_recompute']:.2f} | {r['ratio_wall_reuse']:.2f} | "
                     f"{r['ratio_wall_recompute']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--methods", default="rmf,rnn-hn", help="comma-separated carrying methods (default: rmf,rnn-hn)")
    p.add_argument("--agents", default="ppo,sac", help="comma-separated agents (default: ppo,sac)")
    p.add_argument("--chunk-steps", type=int, help="env steps per side and round (default: 4096 PPO, 512 SAC)")
    p.add_argument("--chunks", type=int, default=6, help="alternating rounds per row (default: 6)")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    for method in args.methods.split(","):
        for agent in args.agents.split(","):
            steps = args.chunk_steps or (4096 if agent == "ppo" else 512)
            rows.append(measure(method, agent, steps, args.chunks))
            print(f"[carry_reuse] {method}-{agent}: reuse / recompute {rows[-1]['reuse_over_recompute']:.2f}",
                  flush=True)
    publish(markdown(rows, "python benchmarks/carry_reuse.py " + " ".join(argv if argv is not None else sys.argv[1:])),
            args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
