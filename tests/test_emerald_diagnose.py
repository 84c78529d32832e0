"""The ARM-only side of ``metazoo_emerald.diagnose``: the task probe, the data's task signal, the update
count and ``--fit``."""

from __future__ import annotations

import numpy as np
import pytest
from metazoo_emerald.config import EmeraldConfig
from metazoo_emerald.diagnose import (
    linear_task_signal,
    main,
    mlp_state_r2,
    state_r2,
    task_probe,
    task_values,
    verdict,
)
from metazoo_emerald.method import Emerald

from metazoo.apps.testing import fake_dataset

TASKS = np.repeat(np.arange(6), 100)
MASS = np.linspace(0.5, 1.5, 6)


def test_task_probe_scores_a_parameter_on_tasks_it_never_saw():
    rng = np.random.default_rng(0)
    noise = rng.normal(size=(len(TASKS), 3))
    encodes = np.c_[MASS[TASKS] + 0.01 * noise[:, 0], noise[:, 1:]]
    blind = noise
    assert task_probe(encodes, TASKS, {"mass": MASS})["mass"]["linear"] > 0.99
    # a z that tells the tasks apart without ordering them by mass: no read-out generalises to a new task
    separates = np.c_[rng.permutation(6)[TASKS] + 0.01 * noise[:, 0], noise[:, 1:]]
    assert task_probe(separates, TASKS, {"mass": MASS})["mass"]["linear"] < 0.5
    assert task_probe(blind, TASKS, {"mass": MASS})["mass"]["quadratic"] < 0.1


def test_linear_task_signal_is_the_gain_of_per_task_affine_models():
    data = fake_dataset(steps=600)
    data.task = TASKS.copy()
    rng = np.random.default_rng(1)
    data.obs = rng.normal(size=data.obs.shape).astype(np.float32)
    gain = MASS[TASKS][:, None]
    data.next_obs = (gain * data.obs).astype(np.float32)  # s' = m s: exact per task, not pooled
    signal = linear_task_signal(data)
    assert signal["per_task"] < 1e-8 < 0.01 < signal["pooled"]
    data.next_obs = (2 * data.obs + 1).astype(np.float32)  # the same affine map in every task
    signal = linear_task_signal(data)
    assert signal["pooled"] == pytest.approx(signal["per_task"], abs=1e-8)


@pytest.mark.filterwarnings("ignore")
def test_fit_mode_fits_an_arm_alone_and_counts_its_updates(capsys):
    settings = ["method.offline_steps=300", "method.epochs=2", "method.history_length=10", "method.batch_size=64",
                "method.offline_tasks=3"]
    argv = ["--fit", "--tasks", "3", "--steps", "300", "--min-history", "5", "--agnostic", "--mlp"]
    assert main(argv + [arg for s in settings for arg in ("--set", s)]) == 0
    out = capsys.readouterr().out
    assert "ARM fit pendulum cpu seed 0" in out
    updates = int(out.split("offline steps, ")[1].split(" updates")[0])
    assert "300 offline steps" in out and 8 <= updates <= 10  # 3 x 100 samples in groups of 8: 39 groups, 5 batches
    assert "task probe, length from z" in out and "task probe, mass from z" in out
    assert "task-agnostic (z = 0)" in out and "verdict:" in out
    assert "R2(s | x), MLP read-out, held out:" in out and "R2 1.00, MLP read-out" in out  # Pendulum: kept


def test_fit_mode_and_run_directories_exclude_each_other(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--fit", str(tmp_path)])
    with pytest.raises(SystemExit):
        main([])


def test_arm_updates_are_counted_reported_and_checkpointed():
    data = fake_dataset(steps=200)
    data.task = np.arange(data.size) // 100
    data.start = (np.arange(data.size) // 50) * 50
    config = EmeraldConfig(history_length=5, epochs=3, batch_size=40, context_groups=2, hidden_dim=8)
    method = Emerald(config, spec=data.spec, seed=0)
    history = method.fit(data)
    batches = sum(1 for _ in data.batches(40, np.random.default_rng(0), length=5, context="task", groups=2))
    assert len(history) == 3 and method.updates == method.summary()["arm_updates"] == 3 * batches
    restored = Emerald(config, spec=data.spec, seed=0)
    restored.load_state_dict(method.state_dict())
    assert restored.updates == method.updates
    old = {k: v for k, v in method.state_dict().items() if k != "updates"}  # a checkpoint from before the count
    restored.load_state_dict(old)
    assert restored.updates == 0


def test_task_values_are_the_numeric_parameters_by_task_id():
    data = fake_dataset(steps=20)
    values = task_values(data)
    assert list(values) == ["target"]
    assert values["target"].tolist() == [t.values["target"] for t in data.tasks]
    data.tasks = ()
    assert task_values(data) == {}


@pytest.mark.filterwarnings("ignore")
def test_context_noise_is_what_the_context_alone_moves_x_by():
    from metazoo_emerald.diagnose import diagnose_arm, fit_arm, fresh_data

    settings = ["method.offline_steps=300", "method.epochs=1", "method.history_length=10", "method.batch_size=64",
                "method.offline_tasks=3"]
    noise = {}
    for aware in (True, False):
        fit = fit_arm(family="pendulum", preset="cpu", seed=0, overrides=[*settings, f"method.task_aware={aware}"])
        data = fresh_data(fit.sampler, fit.sampler.task_sets()["train"], fit.spec, tasks=3, steps=300, seed=1)
        noise[aware] = diagnose_arm(fit.method.arm, data, min_history=5, samples=100)["x_context_noise"]
    assert noise[False] == 0.0  # z = 0: another window of the task leaves x as it is
    assert 0.0 < noise[True] < 1.0


def test_mlp_read_out_recovers_what_the_linear_one_misses_and_only_what_x_holds():
    rng = np.random.default_rng(0)
    state = rng.uniform(-3, 3, size=(1200, 2))
    x = np.c_[np.cos(state[:, 0]), np.sin(state[:, 0]), rng.normal(size=len(state))]  # s0 as an angle; no s1
    linear = state_r2(x, state)
    mlp = mlp_state_r2(x, state, np.arange(len(state)), seed=0)
    assert linear[0] < 0.8 < 0.95 < mlp[0]  # s0 is in x, but not as an affine function of it
    assert mlp[1] < 0.1 and linear[1] < 0.1  # s1 is not in x at all: the held-out half says so
    assert mlp_state_r2(x, state, np.arange(len(state)), seed=0) == pytest.approx(mlp)  # the seed fixes the read-out


def test_verdict_names_the_read_out_it_judges_by():
    losses = {name: {"model": 1.0} for name in ("own", "last row shuffled", "other task")}
    report = {"r2": [0.5, 1.0], "snr": 0.1, "losses": losses}
    assert "worst R2 0.50 < 0.95" in verdict(report)
    assert "worst R2 0.97, MLP read-out" in verdict({**report, "r2_mlp": [0.97, 0.99]})
