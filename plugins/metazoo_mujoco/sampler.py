"""HalfCheetah (volume) and HalfCheetah (direction) task samplers with the paper's task sets.

Volume follows the paper's Table 12 and CaDM's pairing (DESIGN §14): training draws mass and damping
scales from {0.75, 0.85, 1.00, 1.15, 1.25} each (25 tasks); each test environment draws both scales
from one two-value set, {0.4, 0.5} and {1.5, 1.6} forming the moderate regime, {0.2, 0.3} and
{1.7, 1.8} the extreme one. Direction draws d from {-1, 1} in training and at test time alike
(Table 12 lists the same set for every regime), so its regimes are ``train`` and ``test``.
"""

from __future__ import annotations

from metazoo.errors import ConfigError
from metazoo.interfaces import ActionKind, TaskDistribution, TaskEnv, TaskSampler, TaskSets
from metazoo_mujoco.config import HalfCheetahConfig

INSTALL_HINT = "HalfCheetah needs gymnasium's MuJoCo envs: pip install 'mujoco==3.3.0' 'imageio>=2.14.1'"


def _varied_half_cheetah(config: HalfCheetahConfig) -> TaskEnv:
    """A VariedHalfCheetah, or a one-line ConfigError when the mujoco package is missing."""
    try:
        from metazoo_mujoco.envs import VariedHalfCheetah
    except ImportError as exc:  # gymnasium's MuJoCo envs import mujoco at module level
        raise ConfigError(f"{INSTALL_HINT} ({exc})") from None
    return VariedHalfCheetah(ctrl_cost=config.ctrl_cost, reset_noise=config.reset_noise)


class _HalfCheetahSampler(TaskSampler):
    """What both HalfCheetah families share: the env, its horizon and its continuous torques."""

    config_model = HalfCheetahConfig
    action_kinds = ("continuous",)

    @property
    def horizon(self) -> int:
        return self.config.horizon

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return _varied_half_cheetah(self.config)


def _scale_env(name: str, scales: tuple[float, ...]) -> TaskDistribution:
    """A test environment whose mass and damping scales are both drawn from ``scales``."""
    return TaskDistribution.product(
        "scale=" + "/".join(f"{s:g}" for s in scales), name, mass=scales, damping=scales
    )


class HalfCheetahVolumeSampler(_HalfCheetahSampler):
    """HalfCheetah, every body mass and joint damping scaled; 1000 steps; reward x-velocity - ctrl cost."""

    name = "halfcheetah-volume"

    TRAIN = (0.75, 0.85, 1.00, 1.15, 1.25)
    MODERATE = ((0.40, 0.50), (1.50, 1.60))
    EXTREME = ((0.20, 0.30), (1.70, 1.80))

    def task_sets(self) -> TaskSets:
        return {
            "train": (TaskDistribution.product("train", self.name, mass=self.TRAIN, damping=self.TRAIN),),
            "moderate": tuple(_scale_env(self.name, s) for s in self.MODERATE),
            "extreme": tuple(_scale_env(self.name, s) for s in self.EXTREME),
        }


class HalfCheetahDirectionSampler(_HalfCheetahSampler):
    """HalfCheetah, run forward (d=1) or backward (d=-1); 1000 steps; reward d x-velocity - ctrl cost."""

    name = "halfcheetah-direction"

    DIRECTIONS = (-1.0, 1.0)

    def task_sets(self) -> TaskSets:
        return {
            "train": (TaskDistribution.product("train", self.name, direction=self.DIRECTIONS),),
            "test": (TaskDistribution.product("test", self.name, direction=self.DIRECTIONS),),
        }
