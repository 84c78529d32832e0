"""What a trained EMERALD ARM gives the policy: state information in x, task information in z.

    python -m metazoo_emerald.diagnose RUN [RUN ...] [--tasks 8] [--steps 4000] [--min-history 50] [--mlp]
    python -m metazoo_emerald.diagnose --fit [--family pendulum] [--preset cpu] [--seeds 0 1 2]
        [--set method.epochs=100 ...] [--agnostic] [--mlp]

For each run directory (its latest checkpoint), or with ``--fit`` for an ARM fitted here alone (the
method's own pretraining: random-policy data on the preset's offline tasks, then the ARM fit; no
policy), on fresh random-policy data from the training tasks, every sample paired with its own
trailing window as at policy time (Algorithm 3):

- ``R2(s | x)``: the share of each state coordinate a linear read-out of x recovers (1: nothing lost);
  with ``--mlp``, also what a small MLP read-out recovers on the data it was not fitted on (alternate
  100-step stretches of each episode; the policy is an MLP: a coordinate that only this read-out
  recovers is still in x; one that neither recovers is not);
- ``x spread``: the mean squared distance between the x of two random samples (the regulariser's
  exp(-C_d d^2) reads this d^2; a spread far below the state's says x has collapsed);
- ``x context noise``: how much of that spread a change of context alone makes, the mean squared
  distance between the x of one sample under its own window and under a window from another time of
  the same task, over the x spread. The policy sees this as noise in its observation (0 with z = 0);
- ``z task SNR``: the spread of the per-task means of z over the mean within-task spread of z
  (histories of at least ``--min-history`` steps). Above 1, z says more about the task than about where
  in the episode it was computed;
- the shortcut test: the ARM's transition and reward losses when the window is the sample's own;
  when only its last row is swapped with another sample's of the same task; when the window comes
  from another time of the same task; and when it comes from another task. A task-level z ignores the
  first two changes and suffers from the last; a z that copies the previous step (s_t, r_{t-1})
  suffers from the first;
- ``task probe``: how well z predicts each numeric task parameter (e.g. Pendulum's mass and length),
  an affine and a quadratic read-out of z fitted on all tasks but one and scored on the one left out;
- ``linear task signal``: what the data offers z at all, the mean squared residual of the
  standardised next state from a pooled affine model of (s, a) against per-task affine models (the
  smaller the gap, the less knowing the task can lower the transition loss).

Then one verdict line. ``--fit`` also prints the ARM's CPU time and updates, and with ``--agnostic``
the held-out model loss of a task-agnostic ARM (z = 0) fitted the same way: the loss z saves.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch

from metazoo.datasets import TransitionDataset, collect_random
from metazoo.envs import spec_of
from metazoo.errors import MetazooError, RunDirError
from metazoo.experiment import resolve
from metazoo.interfaces import ARM, EnvSpec, PretrainContext, TaskDistribution, TaskSampler
from metazoo.train import seed_everything
from metazoo_emerald.method import Emerald
from metazoo_emerald.networks import EmeraldARM

CONTEXTS = ("own", "last row shuffled", "same task, other time", "other task")


def state_r2(x: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """R^2 of each column of ``obs`` from an affine read-out of ``x``."""
    design = np.c_[x, np.ones(len(x))]
    coef, *_ = np.linalg.lstsq(design, obs, rcond=None)
    residual = ((design @ coef - obs) ** 2).sum(0)
    return 1 - residual / np.maximum(((obs - obs.mean(0)) ** 2).sum(0), 1e-12)


class MLPReadout:
    """A two-layer ReLU MLP read-out of the state from x, fitted by Adam (inputs and targets standardised
    on the rows it is fitted on)."""

    def __init__(self, x: np.ndarray, obs: np.ndarray, *, seed: int, steps: int = 2000, hidden: int = 128) -> None:
        self.x_mean, self.x_std = x.mean(0), x.std(0) + 1e-8
        self.s_mean, self.s_std = obs.mean(0), obs.std(0) + 1e-8
        inputs = torch.as_tensor((x - self.x_mean) / self.x_std, dtype=torch.float32)
        targets = torch.as_tensor((obs - self.s_mean) / self.s_std, dtype=torch.float32)
        generator = torch.Generator().manual_seed(seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.net = torch.nn.Sequential(
                torch.nn.Linear(x.shape[1], hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden),
                torch.nn.ReLU(), torch.nn.Linear(hidden, obs.shape[1]))
        optimiser = torch.optim.Adam(self.net.parameters(), lr=1e-3)
        with torch.enable_grad():  # diagnose_arm runs under no_grad
            for _ in range(steps):
                batch = torch.randint(len(inputs), (min(256, len(inputs)),), generator=generator)
                loss = (self.net(inputs[batch]) - targets[batch]).pow(2).mean()
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()

    @torch.no_grad()
    def r2(self, x: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """R^2 of each column of ``obs`` from this read-out of ``x``, against ``obs``'s own spread."""
        pred = self.net(torch.as_tensor((x - self.x_mean) / self.x_std, dtype=torch.float32)).numpy()
        pred = pred * self.s_std + self.s_mean
        spread = ((obs - obs.mean(0)) ** 2).sum(0)
        return 1 - ((pred - obs) ** 2).sum(0) / np.maximum(spread, 1e-12)


def held_out_stretches(step: np.ndarray, block: int = 100) -> np.ndarray:
    """Which rows a read-out is fitted on (True) and which it is scored on: alternate stretches of ``block``
    steps of every episode, ``step`` being each row's step in its episode.

    Split by stretches, not by rows: neighbouring steps of a trajectory are nearly the same state, so a
    row split lets a read-out interpolate along the trajectories it was fitted on. Every task and episode
    is on both sides, since x depends on the task through z. Short episodes get shorter stretches (the
    median step, about half an episode), so both sides keep rows.
    """
    block = max(1, min(block, int(np.median(step))))
    return step // block % 2 == 0


def mlp_state_r2(x: np.ndarray, obs: np.ndarray, step: np.ndarray, *, seed: int, steps: int = 2000,
                 hidden: int = 128) -> np.ndarray:
    """Held-out R^2 of each column of ``obs`` from a two-layer ReLU MLP read-out of ``x``.

    Fitted on the rows ``held_out_stretches(step)`` picks and scored on the others, so a read-out that
    memorises or interpolates along trajectories scores below one that generalises.
    """
    fit = held_out_stretches(step)
    return MLPReadout(x[fit], obs[fit], seed=seed, steps=steps, hidden=hidden).r2(x[~fit], obs[~fit])


def task_snr(z: np.ndarray, task: np.ndarray) -> float:
    """Spread of the per-task means of z over the mean within-task spread (per coordinate, averaged)."""
    tasks = np.unique(task)
    means = np.stack([z[task == t].mean(0) for t in tasks])
    within = np.mean([z[task == t].std(0).mean() for t in tasks])
    return float(means.std(0).mean() / within) if within > 0 else float("nan")


def _ridge_fit_predict(train: np.ndarray, target: np.ndarray, test: np.ndarray, alpha: float = 1e-3) -> np.ndarray:
    """Ridge regression (intercept unpenalised) fitted on ``train``, predicting ``test``."""
    mean, std = train.mean(0), train.std(0) + 1e-8
    a, b = (train - mean) / std, (test - mean) / std
    coef = np.linalg.solve(a.T @ a + alpha * len(a) * np.eye(a.shape[1]), a.T @ (target - target.mean()))
    return b @ coef + target.mean()


def _quadratic(z: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(z.shape[1])
    return np.c_[z, z[:, i] * z[:, j]]


def task_probe(z: np.ndarray, task: np.ndarray, values: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Leave-one-task-out R^2 of each task parameter (``values[name][task id]``) from z, affine and quadratic.

    Scored on tasks the read-out never saw, so it measures whether z encodes the parameter, not whether
    it merely separates the tasks it was fitted on.
    """
    tasks = np.unique(task)
    out = {}
    for name, per_task in values.items():
        y = per_task[task].astype(float)
        out[name] = {}
        for kind, features in (("linear", z), ("quadratic", _quadratic(z))):
            pred = np.empty_like(y)
            for t in tasks:
                held = task == t
                pred[held] = _ridge_fit_predict(features[~held], y[~held], features[held])
            out[name][kind] = float(1 - ((pred - y) ** 2).sum() / max(((y - y.mean()) ** 2).sum(), 1e-12))
    return out


def linear_task_signal(data: TransitionDataset) -> dict[str, float]:
    """Mean squared residual (summed over coordinates) of the standardised next state from an affine model
    of (s, a): one model for all tasks (``pooled``) and one per task (``per_task``)."""
    inputs = np.c_[data.obs, np.asarray(data.actions, dtype=float).reshape(data.size, -1), np.ones(data.size)]
    target = (data.next_obs - data.next_obs.mean(0)) / (data.next_obs.std(0) + 1e-8)

    def residual(rows: np.ndarray) -> float:
        coef, *_ = np.linalg.lstsq(inputs[rows], target[rows], rcond=None)
        return float(((inputs[rows] @ coef - target[rows]) ** 2).sum())

    per_task = sum(residual(np.flatnonzero(data.task == t)) for t in np.unique(data.task))
    return {"pooled": residual(np.arange(data.size)) / data.size, "per_task": per_task / data.size}


def task_values(data: TransitionDataset) -> dict[str, np.ndarray]:
    """The numeric parameters of ``data.tasks``, one array per name indexed by task id."""
    if not data.tasks:
        return {}
    names = [k for k, v in data.tasks[0].params if isinstance(v, int | float) and not isinstance(v, bool)]
    return {k: np.array([float(t.values[k]) for t in data.tasks]) for k in names}


def pair_spread(x: np.ndarray, rng: np.random.Generator) -> float:
    """Mean squared distance between the representations of random pairs of samples."""
    return float(((x - x[rng.permutation(len(x))]) ** 2).sum(-1).mean())


def _with_history(data: TransitionDataset, min_history: int) -> np.ndarray:
    return np.flatnonzero(np.arange(data.size) - data.start >= min_history)


def _donors(data: TransitionDataset, index: np.ndarray, pool: np.ndarray, same_task: bool, length: int,
            rng: np.random.Generator) -> np.ndarray:
    """For each sample, a transition of ``pool`` of the same (or another) task, over ``length`` steps away."""
    out = np.empty_like(index)
    for k, i in enumerate(index):
        same = data.task[pool] == data.task[i]
        ok = pool[(same & (np.abs(pool - i) > length)) if same_task else ~same]
        out[k] = rng.choice(ok) if len(ok) else i
    return out


def context_batches(data: TransitionDataset, index: np.ndarray, length: int, min_history: int,
                    rng: np.random.Generator) -> dict[str, dict[str, torch.Tensor]]:
    """The samples at ``index``, each under the four contexts of ``CONTEXTS``."""
    own = data.batch(index, length)
    rows = data.rows()
    last = own["mask"].sum(1).long() - 1
    shuffled = own["window"].clone()
    at = torch.arange(len(index))
    perm = np.arange(len(index))
    for t in np.unique(data.task[index]):  # within a task: the row keeps the task, loses the sample
        members = np.flatnonzero(data.task[index] == t)
        perm[members] = rng.permutation(members)
    shuffled[at, last] = own["window"][perm, last[perm]]
    out = {"own": own, "last row shuffled": {**own, "window": shuffled}}
    pool = _with_history(data, min_history)
    for name, same in (("same task, other time", True), ("other task", False)):
        donor = data.batch(_donors(data, index, pool, same, length, rng), length, rows)
        out[name] = {**own, "window": donor["window"], "mask": donor["mask"]}
    return out


@torch.no_grad()
def context_noise(arm: EmeraldARM, data: TransitionDataset, index: np.ndarray, *, length: int, min_history: int,
                  rng: np.random.Generator) -> float:
    """Mean squared distance between x = psi(s, z) under a sample's own window and under a window from
    another time of the same task: what the context alone moves the policy's observation by."""
    batches = context_batches(data, index, length, min_history, rng)
    own, other = (arm.represent(b["obs"], b["window"], b["mask"]) for b in
                  (batches["own"], batches["same task, other time"]))
    return float(((own - other) ** 2).sum(-1).mean())


@torch.no_grad()
def shortcut_losses(arm: EmeraldARM, data: TransitionDataset, index: np.ndarray, *, length: int,
                    min_history: int, rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Transition, reward and model (their weighted sum) losses of ``arm`` under each context."""
    c = arm.config
    out = {}
    for name, batch in context_batches(data, index, length, min_history, rng).items():
        losses = arm.losses(batch)
        t, r = float(losses["transition"]), float(losses["reward"])
        out[name] = {"transition": t, "reward": r, "model": c.transition_weight * t + c.reward_weight * r}
    return out


@torch.no_grad()
def diagnose_arm(arm: ARM, data: TransitionDataset, *, min_history: int = 50, samples: int = 2000,
                 seed: int = 0, mlp: bool = False) -> dict[str, Any]:
    """Every figure of the module docstring for ``arm`` on ``data`` (the MLP read-out only with ``mlp``)."""
    if not isinstance(arm, EmeraldARM):
        raise MetazooError(f"diagnose reads EMERALD ARMs, not {type(arm).__name__}; pass an EMERALD run")
    rng = np.random.default_rng(seed)
    length = arm.config.history_length
    min_history = min(min_history, length // 2)  # short episodes (point-goal: 20 steps) keep samples
    all_rows = data.batch(np.arange(data.size), length)
    x = arm.represent(all_rows["obs"], all_rows["window"], all_rows["mask"]).numpy()
    late = _with_history(data, min_history)
    z = arm.task_embedding(all_rows["window"][late], all_rows["mask"][late]).numpy()
    index = rng.choice(late, size=min(samples, len(late)), replace=False)
    aware = arm.config.task_aware
    spread = pair_spread(x, rng)
    report = {
        "latent": arm.output_dim,
        "r2": state_r2(x, data.obs).tolist(),
        "x_spread": spread,
        "x_context_noise": context_noise(arm, data, index, length=length, min_history=min_history, rng=rng) / spread,
        "snr": task_snr(z, data.task[late]) if aware else float("nan"),
        "probe": task_probe(z, data.task[late], task_values(data)) if aware else {},
        "signal": linear_task_signal(data),
        "losses": shortcut_losses(arm, data, index, length=length, min_history=min_history, rng=rng),
    }
    if mlp:
        report["r2_mlp"] = mlp_state_r2(x, data.obs, episode_steps(data), seed=seed).tolist()
    return report


def verdict(report: dict[str, Any]) -> str:
    """One plain line: does x keep the state, and does z carry the task rather than the previous step."""
    read_out = "r2_mlp" if "r2_mlp" in report else "r2"
    worst, how = min(report[read_out]), ", MLP read-out" if read_out == "r2_mlp" else ""
    losses = {k: v["model"] for k, v in report["losses"].items()}
    own = max(losses["own"], 1e-12)
    shortcut = losses["last row shuffled"] / own - 1
    task_gain = losses["other task"] / own
    parts = [f"x keeps the state (worst R2 {worst:.2f}{how})" if worst >= 0.95 else
             f"x loses state information (worst R2 {worst:.2f}{how} < 0.95)"]
    if np.isnan(report["snr"]):
        parts.append("z = 0 (task-agnostic ARM)")
    elif shortcut > 0.1:
        parts.append(f"z copies the previous step (last-row shuffle raises the loss {100 * shortcut:.0f} %)")
    elif report["snr"] > 1 and task_gain >= 1.1:
        parts.append(f"z carries the task (SNR {report['snr']:.2f}; another task's context: loss x{task_gain:.2f})")
    else:
        parts.append(f"z carries little task information (SNR {report['snr']:.2f}; another task's context: "
                     f"loss x{task_gain:.2f})")
    return "verdict: " + "; ".join(parts)


def load_run(path: str, *, lock: bool = True) -> Any:
    """The trainer of the run at ``path`` at its latest checkpoint (``lock=False`` for a reader that may open
    one run twice)."""
    from metazoo.progress import Progress
    from metazoo.train import Trainer

    trainer = Trainer.resume(path, Progress(enabled=False), lock=lock)
    if not trainer.load_latest():
        raise RunDirError(f"{path} has no checkpoint yet; pass a run after its first checkpoint (committed runs "
                          "keep only their results, not their checkpoints)")
    return trainer


def episode_steps(data: TransitionDataset) -> np.ndarray:
    """Each transition's step in its episode (or trial)."""
    return np.arange(data.size) - data.start


def diagnose_run(path: str, *, tasks: int, steps: int, min_history: int, seed: int,
                 mlp: bool = False) -> dict[str, Any]:
    """Load the latest checkpoint of the run at ``path`` and diagnose its ARM on fresh random-policy data."""
    trainer = load_run(path)
    data = fresh_data(trainer.sampler, trainer.sets["train"], trainer.spec, tasks=tasks, steps=steps, seed=seed)
    return {"run": path, **diagnose_arm(trainer.method.arm, data, min_history=min_history, seed=seed, mlp=mlp)}


def fresh_data(sampler: TaskSampler, train: Sequence[TaskDistribution], spec: EnvSpec, *, tasks: int, steps: int,
               seed: int) -> TransitionDataset:
    """``steps`` random-policy transitions on ``tasks`` training tasks drawn with ``seed``."""
    pool = [t for d in train for t in d.tasks]
    chosen = np.random.default_rng(seed).choice(len(pool), size=min(tasks, len(pool)), replace=False)
    return collect_random(sampler, [pool[i] for i in chosen], steps, spec, seed=seed)


class ARMFit(NamedTuple):
    """An ARM fitted alone, what it was fitted for, and what the fit cost."""

    method: Emerald
    sampler: TaskSampler
    spec: EnvSpec
    offline_steps: int
    updates: int
    cpu_s: float


def fit_arm(*, family: str, preset: str, seed: int, overrides: Sequence[str]) -> ARMFit:
    """EMERALD's own pretraining alone (offline data, ARM fit) for ``family`` / ``preset``, timed."""
    exp = resolve(method="emerald", agent="sac", family=family, preset=preset, seed=seed, overrides=list(overrides))
    seed_everything(seed, exp.settings.torch_threads)
    sampler = exp.family_cls(exp.family, seed=seed)
    spec = spec_of(sampler, exp.action_kind)
    method = exp.method_cls(exp.method, spec=spec, seed=seed)
    if not isinstance(method, Emerald):
        raise MetazooError(f"--fit fits EMERALD's ARM, not {type(method).__name__}")
    started = time.process_time()
    offline = method.pretrain(PretrainContext(sampler, sampler.task_sets()["train"],
                                              budget=exp.settings.total_steps, seed=seed))
    return ARMFit(method, sampler, spec, offline, method.updates, time.process_time() - started)


def diagnose_fit(*, family: str, preset: str, seed: int, overrides: Sequence[str], agnostic: bool, tasks: int,
                 steps: int, min_history: int, data_seed: int, mlp: bool = False) -> dict[str, Any]:
    """Fit an ARM alone (see ``fit_arm``) and diagnose it; with ``agnostic``, also the z = 0 ARM's loss."""
    fit = fit_arm(family=family, preset=preset, seed=seed, overrides=overrides)
    data = fresh_data(fit.sampler, fit.sampler.task_sets()["train"], fit.spec, tasks=tasks, steps=steps,
                      seed=data_seed)
    report = {"run": f"ARM fit {family} {preset} seed {seed} {' '.join(overrides)}".rstrip(),
              "offline_steps": fit.offline_steps, "updates": fit.updates, "cpu_s": fit.cpu_s,
              **diagnose_arm(fit.method.arm, data, min_history=min_history, seed=data_seed, mlp=mlp)}
    if agnostic:
        blind = fit_arm(family=family, preset=preset, seed=seed, overrides=[*overrides, "method.task_aware=false"])
        report["agnostic_loss"] = diagnose_arm(blind.method.arm, data, min_history=min_history, seed=data_seed)[
            "losses"]["own"]["model"]
    return report


def format_report(report: dict[str, Any]) -> str:
    """The report of one run as plain lines."""
    lines = [f"run {report['run']} (latent {report['latent']})",
             "  R2(s | x) per state coordinate: " + " ".join(f"{v:.3f}" for v in report["r2"]),
             *(["  R2(s | x), MLP read-out, held out: " + " ".join(f"{v:.3f}" for v in report["r2_mlp"])]
               if "r2_mlp" in report else []),
             f"  x spread (mean squared pair distance): {report['x_spread']:.3g}",
             f"  x context noise (share of the spread a same-task context change makes): "
             f"{report['x_context_noise']:.2g}",
             f"  z task SNR: {report['snr']:.3f}",
             "  shortcut test (transition / reward loss by context):"]
    lines += [f"    {name:<22} {v['transition']:.4g} / {v['reward']:.4g}" for name, v in report["losses"].items()]
    lines += [f"  task probe, {name} from z (held-out task R2): linear {v['linear']:.3f}, "
              f"quadratic {v['quadratic']:.3f}" for name, v in report["probe"].items()]
    signal = report["signal"]
    lines.append(f"  linear task signal (next-state residual): pooled {signal['pooled']:.4g}, "
                 f"per task {signal['per_task']:.4g}")
    if "cpu_s" in report:
        lines.append(f"  ARM fit: {report['offline_steps']} offline steps, {report['updates']} updates, "
                     f"{report['cpu_s']:.0f} CPU s")
    if "agnostic_loss" in report:
        own = report["losses"]["own"]["model"]
        lines.append(f"  model loss: task-aware {own:.4g}, task-agnostic (z = 0) {report['agnostic_loss']:.4g} "
                     f"(gap {report['agnostic_loss'] - own:+.4g})")
    return "\n".join(lines + ["  " + verdict(report)])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m metazoo_emerald.diagnose", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", help="EMERALD run directories")
    parser.add_argument("--fit", action="store_true", help="fit an ARM alone here instead of reading runs")
    parser.add_argument("--family", default="pendulum", help="with --fit: the task family")
    parser.add_argument("--preset", default="cpu", help="with --fit: the preset")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="with --fit: one fit per seed")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="with --fit: a config override, e.g. method.epochs=100 (repeatable)")
    parser.add_argument("--agnostic", action="store_true",
                        help="with --fit: also fit the task-agnostic ARM and print the loss z saves")
    parser.add_argument("--tasks", type=int, default=8, help="training tasks to collect fresh data on")
    parser.add_argument("--steps", type=int, default=4000, help="random-policy transitions to collect")
    parser.add_argument("--min-history", type=int, default=50, help="shortest history a z is measured on")
    parser.add_argument("--seed", type=int, default=123, help="seed of the fresh data and the shuffles")
    parser.add_argument("--mlp", action="store_true",
                        help="also fit an MLP read-out of the state from x and score it on held-out data")
    args = parser.parse_args(argv)
    if args.fit == bool(args.runs):
        parser.error("give run directories or --fit, not both or neither")
    torch.set_num_threads(1)
    try:
        for path in args.runs:
            print(format_report(diagnose_run(path, tasks=args.tasks, steps=args.steps,
                                             min_history=args.min_history, seed=args.seed, mlp=args.mlp)), flush=True)
        for seed in args.seeds if args.fit else ():
            print(format_report(diagnose_fit(family=args.family, preset=args.preset, seed=seed,
                                             overrides=args.overrides, agnostic=args.agnostic, tasks=args.tasks,
                                             steps=args.steps, min_history=args.min_history,
                                             data_seed=args.seed, mlp=args.mlp)), flush=True)
    except MetazooError as exc:
        print(f"diagnose: error: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
