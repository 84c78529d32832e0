"""CartPole and Pendulum task samplers with the paper's train / moderate / extreme sets.

The sets follow the paper's Table 12 and CaDM's pairing of test parameters (DESIGN §14): each test
environment draws every parameter from a two-value set, the sets are paired, the two inner
environments form the moderate regime and the two outer ones the extreme regime.
"""

from __future__ import annotations

from metazoo.interfaces import ActionKind, TaskDistribution, TaskEnv, TaskSampler, TaskSets
from metazoo_classic.config import CartPoleConfig, PendulumConfig
from metazoo_classic.envs import VariedCartPole, VariedPendulum


def _grid(start: float, stop: float, step: float) -> tuple[float, ...]:
    n = round((stop - start) / step)
    return tuple(round(start + i * step, 4) for i in range(n + 1))


def _paired(family: str, pairs: list[tuple[str, dict[str, tuple[float, ...]]]]) -> tuple[TaskDistribution, ...]:
    return tuple(TaskDistribution.product(name, family, **values) for name, values in pairs)


def _env_name(**values: tuple[float, ...]) -> str:
    return ",".join(f"{k}={'/'.join(f'{v:g}' for v in vs)}" for k, vs in sorted(values.items()))


def _test_env(**values: tuple[float, ...]) -> tuple[str, dict[str, tuple[float, ...]]]:
    return _env_name(**values), values


class PairedSetsSampler(TaskSampler):
    """A family whose train set is a parameter grid and whose test regimes are CaDM's paired environments."""

    TRAIN: dict[str, tuple[float, ...]]
    MODERATE: list[tuple[str, dict[str, tuple[float, ...]]]]
    EXTREME: list[tuple[str, dict[str, tuple[float, ...]]]]

    @property
    def horizon(self) -> int:
        return 200

    def task_sets(self) -> TaskSets:
        return {
            "train": (TaskDistribution.product("train", self.name, **self.TRAIN),),
            "moderate": _paired(self.name, self.MODERATE),
            "extreme": _paired(self.name, self.EXTREME),
        }


class CartPoleSampler(PairedSetsSampler):
    """CartPole, push force f and pole half-length l varied; 200 steps; discrete or continuous force."""

    name = "cartpole"
    config_model = CartPoleConfig
    action_kinds = ("discrete", "continuous")

    TRAIN = {"force": _grid(5.0, 15.0, 1.0), "length": (0.40, 0.45, 0.50, 0.55, 0.60)}
    MODERATE = [_test_env(force=(3.0, 3.5), length=(0.25, 0.30)),
                _test_env(force=(16.5, 17.0), length=(0.70, 0.75))]
    EXTREME = [_test_env(force=(2.0, 2.5), length=(0.15, 0.20)),
               _test_env(force=(17.5, 18.0), length=(0.80, 0.85))]

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return VariedCartPole(action_kind, failure_reward=self.config.failure_reward)


class PendulumSampler(PairedSetsSampler):
    """Pendulum, mass m and length l varied; 200 steps; continuous torque."""

    name = "pendulum"
    config_model = PendulumConfig
    action_kinds = ("continuous",)

    TRAIN = {"mass": _grid(0.75, 1.25, 0.05), "length": _grid(0.75, 1.25, 0.05)}
    MODERATE = [_test_env(mass=(0.5, 0.7), length=(1.3, 1.5)),
                _test_env(mass=(1.3, 1.5), length=(0.5, 0.7))]
    EXTREME = [_test_env(mass=(0.2, 0.4), length=(1.6, 1.8)),
               _test_env(mass=(1.6, 1.8), length=(0.2, 0.4))]

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return VariedPendulum(start=self.config.start)
