"""EMERALD as a metazoo method: offline ARM training, then a policy on the frozen x_t = psi(s_t, z_t)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv

from metazoo.datasets import TransitionDataset, collect_random
from metazoo.envs import ARMObservation
from metazoo.errors import MetazooError
from metazoo.fitting import Fit
from metazoo.interfaces import EnvSpec, Method, PretrainContext
from metazoo_emerald.config import EmeraldConfig
from metazoo_emerald.networks import EmeraldARM


class Emerald(Method):
    """EMERALD (the paper): a task-aware ARM trained offline on random-policy data, then frozen."""

    name = "emerald"
    config_model = EmeraldConfig
    config: EmeraldConfig

    def __init__(self, config: EmeraldConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        self.arm = EmeraldARM(config, spec=spec)
        self.optimizer = torch.optim.Adam(self.arm.parameters(), lr=config.learning_rate,
                                          weight_decay=config.weight_decay)
        self.pretrained = False
        self.updates = 0
        self.x_stats: tuple[torch.Tensor, torch.Tensor] | None = None  # x's (mean, std) on the offline data

    def pretrain(self, ctx: PretrainContext) -> int:
        if self.pretrained:
            return 0
        c = self.config
        data = collect_random(ctx.sampler, ctx.draw_tasks(c.offline_tasks), min(c.offline_steps, ctx.budget),
                              self.spec, seed=ctx.seed, progress=ctx.progress)
        self.fit(data, ctx)
        self.pretrained = True
        return data.size

    def fit(self, data: TransitionDataset, ctx: PretrainContext | None = None) -> list[dict[str, float]]:
        """Train the ARM on ``data`` for ``config.epochs`` epochs; one dict of mean losses per epoch.

        The input statistics come from ``data`` first; then minibatches follow ``config.context``.
        """
        c = self.config
        rng = np.random.default_rng(self.seed)
        self.arm.set_normalisation(torch.as_tensor(data.obs), torch.as_tensor(data.rows()))
        fit = Fit("arm", epochs=c.epochs, diverged="EMERALD ARM loss",
                  fix="lower method.learning_rate or method.beta", max_minutes=c.max_minutes)
        self.arm.train()
        history = fit.run(self.arm.losses, self.optimizer, lambda _: self._counted(
                              data.batches(c.batch_size, rng, length=c.history_length, mix_tasks=c.mix_tasks,
                                           context=c.context, groups=c.context_groups)),
                          progress=ctx.progress if ctx else None, log=ctx.log if ctx else None)
        self.arm.eval().requires_grad_(False)  # frozen for policy learning
        self.x_stats = self._x_stats(data)
        return history

    @torch.no_grad()
    def _x_stats(self, data: TransitionDataset, chunk: int = 1024) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-coordinate mean and std of x over ``data``, each sample under its own trailing window (as
        the policy sees it)."""
        xs = []
        for start in range(0, data.size, chunk):
            b = data.batch(np.arange(start, min(start + chunk, data.size)), self.config.history_length)
            xs.append(self.arm.represent(b["obs"], b["window"], b["mask"]))
        x = torch.cat(xs)
        return x.mean(0), x.std(0).clamp(min=1e-6)

    def _counted(self, batches: Iterator[dict[str, torch.Tensor]]) -> Iterator[dict[str, torch.Tensor]]:
        """``batches``, counting each one handed to the fitting loop as an ARM update."""
        for batch in batches:
            self.updates += 1
            yield batch

    def summary(self) -> dict[str, Any]:
        """The number of ARM gradient steps taken."""
        return {"arm_updates": self.updates}

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        standardise = None
        if self.config.policy_input == "standardised":
            if self.x_stats is None:
                raise MetazooError("method.policy_input=standardised needs x's statistics from the ARM fit, which "
                                   "this checkpoint predates; use method.policy_input=raw or train a new run")
            standardise = self.x_stats
        return ARMObservation(venv, self.arm, self.spec, length=self.config.history_length, reset_on="trial",
                              standardise=standardise)

    def state_dict(self) -> dict[str, Any]:
        return {"arm": self.arm.state_dict(), "optimizer": self.optimizer.state_dict(),
                "pretrained": self.pretrained, "updates": self.updates, "x_stats": self.x_stats}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.arm.load_state_dict(state["arm"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.pretrained = bool(state["pretrained"])
        self.updates = int(state.get("updates", 0))  # checkpoints written before the count have none
        self.x_stats = state.get("x_stats")  # nor before x's statistics
        if self.pretrained:
            self.arm.eval().requires_grad_(False)
