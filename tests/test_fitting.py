"""The shared offline fitting loop: steps, divergence, early stopping, time limit, progress and log."""

from __future__ import annotations

import pytest
import torch

from metazoo import fitting
from metazoo.errors import TrainingDivergedError
from metazoo.fitting import Fit, train_epoch


class Recorder:
    """A progress stand-in that records every call."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def start(self, label, total, unit="steps"):
        self.calls.append(("start", label, total, unit))

    def update(self, label, done, **figures):
        self.calls.append(("update", label, done, figures))

    def finish(self, label, **figures):
        self.calls.append(("finish", label))


def quadratic(target: float = 3.0):
    """A one-weight model whose loss is (w - target)^2 on every batch."""
    model = torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        model.weight.fill_(0.0)

    def loss_fn(batch):
        loss = ((model.weight - target) ** 2).sum()
        return {"total": loss, "half": loss / 2}

    return model, loss_fn


def test_one_step_per_batch_and_mean_losses():
    model, loss_fn = quadratic()
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    means = train_epoch(loss_fn, opt, range(2), on_diverged=lambda v: TrainingDivergedError(str(v)))
    # w: 0 -> 0.6 -> 1.08; losses 9 and 5.76
    assert model.weight.item() == pytest.approx(1.08)
    assert means == pytest.approx({"total": (9 + 5.76) / 2, "half": (9 + 5.76) / 4})


def test_every_optimiser_steps_on_one_backward():
    a, b = torch.nn.Parameter(torch.zeros(1)), torch.nn.Parameter(torch.zeros(1))
    opts = [torch.optim.SGD([a], lr=0.5), torch.optim.SGD([b], lr=0.1)]
    train_epoch(lambda _: {"total": ((a - 1) ** 2 + (b - 1) ** 2).sum()}, opts, [None],
                on_diverged=lambda v: TrainingDivergedError(str(v)))
    assert (a.item(), b.item()) == pytest.approx((1.0, 0.2))


def test_nan_raises_before_any_weight_changes():
    model, loss_fn = quadratic()
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    fit = Fit("arm", epochs=5, diverged="toy loss", fix="lower method.learning_rate")

    def batches(epoch):
        return [None] if epoch < 2 else [float("nan")]

    def nan_at_epoch_two(batch):
        out = loss_fn(batch)
        return {**out, "total": out["total"] * batch} if batch is not None else out

    before_epoch_two = []
    with pytest.raises(TrainingDivergedError, match=r"^toy loss became nan at epoch 2; lower method.learning_rate$"):
        fit.run(nan_at_epoch_two, opt, batches, log=lambda r: before_epoch_two.append(model.weight.item()))
    assert model.weight.item() == pytest.approx(before_epoch_two[-1])


def test_log_and_progress_name_every_epoch():
    model, loss_fn = quadratic()
    records, progress = [], Recorder()
    fit = Fit("ep", epochs=3, diverged="x", fix="y", label="ep probe", unit="iterations", show=("half", "gain"))
    history = fit.run(loss_fn, torch.optim.SGD(model.parameters(), lr=0.1), lambda _: [None],
                      progress=progress, log=records.append)
    assert [r["iteration"] for r in records] == [0, 1, 2]
    assert records[0]["phase"] == "ep" and records[0]["ep/total"] == history[0]["total"] == pytest.approx(9.0)
    assert progress.calls[0] == ("start", "ep probe", 3, "iterations")
    assert [c[2] for c in progress.calls[1:-1]] == [1, 2, 3]
    assert progress.calls[1][3] == {"gain": pytest.approx(4.5)}
    assert progress.calls[-1] == ("finish", "ep probe")


def test_max_minutes_stops_after_the_epoch_that_passes_the_limit(monkeypatch):
    clock = iter(range(0, 10_000, 40))  # 40 s per call to the clock
    monkeypatch.setattr(fitting.time, "monotonic", lambda: next(clock))
    model, loss_fn = quadratic()
    history = Fit("arm", epochs=100, diverged="x", fix="y", max_minutes=1.5).run(
        loss_fn, torch.optim.SGD(model.parameters(), lr=0.01), lambda _: [None])
    assert len(history) == 3  # ends at 40, 80, 120 s after the start: the third is past 90 s


def test_early_stopping_stops_and_restores_the_best_weights():
    model, loss_fn = quadratic(target=3.0)
    opt = torch.optim.SGD(model.parameters(), lr=0.25)  # w: 0, 1.5, 2.25, 2.625, ... towards 3
    weights = []

    def validate():  # held-out optimum at 1.5: best after the first epoch, worse afterwards
        weights.append(model.weight.item())
        return (model.weight.item() - 1.5) ** 2

    history = Fit("arm", epochs=50, diverged="x", fix="y", patience=2).run(
        loss_fn, opt, lambda _: [None], validate=validate, model=model)
    assert len(history) == 3  # best at epoch 0, then two epochs without improvement
    assert [h["validation"] for h in history] == pytest.approx([0.0, 0.5625, 1.265625])
    assert model.weight.item() == pytest.approx(weights[0]) == pytest.approx(1.5)


def test_early_stopping_is_off_by_default():
    model, loss_fn = quadratic()
    calls = []
    history = Fit("arm", epochs=4, diverged="x", fix="y").run(
        loss_fn, torch.optim.SGD(model.parameters(), lr=0.25), lambda _: [None],
        validate=lambda: calls.append(1) or 0.0, model=model)
    assert len(history) == 4 and not calls and "validation" not in history[0]


def test_early_stopping_needs_the_model():
    model, loss_fn = quadratic()
    with pytest.raises(ValueError, match="pass the model"):
        Fit("arm", epochs=2, diverged="x", fix="y", patience=1).run(
            loss_fn, torch.optim.SGD(model.parameters(), lr=0.1), lambda _: [None], validate=lambda: 0.0)
