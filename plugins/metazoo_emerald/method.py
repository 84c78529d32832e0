"""EMERALD as a metazoo method: offline ARM training, then a policy on the frozen x_t = psi(s_t, z_t)."""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv

from metazoo.datasets import TransitionDataset, collect_random
from metazoo.envs import ARMObservation
from metazoo.errors import TrainingDivergedError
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
        """Train the ARM on ``data`` for ``config.epochs`` epochs; one dict of mean losses per epoch."""
        c = self.config
        rng = np.random.default_rng(self.seed)
        started = time.monotonic()
        history: list[dict[str, float]] = []
        task_label = "arm"
        progress = ctx.progress if ctx else None
        if progress is not None:
            progress.start(task_label, total=c.epochs, unit="epochs")
        self.arm.train()
        for epoch in range(c.epochs):
            sums: dict[str, float] = {}
            batches = data.batches(c.batch_size, rng, length=c.history_length, mix_tasks=c.mix_tasks)
            n = 0
            for batch in batches:
                losses = self.arm.losses(batch)
                if not torch.isfinite(losses["total"]):
                    raise TrainingDivergedError(
                        f"EMERALD ARM loss became {losses['total'].item()} at epoch {epoch}; lower "
                        "method.learning_rate or method.beta"
                    )
                self.optimizer.zero_grad()
                losses["total"].backward()
                self.optimizer.step()
                for k, v in losses.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                n += 1
            means = {k: v / max(n, 1) for k, v in sums.items()}
            history.append(means)
            if ctx is not None and ctx.log is not None:
                ctx.log({"phase": "arm", "epoch": epoch, **{f"arm/{k}": v for k, v in means.items()}})
            if progress is not None:
                progress.update(task_label, epoch + 1, loss=means.get("total", float("nan")))
            if c.max_minutes and time.monotonic() - started > 60 * c.max_minutes:
                break
        if progress is not None:
            progress.finish(task_label)
        self.arm.eval().requires_grad_(False)  # frozen for policy learning
        return history

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return ARMObservation(venv, self.arm, self.spec, length=self.config.history_length, reset_on="trial")

    def state_dict(self) -> dict[str, Any]:
        return {"arm": self.arm.state_dict(), "optimizer": self.optimizer.state_dict(),
                "pretrained": self.pretrained}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.arm.load_state_dict(state["arm"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.pretrained = bool(state["pretrained"])
        if self.pretrained:
            self.arm.eval().requires_grad_(False)
