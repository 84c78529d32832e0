"""CaDM (PPO / SAC): a context encoder pretrained with CaDM's dynamics losses, frozen; the policy sees [s, c]."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv

from metazoo.datasets import TransitionDataset, collect_random
from metazoo.envs import ARMObservation
from metazoo.fitting import Fit
from metazoo.history import encode_actions, gather_windows
from metazoo.interfaces import EnvSpec, Method, PretrainContext
from metazoo_cadm.config import CadmConfig
from metazoo_cadm.networks import CadmARM


class ModelData:
    """CaDM's training samples from a flat dataset: for a start index i, the K (delta s, a) pairs before i
    (same episode, past only) and the M transitions i, ..., i+M-1 that one context must predict."""

    def __init__(self, data: TransitionDataset, history: int, future: int) -> None:
        self.data = data
        self.history, self.future = history, future
        self.actions = encode_actions(data.actions, data.spec)
        self.pairs = np.concatenate([data.next_obs - data.obs, self.actions], axis=1).astype(np.float32)

    def batch(self, index: np.ndarray) -> dict[str, torch.Tensor]:
        """Tensors for start indices of any shape S: pairs (S, K, o+a), transitions (S, M, ...)."""
        d, flat = self.data, index.reshape(-1)
        pairs, mask = gather_windows(self.pairs, flat, d.start[flat], self.history)
        future = flat[:, None] + np.arange(self.future)[None, :]
        inside = future < d.size
        future = np.minimum(future, d.size - 1)
        valid = (inside & (d.start[future] == d.start[flat][:, None])).astype(np.float32)
        shape = index.shape
        out = {"pairs": pairs, "pairs_mask": mask, "obs": d.obs[future], "next_obs": d.next_obs[future],
               "actions": self.actions[future], "future_mask": valid}
        return {k: torch.as_tensor(v, dtype=torch.float32).reshape(*shape, *v.shape[1:]) for k, v in out.items()}


class Cadm(Method):
    """CaDM (Lee et al., 2020), model-free variant: context encoder pretrained offline, then frozen."""

    name = "cadm"
    config_model = CadmConfig
    config: CadmConfig

    def __init__(self, config: CadmConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        torch.manual_seed(seed)
        self.arm = CadmARM(config, spec=spec)
        self.optimizer = torch.optim.Adam(self.arm.parameters(), lr=config.learning_rate)
        self.pretrained = False

    def pretrain(self, ctx: PretrainContext) -> int:
        if self.pretrained:
            return 0
        c = self.config
        data = collect_random(ctx.sampler, ctx.draw_tasks(c.offline_tasks), min(c.offline_steps, ctx.budget),
                              self.spec, seed=ctx.seed, progress=ctx.progress)
        self.fit(data, ctx)
        return data.size

    def fit(self, data: TransitionDataset, ctx: PretrainContext | None = None) -> list[dict[str, float]]:
        """Train encoder and dynamics models for ``config.epochs`` epochs; returns mean losses per epoch.

        Each ensemble member draws its own minibatch indices with replacement (CaDM bootstraps each member).
        """
        c = self.config
        rng = np.random.default_rng(self.seed)
        samples = ModelData(data, c.history_length, c.future_length)
        self.arm.set_normalisation(torch.as_tensor(data.obs), torch.as_tensor(samples.actions),
                                   torch.as_tensor(data.next_obs))
        steps = max(1, data.size // c.batch_size)
        fit = Fit("cadm", epochs=c.epochs, diverged="CaDM model loss", fix="lower method.learning_rate",
                  max_minutes=c.max_minutes, label="cadm model")
        self.arm.train()
        history = fit.run(self.arm.losses, self.optimizer,
                          lambda _: (samples.batch(rng.integers(data.size, size=(c.ensemble_size, c.batch_size)))
                                     for _ in range(steps)),
                          progress=ctx.progress if ctx else None, log=ctx.log if ctx else None)
        self._freeze()
        return history

    def _freeze(self) -> None:
        self.pretrained = True
        self.arm.eval().requires_grad_(False)  # frozen for policy learning

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return ARMObservation(venv, self.arm, self.spec, length=self.config.history_length, reset_on="episode")

    def state_dict(self) -> dict[str, Any]:
        return {"arm": self.arm.state_dict(), "optimizer": self.optimizer.state_dict(), "pretrained": self.pretrained}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.arm.load_state_dict(state["arm"])
        self.optimizer.load_state_dict(state["optimizer"])
        if state["pretrained"]:
            self._freeze()
