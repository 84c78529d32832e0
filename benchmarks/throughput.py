"""Training throughput of every registered method x agent through metazoo against raw SB3, alternating.

    python benchmarks/throughput.py --family pendulum --chunk-steps 1024 --chunks 5 --out throughput.md

For each method x agent, one process holds two learners side by side: raw SB3 on a plain gymnasium env
(``Pendulum-v1``) with the same algorithm, settings and network as metazoo's agent, and metazoo's
pipeline (the Trainer's multi-task env, the method's observation wrapper, its callbacks and the
agent's ``learn``). After a warm-up that is not measured (so SAC is past ``learning_starts`` and its
updates run on both sides), they learn ``--chunk-steps`` env steps in turn, ``--chunks`` times each,
the side that goes first swapping every round (``--versus`` adds a second metazoo learner with other
settings as a third side of the same rounds, the order rotating). Each round gives a ratio of steps per
CPU-second and of steps per wall-second, metazoo over raw; the table reports the medians, so load from
other processes on a shared machine hits both sides alike. Both rates include the learner's gradient
updates and, on metazoo's side, the method's own updates (VariBAD's VAE, ...). Methods with an offline model (``fit``,
as EMERALD's ARM) also get their training throughput: transitions x epochs per second of ``fit`` on
``--offline-steps`` random-policy transitions. A method that fails is a row with the error; the script
goes on with the next one.
"""

from __future__ import annotations

import argparse
import inspect
import os
import platform
import statistics
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import torch

from metazoo import plugins
from metazoo.apps.bench import overrides_for
from metazoo.datasets import collect_random
from metazoo.experiment import choose_action_kind, resolve
from metazoo.progress import Progress
from metazoo.rundir import versions
from metazoo.train import Trainer

T = TypeVar("T")

#: The plain gymnasium env each family is compared with.
RAW_ENVS = {"pendulum": "Pendulum-v1", "cartpole": "CartPole-v1",
            "halfcheetah-volume": "HalfCheetah-v5", "halfcheetah-direction": "HalfCheetah-v5"}


def raw_sb3_model(exp: Any, env_id: str, seed: int, wrapper_class: Callable[..., Any] | None = None) -> Any:
    """The SB3 algorithm behind ``exp``'s agent, with its settings, on a plain gymnasium env (each sub-env
    wrapped by ``wrapper_class`` if given)."""
    from metazoo_agents.agent import ACTIVATIONS, COMMON_FIELDS, SB3Agent
    from stable_baselines3.common.env_util import make_vec_env

    if not issubclass(exp.agent_cls, SB3Agent):
        raise TypeError(f"agent {exp.agent_cls.name!r} is not an SB3 agent")
    cfg = exp.agent
    venv = make_vec_env(env_id, n_envs=int(cfg.n_envs), seed=seed, wrapper_class=wrapper_class)
    settings = {k: v for k, v in cfg.model_dump().items() if k not in COMMON_FIELDS}
    return exp.agent_cls.algorithm(
        "MlpPolicy", venv, seed=seed, device="cpu", verbose=0,
        policy_kwargs={"net_arch": list(cfg.net_arch), "activation_fn": ACTIVATIONS[cfg.activation]}, **settings,
    )


def timed_chunk(learn: Callable[[int], None], count: Callable[[], int], steps: int) -> tuple[int, float, float]:
    """Env steps done by ``learn(steps)``, with the CPU seconds and wall seconds they took."""
    before, cpu, wall = count(), time.process_time(), time.perf_counter()
    learn(steps)
    return count() - before, time.process_time() - cpu, time.perf_counter() - wall


def rotate(sides: dict[str, Callable[[], T]], rounds: int) -> dict[str, list[T]]:
    """What each side returns, per round, calling the sides in turn with the one that goes first rotating every
    round (for comparisons of more than two sides in one process)."""
    names = list(sides)
    out: dict[str, list[T]] = {name: [] for name in names}
    for r in range(rounds):
        for name in names[r % len(names):] + names[: r % len(names)]:
            out[name].append(sides[name]())
    return out


def alternate(sides: dict[str, tuple[Callable[[int], None], Callable[[], int]]], chunk_steps: int, chunks: int,
              warmup: int) -> dict[str, dict[str, float]]:
    """Per side: its median steps per CPU-second (``rate``), and the medians over the rounds of its ratios of steps
    per CPU-second and per wall-second to the side named "raw" (``ratio_cpu``, ``ratio_wall``) and to the first
    side (``first_cpu``). The sides learn ``chunk_steps`` in turn, the one that goes first rotating every round."""
    for learn, _ in sides.values():
        learn(warmup)
    rounds = rotate({name: (lambda side=side: timed_chunk(*side, chunk_steps)) for name, side in sides.items()},
                    chunks)
    per_cpu = {name: [n / max(cpu, 1e-9) for n, cpu, _ in got] for name, got in rounds.items()}
    per_wall = {name: [n / max(wall, 1e-9) for n, _, wall in got] for name, got in rounds.items()}
    first = next(iter(sides))

    def ratio(rates: dict[str, list[float]], name: str, base: str) -> float:
        return statistics.median(a / b for a, b in zip(rates[name], rates[base], strict=True))

    return {name: {"rate": statistics.median(per_cpu[name]), "ratio_cpu": ratio(per_cpu, name, "raw"),
                   "ratio_wall": ratio(per_wall, name, "raw"), "first_cpu": ratio(per_cpu, name, first)}
            for name in sides}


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


def measure(method: str, agent: str, family: str, chunk_steps: int, chunks: int, offline_steps: int,
            overrides: list[str], versus: list[str] = ()) -> list[dict[str, Any]]:
    """One row: metazoo's and raw SB3's rates, alternated in this process, and ``method``'s offline phase; with
    ``versus``, a second row for a second metazoo learner with those overrides on top, in the same rounds."""
    if family not in RAW_ENVS:
        raise ValueError(f"no plain gymnasium env to compare {family!r} with; use one of {sorted(RAW_ENVS)}")
    extra, chosen = overrides_for(method, versus), overrides_for(method, overrides)
    learners = {"metazoo": (method, chosen)}
    if extra:
        learners["versus"] = (f"{method} [{' '.join(extra)}]", chosen + extra)
    exps = {name: resolve(method=method, agent=agent, family=family, preset="cpu",
                          overrides=["experiment.total_steps=100000000", *settings])
            for name, (_, settings) in learners.items()}
    with tempfile.TemporaryDirectory() as tmp:
        rows, sides = {}, {}
        for name, (label, _) in learners.items():
            rows[name] = {"method": label, "agent": agent}
            trainer = Trainer.start(exps[name], Path(tmp) / name, Progress(enabled=False))
            rows[name].update(offline_phase(trainer, offline_steps))
            trainer.agent = trainer._build_agent()
            sides[name] = (lambda n, a=trainer.agent, c=trainer.method.callbacks(): a.learn(n, c),
                           lambda a=trainer.agent: a.num_timesteps)
        exp = exps["metazoo"]  # raw SB3 takes the first learner's agent settings
        raw = raw_sb3_model(exp, RAW_ENVS[family], exp.settings.seed)
        sides["raw"] = (lambda n: raw.learn(n, reset_num_timesteps=False), lambda: raw.num_timesteps)
        measured = alternate(sides, chunk_steps, chunks, int(getattr(exp.agent, "learning_starts", 0)) + chunk_steps)
    for name, row in rows.items():
        row.update(metazoo=measured[name]["rate"], raw=measured["raw"]["rate"],
                   ratio_cpu=measured[name]["ratio_cpu"], ratio_wall=measured[name]["ratio_wall"])
    if "versus" in rows:
        rows["versus"]["status"] = f"ok; {measured['versus']['first_cpu']:.2f}x the row above, CPU"
    return list(rows.values())


def _num(value: float | None, digits: int = 0) -> str:
    return "" if value is None else f"{value:,.{digits}f}"


def markdown(rows: list[dict[str, Any]], header: str) -> str:
    lines = [header, "",
             "| method | agent | metazoo steps / CPU-s | raw SB3 steps / CPU-s | metazoo / raw, CPU | "
             "metazoo / raw, wall | "
             "offline transitions | offline phase s | ARM fit transitions x epochs / s | status |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    return "\n".join([*lines, *map(table_row, rows)]) + "\n"


def table_row(r: dict[str, Any]) -> str:
    """One row's line of the Markdown table."""
    return (f"| {r['method']} | {r['agent']} | {_num(r.get('metazoo'))} | {_num(r.get('raw'))} | "
            f"{_num(r.get('ratio_cpu'), 2)} | {_num(r.get('ratio_wall'), 2)} | "
            f"{_num(r.get('offline'))} | {_num(r.get('pretrain_s'), 1)} | {_num(r.get('fit_rate'))} | "
            f"{r.get('status', 'ok')} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", default="pendulum", help="task family (default: pendulum)")
    p.add_argument("--methods", help="comma-separated methods (default: every registered one)")
    p.add_argument("--agents", help="comma-separated agents (default: every registered one)")
    p.add_argument("--chunk-steps", type=int, default=1024,
                   help="env steps each side learns per round (default: 1024)")
    p.add_argument("--chunks", type=int, default=5, help="alternating rounds per row (default: 5)")
    p.add_argument("--offline-steps", type=int, default=2000,
                   help="random-policy transitions a method's fit is timed on (default: 2000)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="[METHOD:]SECTION.KEY=VALUE",
                   help="override a setting, in every method or only in METHOD's rows (repeatable)")
    p.add_argument("--versus", action="append", default=[], metavar="[METHOD:]SECTION.KEY=VALUE",
                   help="also time a second metazoo learner with this override on top, as a third side of the same "
                        "rounds: a second row, with its rate against the first (repeatable)")
    p.add_argument("--out", help="also write the Markdown table to this file")
    args = p.parse_args(argv)
    torch.set_num_threads(1)  # as metazoo's default experiment.torch_threads, on both sides
    reg = plugins.registry()
    methods = args.methods.split(",") if args.methods else reg.names("method")
    agents = args.agents.split(",") if args.agents else reg.names("agent")
    family_cls = reg.get("task_sampler", args.family)
    rows: list[dict[str, Any]] = []
    for method in methods:
        for agent in agents:
            try:
                choose_action_kind(family_cls, reg.get("agent", agent))
                measured = measure(method, agent, args.family, args.chunk_steps, args.chunks, args.offline_steps,
                                   args.overrides, args.versus)
            except Exception as exc:  # one method's failure is a row, not the end of the run
                traceback.print_exc(file=sys.stderr)
                measured = [{"method": method, "agent": agent, "status":
                             f"failed: {type(exc).__name__}: {str(exc).splitlines()[0][:100] if str(exc) else ''}"}]
            rows.extend(measured)
            # The rows' own table lines at once, so that a grid stopped half-way keeps what it measured.
            for row in measured:
                print(f"[throughput] {table_row(row)}", file=sys.stderr, flush=True)
    v = versions()
    header = (f"Throughput on {args.family}, {args.chunks} alternating rounds of {args.chunk_steps} env steps "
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
