"""EMERALD's ARM on a small two-task problem (the paper's Figure 2 intuition, asserted numerically).

Task +1 moves the 1-D state up by 0.5, task -1 moves it down: the same (s, a) has two successors.
A task-aware ARM (z from the past window) can keep the two successors apart in latent space; a
task-agnostic one (z = 0) must map both to the same predicted point, so training aliases them.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from metazoo_emerald.config import EmeraldConfig
from metazoo_emerald.method import Emerald

from metazoo.datasets import TransitionDataset
from metazoo.interfaces import EnvSpec, Task

SPEC = EnvSpec(obs_dim=1, action_dim=1, action_kind="continuous", horizon=20)


def two_task_dataset(n_episodes: int = 30, horizon: int = 20, seed: int = 0) -> TransitionDataset:
    rng = np.random.default_rng(seed)
    cols = {k: [] for k in ("obs", "actions", "rewards", "next_obs", "task", "start")}
    for ep in range(n_episodes):
        direction = 1.0 if ep % 2 == 0 else -1.0
        s = rng.uniform(-1, 1)
        start = len(cols["obs"])
        for _ in range(horizon):
            a = rng.uniform(-1, 1)
            s_next = s + 0.5 * direction
            for key, value in (("obs", [s]), ("actions", [a]), ("rewards", s_next), ("next_obs", [s_next]),
                               ("task", ep % 2), ("start", start)):
                cols[key].append(value)
            s = s_next if abs(s_next) < 3 else rng.uniform(-1, 1)
            cols["next_obs"][-1] = [s_next]
    n = len(cols["obs"])
    return TransitionDataset(
        spec=SPEC, obs=np.asarray(cols["obs"], np.float32), actions=np.asarray(cols["actions"], np.float32),
        rewards=np.asarray(cols["rewards"], np.float32), next_obs=np.asarray(cols["next_obs"], np.float32),
        dones=np.zeros(n, bool), task=np.asarray(cols["task"]), start=np.asarray(cols["start"]),
        tasks=(Task.of("toy", d=1), Task.of("toy", d=-1)),
    )


def make(task_aware: bool, epochs: int = 20) -> Emerald:
    torch.manual_seed(0)
    config = EmeraldConfig(latent_dim=2, context_dim=4, hidden_dim=32, reward_hidden_dim=16, history_length=8,
                           learning_rate=3e-3, weight_decay=0.0, beta=1.0, c_d=1.0, epochs=epochs,
                           batch_size=64, task_aware=task_aware)
    return Emerald(config, spec=SPEC, seed=0)


@pytest.fixture(scope="module")
def data() -> TransitionDataset:
    return two_task_dataset()


@pytest.fixture(scope="module")
def trained(data):
    aware, agnostic = make(True), make(False)
    return aware, aware.fit(data), agnostic, agnostic.fit(data)


def test_every_loss_term_decreases(trained):
    _, history, _, _ = trained
    first, last = history[0], history[-1]
    for term in ("transition", "reward", "regulariser", "total"):
        assert last[term] < first[term], (term, first[term], last[term])


def test_phi_receives_gradients(data):
    method = make(True)
    losses = method.arm.losses(data.batch(np.arange(64, 128), length=8))
    losses["total"].backward()
    grads = [p.grad for p in method.arm.phi.parameters()]
    assert all(g is not None for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_released_code_option_detaches_phi(data):
    method = make(True)
    method.config.train_encoder = False
    method.arm.losses(data.batch(np.arange(64, 128), length=8))["total"].backward()
    assert all(p.grad is None for p in method.arm.phi.parameters())


def _paired_batches(data: TransitionDataset):
    """An up-task step and a down-task step from the same states, both with full windows."""
    up = np.flatnonzero((data.task == 0) & (np.arange(data.size) - data.start >= 8))[:200]
    down = np.flatnonzero((data.task == 1) & (np.arange(data.size) - data.start >= 8))[:200]
    return data.batch(up, length=8), data.batch(down, length=8)


def _separations(method: Emerald, data: TransitionDataset) -> tuple[float, float]:
    """How far apart the two tasks' successors of the same (s, a) are, relative to the latent spread.

    Returns (predicted: x + tau(x, a) under each task's z; encoded: psi(s', z) of each true successor).
    """
    b_up, b_down = _paired_batches(data)
    arm = method.arm
    with torch.no_grad():
        s, a = b_up["obs"], b_up["actions"]
        z_up = arm.task_embedding(b_up["window"], b_up["mask"])
        z_down = arm.task_embedding(b_down["window"], b_down["mask"])
        x_up, x_down = arm.psi(s, z_up), arm.psi(s, z_down)
        pred_up = x_up + arm.tau(torch.cat([x_up, a], dim=-1))
        pred_down = x_down + arm.tau(torch.cat([x_down, a], dim=-1))
        next_up, next_down = arm.psi(s + 0.5, z_up), arm.psi(s - 0.5, z_down)
        spread = (x_up - x_up[torch.randperm(len(x_up))]).norm(dim=-1).mean()
    predicted = (pred_up - pred_down).norm(dim=-1).mean() / spread
    encoded = (next_up - next_down).norm(dim=-1).mean() / spread
    return float(predicted), float(encoded)


def test_task_aware_arm_keeps_apart_successors_that_a_task_agnostic_one_aliases(trained, data):
    aware, _, agnostic, _ = trained
    aware_pred, aware_next = _separations(aware, data)
    agnostic_pred, agnostic_next = _separations(agnostic, data)
    assert agnostic_pred < 1e-6  # z = 0: a single prediction for both tasks' successors
    assert aware_pred > 0.5
    # Trained to fit both tasks with one prediction, the task-agnostic encoder pulls the two true
    # successors together; the task-aware one keeps them apart.
    assert aware_next > 1.5 * agnostic_next
