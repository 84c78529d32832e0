"""The offline model-fitting loop shared by every method that trains a model before policy learning.

A method describes one fit with a ``Fit`` (its name, epoch count, time limit, what to say when the loss
diverges, optional early stopping) and hands ``Fit.run`` three things: a loss function over a batch,
the optimiser(s), and a function that yields one epoch's batches. The loop does the rest, the same way
for every method: minibatch steps, the NaN check, per-epoch mean losses, progress, the metrics log, the
time limit and early stopping. ``train_epoch`` is the inner step on its own, for models trained in
short bursts during policy learning (one "epoch" per call).

    fit = Fit("arm", epochs=30, diverged="ARM loss", fix="lower method.learning_rate")
    history = fit.run(arm.losses, optimizer, lambda epoch: data.batches(256, rng, length=8), progress=p, log=log)
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from metazoo.errors import TrainingDivergedError

Batch = Any
LossFn = Callable[[Batch], Mapping[str, torch.Tensor]]
Optimizers = torch.optim.Optimizer | Sequence[torch.optim.Optimizer]


def train_epoch(loss_fn: LossFn, optimizers: Optimizers, batches: Iterable[Batch], *,
                on_diverged: Callable[[float], TrainingDivergedError]) -> dict[str, float]:
    """One gradient step per batch on ``loss_fn(batch)["total"]``; the mean of every loss term.

    Every optimiser steps on the same backward pass, so a loss that sums the objectives of several
    parameter sets (each with its own optimiser) trains all of them at once. A non-finite total raises
    ``on_diverged(value)`` before any weight changes.
    """
    optimizers = [optimizers] if isinstance(optimizers, torch.optim.Optimizer) else list(optimizers)
    sums: dict[str, float] = {}
    n = 0
    for batch in batches:
        losses = loss_fn(batch)
        total = losses["total"]
        if not torch.isfinite(total):
            raise on_diverged(float(total.detach()))
        for opt in optimizers:
            opt.zero_grad()
        total.backward()
        for opt in optimizers:
            opt.step()
        for key, value in losses.items():
            sums[key] = sums.get(key, 0.0) + float(value.detach())
        n += 1
    return {key: value / max(n, 1) for key, value in sums.items()}


@dataclass
class Fit:
    """How one offline fit runs and reports.

    ``name`` is the metrics phase and key prefix (``{"phase": name, "epoch": i, "name/total": ...}``);
    ``label`` the progress bar (default ``name``); ``unit`` what one pass is called ("epochs",
    "iterations"); ``show`` the (loss term, name) the progress line prints. On a non-finite loss the
    message reads ``"{diverged} became nan at epoch 3; {fix}"``.
    ``max_minutes`` > 0 stops after the first epoch that ends past the limit.

    Early stopping (off unless ``patience`` > 0 and ``run`` gets a ``validate`` function): after every
    epoch ``validate()`` scores the model on held-out data (lower is better); after ``patience`` epochs
    without an improvement of more than ``min_delta`` the fit stops, and the weights of ``model`` are
    set back to those of the best epoch.
    """

    name: str
    epochs: int
    diverged: str
    fix: str
    max_minutes: float = 0.0
    label: str = ""
    unit: str = "epochs"
    show: tuple[str, str] = ("total", "loss")
    patience: int = 0
    min_delta: float = 0.0

    @property
    def index_key(self) -> str:
        """The metrics key of the pass counter: "epoch" for unit "epochs"."""
        return self.unit.removesuffix("s")

    def diverged_error(self, value: float, epoch: int) -> TrainingDivergedError:
        return TrainingDivergedError(f"{self.diverged} became {value} at {self.index_key} {epoch}; {self.fix}")

    def run(self, loss_fn: LossFn, optimizers: Optimizers, batches: Callable[[int], Iterable[Batch]], *,
            progress: Any = None, log: Callable[[dict[str, Any]], None] | None = None,
            validate: Callable[[], float] | None = None,
            model: torch.nn.Module | None = None) -> list[dict[str, float]]:
        """Train for ``epochs`` passes of ``batches(epoch)``; one dict of mean losses per pass.

        With early stopping on, each dict also holds ``"validation"``, and ``model`` is required.
        """
        stopping = self.patience > 0 and validate is not None
        if stopping and model is None:
            raise ValueError("early stopping restores the best weights: pass the model to Fit.run")
        label = self.label or self.name
        if progress is not None:
            progress.start(label, total=self.epochs, unit=self.unit)
        started, history = time.monotonic(), []
        best, best_state, waited = math.inf, None, 0
        for epoch in range(self.epochs):
            means = train_epoch(loss_fn, optimizers, batches(epoch),
                                on_diverged=lambda value, e=epoch: self.diverged_error(value, e))
            if stopping:
                with torch.no_grad():
                    means["validation"] = float(validate())
            history.append(means)
            if log is not None:
                log({"phase": self.name, self.index_key: epoch, **{f"{self.name}/{k}": v for k, v in means.items()}})
            if progress is not None:
                key, shown_as = self.show
                progress.update(label, epoch + 1, **{shown_as: means.get(key, float("nan"))})
            if stopping:
                if means["validation"] < best - self.min_delta:
                    best, best_state, waited = means["validation"], copy.deepcopy(model.state_dict()), 0
                else:
                    waited += 1
                    if waited >= self.patience:
                        break
            if self.max_minutes and time.monotonic() - started > 60 * self.max_minutes:
                break
        if best_state is not None:
            model.load_state_dict(best_state)
        if progress is not None:
            progress.finish(label)
        return history
