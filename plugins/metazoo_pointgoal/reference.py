"""Reference returns of the point-goal families: the oracle optimum and the task-blind optimum.

    python -m metazoo_pointgoal.reference          # the table in docs/families.md

The robot's position after t steps can be any point of the box [-ct, ct]^2 (c = max_speed), and
every reward is a non-increasing function of the distance to the goal. So the oracle optimum is
exact: the path ``p_t = clip(goal, -ct, ct)`` (axis by axis) is the closest reachable point at every
step at once, since consecutive points differ by at most c along each axis.

A task-blind policy sees only its position, which the dynamics make a function of its own past
actions: whatever it does is one fixed path for every goal. Its optimum is the path that maximises
the mean return over the training goals, found by L-BFGS-B over the steps (box-bounded). With the
dense reward the problem is convex (a sum of norms of affine maps of the steps) and the optimum is
global; with the sparse reward it is not, and the figure is the best of many local searches started
from the oracle paths to every goal and from sweeps along the goal arc, a lower bound on the optimum.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from metazoo_pointgoal.envs import ROUNDING
from metazoo_pointgoal.sampler import EXTRAPOLATION_ANGLES, TEST_ANGLES, TRAIN_ANGLES


def goals_at(angles: tuple[float, ...]) -> np.ndarray:
    """Goals on the unit circle at ``angles`` (degrees), shape (n, 2)."""
    theta = np.radians(np.asarray(angles, dtype=np.float64))
    return np.stack([np.cos(theta), np.sin(theta)], axis=1)


def rewards(path: np.ndarray, goals: np.ndarray, goal_radius: float | None) -> np.ndarray:
    """Rewards along ``path`` (T, 2) for each goal: shape (n, T), as ``PointGoalEnv`` pays them."""
    distance = np.linalg.norm(path[None, :, :] - goals[:, None, :], axis=2)
    if goal_radius is None:
        return -distance
    return np.where(distance <= goal_radius + ROUNDING, 1.0 - distance, 0.0)


def oracle_path(goal: np.ndarray, horizon: int, max_speed: float) -> np.ndarray:
    """The closest reachable point to ``goal`` at every step: ``clip(goal, -ct, ct)``, shape (T, 2)."""
    reach = max_speed * np.arange(1, horizon + 1)[:, None]
    return np.clip(goal[None, :], -reach, reach)


def oracle_returns(goals: np.ndarray, horizon: int, max_speed: float, goal_radius: float | None) -> np.ndarray:
    """The best return of a policy that knows the goal, per goal."""
    return np.array([rewards(oracle_path(g, horizon, max_speed), g[None], goal_radius).sum() for g in goals])


def _path(steps: np.ndarray, max_speed: float) -> np.ndarray:
    return np.cumsum(max_speed * steps.reshape(-1, 2), axis=0)


def _sweep(start_deg: float, end_deg: float, horizon: int, max_speed: float) -> np.ndarray:
    """Steps (in [-1, 1]) that reach the unit circle at ``start_deg`` and then follow it towards ``end_deg``."""
    approach = oracle_path(goals_at((start_deg,))[0], horizon, max_speed)
    arrived = int(np.argmax(np.linalg.norm(approach, axis=1) >= 1 - 1e-9)) + 1
    arc = goals_at(tuple(np.linspace(start_deg, end_deg, horizon - arrived + 1)))[1:]
    path = np.concatenate([approach[:arrived], arc])
    steps = np.diff(np.concatenate([np.zeros((1, 2)), path]), axis=0) / max_speed
    return np.clip(steps, -1.0, 1.0).ravel()


def blind_path(goals: np.ndarray, horizon: int, max_speed: float, goal_radius: float | None) -> np.ndarray:
    """The one path that maximises the mean return over ``goals`` (see the module docstring), (T, 2)."""

    def loss(steps: np.ndarray) -> float:
        return -float(rewards(_path(steps, max_speed), goals, goal_radius).sum(axis=1).mean())

    starts = [np.zeros(2 * horizon)]
    if goal_radius is not None:
        starts += [np.diff(np.concatenate([np.zeros((1, 2)), oracle_path(g, horizon, max_speed)]), axis=0).ravel()
                   / max_speed for g in goals]
        starts += [_sweep(a, b, horizon, max_speed) for a in range(0, 181, 15) for b in (0, 180) if a != b]
    bounds = [(-1.0, 1.0)] * (2 * horizon)
    best = min((minimize(loss, x0, method="L-BFGS-B", bounds=bounds) for x0 in starts), key=lambda r: r.fun)
    return _path(best.x, max_speed)


def reference_table(horizon: int = 20, max_speed: float = 0.1, goal_radius: float | None = None) -> str:
    """A Markdown table: per task set, the oracle optimum and the task-blind optimum (path fit on train)."""
    sets = {"train": TRAIN_ANGLES, "test": TEST_ANGLES, "extrapolation": EXTRAPOLATION_ANGLES}
    blind = blind_path(goals_at(TRAIN_ANGLES), horizon, max_speed, goal_radius)
    lines = ["| task set | goals | oracle optimum | task-blind optimum | standing still |", "|---|---|---|---|---|"]
    for name, angles in sets.items():
        goals = goals_at(angles)
        oracle = oracle_returns(goals, horizon, max_speed, goal_radius).mean()
        blind_return = rewards(blind, goals, goal_radius).sum(axis=1).mean()
        still = rewards(np.zeros((horizon, 2)), goals, goal_radius).sum(axis=1).mean()
        lines.append(f"| {name} | {len(angles)} | {oracle:.2f} | {blind_return:.2f} | {still:.2f} |")
    end = blind[-1]
    return "\n".join(lines) + (f"\n\nTask-blind path ends at ({end[0]:.3f}, {end[1]:.3f}), "
                               f"{math.hypot(*end):.3f} from the origin.\n")


if __name__ == "__main__":
    print("point-goal (dense)\n\n" + reference_table())
    print("point-goal-sparse\n\n" + reference_table(goal_radius=0.2))
