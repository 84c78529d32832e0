"""Training throughput of every registered method x agent through metazoo, against raw SB3, in one run.

    python benchmarks/throughput.py --family pendulum --steps 4096 --out throughput.md

For each agent, raw SB3 learns on a plain gymnasium env (``Pendulum-v1``) with the same algorithm,
settings and network as metazoo's agent. For each method x agent, metazoo's pipeline (the Trainer's
multi-task env, the method's observation wrapper, its callbacks and the agent's ``learn``) learns for
the same number of env steps. Both rates include the gradient updates of the learner, so the ratio
is what the method's pipeline costs on top of SB3. Methods with an offline model (``fit``, as
EMERALD's ARM) also get their training throughput: transitions x epochs per second of ``fit`` on
``--offline-steps`` random-policy transitions. A method that fails is a row with the error; the
script goes on with the next one.
"""

from __future__ import annotations

import argparse
import inspect
import os
import platform
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import torch

from metazoo import plugins
from metazoo.bench import overrides_for
from metazoo.datasets import collect_random
from metazoo.experiment import choose_action_kind, resolve
from metazoo.progress import Progress
from metazoo.rundir import versions
from metazoo.train import Trainer

#: The plain gymnasium env each family is compared with.
RAW_ENVS = {"pendulum": "Pendulum-v1", "cartpole": "CartPole-v1"}


def raw_sb3_rate(exp: Any, env_id: str, steps: int, seed: int) -> float:
    """Env steps per second of the SB3 algorithm behind ``exp``'s agent on a plain gymnasium env."""
    from metazoo_agents.agent import ACTIVATIONS, COMMON_FIELDS, SB3Agent
    from stable_baselines3.common.env_util import make_vec_env

    if not issubclass(exp.agent_cls, SB3Agent):
        raise TypeError(f"agent {exp.agent_cls.name!r} is not an SB3 agent")
    cfg = exp.agent
    venv = make_vec_env(env_id, n_envs=int(cfg.n_envs), seed=seed)
    settings = {k: v for k, v in cfg.model_dump().items() if k not in COMMON_FIELDS}
    model = exp.agent_cls.algorithm(
        "MlpPolicy", venv, seed=seed, device="cpu", verbose=0,
        policy_kwargs={"net_arch": list(cfg.net_arch), "activation_fn": ACTIVATIONS[cfg.activation]}, **settings,
    )
    started = time.perf_counter()
    model.learn(steps)
    return model.num_timesteps / (time.perf_counter() - started)


def offline_phase(trainer: Trainer, offline_steps: int) -> dict[str, Any]:
    """Collect and fit the method's offline model; its ARM throughput where it has ``fit``."""
    method = trainer.method
    seed = trainer.exp.settings.seed
    fit = getattr(method, "fit", None)
    started = time.perf_counter()
    if not callable(fit) or len(inspect.signature(fit).parameters) != 1:  # no fit(data): the whole pretraining
        trainer.pretrain()
        return {"offline": trainer.offline_steps, "pretrain_s": time.perf_counter() - started}
    pool = [t for d in trainer.sets["train"] for t in d.tasks]
    tasks = pool[: int(getattr(method.config, "offline_tasks", 0)) or len(pool)]  # 0 means every task
    data = collect_random(trainer.sampler, tasks, offline_steps, trainer.spec, seed=seed)
    collected = time.perf_counter()
    history = fit(data)
    fit_s = time.perf_counter() - collected
    epochs = len(history) if isinstance(history, list) and history else 1
    trainer.offline_steps = data.size
    return {"offline": data.size, "pretrain_s": time.perf_counter() - started,
            "fit_rate": data.size * epochs / fit_s, "epochs": epochs}


def measure(method: str, agent: str, family: str, steps: int, offline_steps: int,
            overrides: list[str], raw_cache: dict[str, float]) -> dict[str, Any]:
    """One row: metazoo's rate, raw SB3's, and the offline phase of ``method`` with ``agent``."""
    row: dict[str, Any] = {"method": method, "agent": agent}
    exp = resolve(method=method, agent=agent, family=family, preset="cpu",
                  overrides=["experiment.total_steps=100000000", *overrides_for(method, overrides)])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer.start(exp, Path(tmp) / "run", Progress(enabled=False))
        row.update(offline_phase(trainer, offline_steps))
        trainer.agent = trainer._build_agent()
        started = time.perf_counter()
        trainer.agent.learn(steps, trainer.method.callbacks())
        row["metazoo"] = trainer.agent.num_timesteps / (time.perf_counter() - started)
    if agent not in raw_cache and family in RAW_ENVS:
        raw_cache[agent] = raw_sb3_rate(exp, RAW_ENVS[family], steps, exp.settings.seed)
    row["raw"] = raw_cache.get(agent)
    return row


def _num(value: float | None, digits: int = 0) -> str:
    return "" if value is None else f"{value:,.{digits}f}"


def markdown(rows: list[dict[str, Any]], header: str) -> str:
    lines = [header, "",
             "| method | agent | metazoo steps/s | raw SB3 steps/s | metazoo / raw | offline transitions | "
             "offline phase s | ARM fit transitions x epochs / s | status |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ratio = r["metazoo"] / r["raw"] if r.get("metazoo") and r.get("raw") else None
        lines.append(
            f"| {r['method']} | {r['agent']} | {_num(r.get('metazoo'))} | {_num(r.get('raw'))} | {_num(ratio, 2)} | "
            f"{_num(r.get('offline'))} | {_num(r.get('pretrain_s'), 1)} | {_num(r.get('fit_rate'))} | "
            f"{r.get('status', 'ok')} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", default="pendulum", help="task family (default: pendulum)")
    p.add_argument("--methods", help="comma-separated methods (default: every registered one)")
    p.add_argument("--agents", help="comma-separated agents (default: every registered one)")
    p.add_argument("--steps", type=int, default=4096, help="env steps learned per measurement (default: 4096)")
    p.add_argument("--offline-steps", type=int, default=2000,
                   help="random-policy transitions a method's fit is timed on (default: 2000)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="[METHOD:]SECTION.KEY=VALUE",
                   help="override a setting, in every method or only in METHOD's rows (repeatable)")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    reg = plugins.registry()
    methods = args.methods.split(",") if args.methods else reg.names("method")
    agents = args.agents.split(",") if args.agents else reg.names("agent")
    family_cls = reg.get("task_sampler", args.family)
    rows: list[dict[str, Any]] = []
    raw_cache: dict[str, float] = {}
    for method in methods:
        for agent in agents:
            try:
                choose_action_kind(family_cls, reg.get("agent", agent))
                row = measure(method, agent, args.family, args.steps, args.offline_steps, args.overrides, raw_cache)
            except Exception as exc:  # one method's failure is a row, not the end of the run
                traceback.print_exc(file=sys.stderr)
                row = {"method": method, "agent": agent,
                       "status": f"failed: {type(exc).__name__}: {str(exc).splitlines()[0][:100] if str(exc) else ''}"}
            rows.append(row)
            print(f"[throughput] {method} {agent}: {row.get('status', 'ok')}", file=sys.stderr, flush=True)
    v = versions()
    header = (f"Throughput on {args.family}, {args.steps} env steps per measurement "
              f"(`{' '.join(['python', 'benchmarks/throughput.py', *(argv or sys.argv[1:])])}`); "
              f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, torch threads "
              f"{torch.get_num_threads()}, torch {v.get('torch')}, SB3 {v.get('stable-baselines3')}.")
    text = markdown(rows, header)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
