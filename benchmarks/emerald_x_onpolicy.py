"""Does EMERALD's x keep the state where policies go, or only where its random-policy ARM data lies?

    python benchmarks/emerald_x_onpolicy.py --pair EMERALD_RUN REFERENCE_RUN [--pair ...] [--samples 4000]

EMERALD fits its ARM once, on random-policy data. On HalfCheetah a random policy barely moves the cheetah,
while a policy that runs reaches speeds and joint velocities that data never shows. For each pair of runs
(an EMERALD run and a plain run, method none, on the same family, e.g. plain SAC of the same seed; both
with checkpoints) this reads x on three sets of states:

- ``random``: fresh random-policy transitions of 8 training tasks, as `metazoo_emerald.diagnose` draws
  them, each with its own trailing window;
- ``own``: the states the EMERALD run's own policy visits on its training tasks, or with ``--regime`` on
  each distribution of another regime (one evaluation trial per task, through metazoo's evaluation, with
  the evaluation seed 0 rather than the run's own), with the x the policy saw;
- ``reference``: the states the reference run's policy visits on the same tasks, with x computed by
  EMERALD's observation wrapper along the way (its trailing window of that trajectory).

For each set it prints the return of the rollouts, how far the states lie outside the random data (the
share of states with a coordinate beyond the random data's range, and the median over states of the
largest coordinate in units of the random data's std), and the R^2 per coordinate of two MLP read-outs
of the state from x, each against the scored states' own spread: one fitted on the random data (what
transfers from where psi was fitted), one fitted on the set's even 100-step stretches and scored on its
odd ones (what x keeps there at all). Each gives the worst coordinate, the mean over coordinates and the
worst joint velocity. Beside them, a baseline: the same held-out read-out of the joint velocities from
the state's positions alone. Along a stereotyped gait a velocity follows from where the joints are, so
x's R^2 for the velocities there says little unless it is well above the positions' own. With
``--regime`` other than train, each policy also plays the training distribution, and the line gives the novelty
of its states on the regime against its training-task states (see ``novelty``), in s and in x.
"""

from __future__ import annotations

import argparse
from typing import Any, NamedTuple

import numpy as np
import torch
from metazoo_emerald.diagnose import MLPReadout, episode_steps, fresh_data, load_run, mlp_state_r2
from metazoo_emerald.method import Emerald
from scipy.spatial import cKDTree
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo.errors import MetazooError
from metazoo.evaluate import evaluate_distribution
from metazoo.interfaces import TaskDistribution
from metazoo.train import Trainer


class LastObservation(VecEnvWrapper):
    """Keeps the raw observation the env last returned, which the method's wrappers above it transform."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.last = np.empty(0)

    def reset(self) -> np.ndarray:
        self.last = self.venv.reset()
        return self.last

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.last = obs
        return obs, rewards, dones, infos


class Recorder:
    """An agent that records (x, raw state) at every step, then lets ``actor`` act on x or on the raw state."""

    def __init__(self, actor: Any, *, on_raw: bool) -> None:
        self.actor, self.on_raw = actor, on_raw
        self.watch: LastObservation | None = None
        self.x: list[np.ndarray] = []
        self.states: list[np.ndarray] = []

    def wrap(self, venv: VecEnv) -> VecEnv:
        self.watch = LastObservation(venv)
        return self.watch

    def predict(self, obs: np.ndarray, **kwargs: Any) -> tuple[np.ndarray, Any]:
        assert self.watch is not None
        self.x.append(np.array(obs))
        self.states.append(np.array(self.watch.last))
        return self.actor.predict(self.watch.last if self.on_raw else obs, **kwargs)


class Rollouts(NamedTuple):
    """x and raw states of a set of trajectories, each row's step in its trajectory, and their mean return."""

    x: np.ndarray
    states: np.ndarray
    step: np.ndarray
    mean_return: float


def rollout(emerald: Trainer, actor: Any, dist: TaskDistribution, *, on_raw: bool, seed: int) -> Rollouts:
    """One evaluation trial per task of ``dist``, acted by ``actor``."""
    recorder = Recorder(actor, on_raw=on_raw)
    result = evaluate_distribution(recorder, emerald.method, emerald.sampler, dist, action_kind=emerald.action_kind,
                                   episodes=len(dist.tasks) * emerald.method.episodes_per_trial, seed=seed,
                                   watch=recorder.wrap)
    x, states = np.concatenate(recorder.x), np.concatenate(recorder.states)
    step = np.repeat(np.arange(len(recorder.x)), len(recorder.x[0]))
    return Rollouts(x.astype(np.float64), states.astype(np.float64), step, float(result["mean"]))


def outside(states: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Share of ``states`` with a coordinate outside ``reference``'s range; median largest |standardised|."""
    low, high = reference.min(0), reference.max(0)
    beyond = ((states < low) | (states > high)).any(1).mean()
    scaled = np.abs((states - reference.mean(0)) / (reference.std(0) + 1e-8)).max(1)
    return float(beyond), float(np.median(scaled))


def novelty(train: np.ndarray, other: np.ndarray, *, seed: int, queries: int = 2000) -> float:
    """How far ``other`` lies from ``train``, in units of ``train``'s own spacing.

    The median distance from a point of ``other`` to its nearest point of ``train`` over the median distance
    from a held-out point of ``train`` to it, both spaces standardised by ``train``'s per-coordinate std. 1:
    ``other`` is as close as ``train`` is to itself. Computed in s and in x for the same states, it says
    whether psi magnifies (x above s) or shrinks a shift of the state distribution.
    """
    rng = np.random.default_rng(seed)
    mean, std = train.mean(0), train.std(0) + 1e-8
    scaled, query = (train - mean) / std, (other - mean) / std
    order = rng.permutation(len(scaled))
    held, kept = order[:queries], order[queries:]
    tree = cKDTree(scaled[kept])
    own = tree.query(scaled[held], k=1)[0]
    far = tree.query(query[rng.choice(len(query), size=min(queries, len(query)), replace=False)], k=1)[0]
    return float(np.median(far) / np.median(own))


def check_pair(emerald_run: str, emerald: Trainer, reference_run: str, reference: Trainer) -> None:
    """Refuses a pair the probe cannot read: the first must be EMERALD, the second a plain run on its family."""
    if not isinstance(emerald.method, Emerald):
        raise MetazooError(f"{emerald_run} is not an EMERALD run; pass an EMERALD run first in each --pair")
    method, family = reference.exp.settings.method, reference.exp.settings.family
    if method != "none" or family != emerald.exp.settings.family:
        raise MetazooError(f"{reference_run} is {method} on {family}; the reference acts on the raw state, so pass "
                           f"a plain (method none) run on {emerald.exp.settings.family}")


def check_choices(emerald: Trainer, *, regime: str, joints: slice, positions: slice) -> None:
    """Refuses a regime the family lacks and coordinate ranges outside its state."""
    if regime not in emerald.sets:
        raise MetazooError(f"the run's family has no regime {regime!r}; choose one of {', '.join(emerald.sets)}")
    width = emerald.spec.obs_dim
    for flag, part in (("--joints", joints), ("--positions", positions)):
        if not range(width)[part]:
            raise MetazooError(f"{flag} {part.start} {part.stop} picks no coordinate of this family's {width}-d state; "
                               f"pass START STOP within 0-{width}")


def summary(r2: np.ndarray, joints: slice) -> str:
    """The worst coordinate, the mean over coordinates and the worst of ``joints``."""
    return f"worst {r2.min():6.2f} mean {r2.mean():5.2f} joint velocities >= {r2[joints].min():5.2f}"


def random_rollouts(emerald: Trainer, *, samples: int, seed: int) -> Rollouts:
    """Fresh random-policy data of 8 training tasks, each sample's x from its own trailing window."""
    arm = emerald.method.arm
    data = fresh_data(emerald.sampler, emerald.sets["train"], emerald.spec, tasks=8, steps=samples, seed=seed)
    batch = data.batch(np.arange(data.size), arm.config.history_length)
    x = arm.represent(batch["obs"], batch["window"], batch["mask"]).double().numpy()
    return Rollouts(x, data.obs.astype(np.float64), episode_steps(data), float("nan"))


def describe(r: Rollouts, random: Rollouts, readout: MLPReadout, home: Rollouts | None, *, joints: slice,
             positions: slice, seed: int) -> str:
    """The figures of one set of states (see the module docstring); ``home`` is None for the random data."""
    line = f"states {len(r.states)}"
    if r is not random:
        beyond, scaled = outside(r.states, random.states)
        line += (f", return {r.mean_return:7.1f}, outside the random data's range {beyond:5.1%}, median largest "
                 f"|std. coordinate| {scaled:4.1f} | MLP R2 fitted on random data "
                 f"{summary(readout.r2(r.x, r.states), joints)}")
    from_x = mlp_state_r2(r.x, r.states, r.step, seed=seed)
    from_positions = mlp_state_r2(r.states[:, positions], r.states, r.step, seed=seed)[joints]
    line += (f" | fitted on even 100-step stretches, scored on the odd ones {summary(from_x, joints)}; from the "
             f"positions alone joint velocities >= {from_positions.min():5.2f} mean {from_positions.mean():4.2f}")
    if home is not None:
        line += (f" | novelty against the same policy's training-task states: in s "
                 f"{novelty(home.states, r.states, seed=seed):5.2f}, in x {novelty(home.x, r.x, seed=seed):5.2f}")
    return line


@torch.no_grad()
def probe(emerald_run: str, reference_run: str, *, samples: int, joints: slice, positions: slice,
          regime: str = "train", seed: int = 0) -> list[str]:
    """One line per set of states: the random data, then each policy on each distribution of ``regime``."""
    emerald, reference = load_run(emerald_run, lock=False), load_run(reference_run, lock=False)
    check_pair(emerald_run, emerald, reference_run, reference)
    check_choices(emerald, regime=regime, joints=joints, positions=positions)
    random = random_rollouts(emerald, samples=samples, seed=seed)
    readout = MLPReadout(random.x, random.states, seed=seed)
    actors = {"own": (emerald.agent, False), "reference": (reference.agent, True)}
    home = {}
    if regime != "train":
        home = {name: rollout(emerald, actor, emerald.sets["train"][0], on_raw=raw, seed=seed)
                for name, (actor, raw) in actors.items()}
    sets = [("random", "train", random)]
    sets += [(name, dist.name, rollout(emerald, actor, dist, on_raw=raw, seed=seed))
             for dist in emerald.sets[regime] for name, (actor, raw) in actors.items()]
    return [f"{emerald_run} {name:9s} {where:16s} "
            + describe(r, random, readout, home.get(name), joints=joints, positions=positions, seed=seed)
            for name, where, r in sets]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pair", nargs=2, action="append", required=True, metavar=("EMERALD_RUN", "REFERENCE_RUN"),
                        help="an EMERALD run and a run whose policy's states to read x on (both with checkpoints)")
    parser.add_argument("--samples", type=int, default=4000, help="random-policy transitions for the read-out")
    parser.add_argument("--joints", type=int, nargs=2, default=(11, 17), metavar=("START", "STOP"),
                        help="state coordinates reported on their own (default: HalfCheetah's joint velocities)")
    parser.add_argument("--positions", type=int, nargs=2, default=(0, 8), metavar=("START", "STOP"),
                        help="state coordinates the joints are also read from alone, the baseline of a state "
                        "set on which velocities follow from positions (default: HalfCheetah's positions)")
    parser.add_argument("--regime", default="train", help="the regime whose distributions the policies act on, one "
                        "line each (default: train; the random data always comes from the training tasks)")
    args = parser.parse_args()
    try:
        for emerald_run, reference_run in args.pair:
            for line in probe(emerald_run, reference_run, samples=args.samples, joints=slice(*args.joints),
                              positions=slice(*args.positions), regime=args.regime):
                print(line, flush=True)
    except MetazooError as error:
        raise SystemExit(f"error: {error}") from None


if __name__ == "__main__":
    main()
