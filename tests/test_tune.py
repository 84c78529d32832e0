"""``metazoo tune``: the shared grid, one evaluation per cell across workers, kill-and-resume, the validation split."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import optuna
import pytest
import sqlalchemy.exc
import yaml
from metazoo_classic.sampler import CartPoleSampler, PendulumSampler

from metazoo import cli, hookimpl, plugins
from metazoo.apps.tune import (
    SHARED_SPACE,
    SKIPPED,
    VALIDATION,
    TuneSpec,
    cell_key,
    cells,
    open_study,
    prepare,
    search_space,
    study_setup,
    tune,
    validation_split,
    verdict,
)
from metazoo.errors import ConfigError
from metazoo.experiment import task_set_hashes

TINY = ["experiment.total_steps=64", "experiment.eval_every=64", "experiment.eval_episodes=1", "agent.n_envs=1",
        "agent.n_steps=32", "agent.batch_size=32", "agent.n_epochs=1"]


def tiny_spec(out: Path, **kw) -> TuneSpec:
    base = {"method": "none", "agent": "ppo", "family": "cartpole", "overrides": list(TINY), "seeds": 1,
            "out": str(out), "quiet": True, "heartbeat": 1, "plots": False}
    return TuneSpec(**{**base, **kw})


def load(spec: TuneSpec) -> optuna.Study:
    spec = prepare(spec)
    return optuna.load_study(study_name=spec.study_name, storage=spec.storage)


def evaluated_cells(study: optuna.Study) -> Counter:
    """How many trials of each cell finished with a result (complete or pruned)."""
    return Counter(cell_key(t.params) for t in study.get_trials() if t.state.name in ("COMPLETE", "PRUNED"))


def trained_cells(out: Path) -> Counter:
    """How many trial runs of each cell trained to the end (a results.json), read from the run dirs."""
    found = Counter()
    for results in (out / "trials").glob("trial-*/seed-*/results.json"):
        agent = yaml.safe_load((results.parent / "config.yaml").read_text())["agent"]
        found[cell_key({"agent.gamma": agent["gamma"], "agent.learning_rate": agent["learning_rate"]})] += 1
    return found


def assert_each_cell_once(study: optuna.Study, out: Path, killed: dict | None = None) -> None:
    """Each cell evaluated once; trained to the end once, but for a killed trial's cell, whose run may have
    finished just before the kill and is then trained again by its retry."""
    every = {cell_key(c) for c in cells(SHARED_SPACE)}
    done = evaluated_cells(study)
    assert set(done) == every and set(done.values()) == {1}
    trained = trained_cells(out)
    if killed is not None:
        trained[cell_key(killed)] = min(trained[cell_key(killed)], 1)
    assert set(trained) <= every and max(trained.values()) == 1  # pruned runs stop before results.json
    assert len(trained) >= sum(t.state.name == "COMPLETE" for t in study.get_trials())


# --- protocol -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("sampler_cls", [CartPoleSampler, PendulumSampler])
def test_validation_tasks_are_disjoint_from_training_and_test_tasks(sampler_cls):
    sets = sampler_cls(sampler_cls.config_model(), seed=0).task_sets()
    split = validation_split(sets, 0.2)
    assert set(split) == {"train", VALIDATION}
    train = {t.id for d in split["train"] for t in d.tasks}
    val = {t.id for d in split[VALIDATION] for t in d.tasks}
    tests = {t.id for regime in ("moderate", "extreme") for d in sets[regime] for t in d.tasks}
    original = [t.id for d in sets["train"] for t in d.tasks]
    assert not train & val and not val & tests and not train & tests
    assert train | val == set(original) and len(val) == round(0.2 * len(original))
    assert validation_split(sets, 0.2) == split  # the same split for every trial and seed


def test_validation_never_draws_a_task_that_is_also_a_test_task():
    sets = CartPoleSampler(CartPoleSampler.config_model(), seed=0).task_sets()
    shared = sets["train"][0].tasks[:40]
    from metazoo.interfaces import TaskDistribution

    leaky = {**sets, "moderate": (TaskDistribution(name="leak", tasks=shared),)}
    split = validation_split(leaky, 0.2)
    assert not {t.id for t in split[VALIDATION][0].tasks} & {t.id for t in shared}
    with pytest.raises(ConfigError, match="validation-fraction"):
        validation_split(sets, 1.0)


class _ExtraAxis:
    @hookimpl
    def tune_search_space(self, method, space):
        return {"agent.ent_coef": [0.0, 0.01]} if method == "none" else None


class _BadAxis:
    @hookimpl
    def tune_search_space(self, space):
        return {"agent.gamma": [0.5]}


def test_shared_grid_is_the_default_and_plugins_extend_it_only_when_asked():
    plugins.register_plugin(_ExtraAxis(), "extra-axis")
    try:
        assert search_space("none", "ppo", "cartpole")[0] == SHARED_SPACE
        space, sources = search_space("none", "ppo", "cartpole", extended=True)
        assert space == {**SHARED_SPACE, "agent.ent_coef": [0.0, 0.01]} and len(cells(space)) == 18
        assert sources["agent.ent_coef"] == "plugin extra-axis" and sources["agent.gamma"].startswith("shared")
        assert search_space("emerald", "sac", "pendulum", extended=True)[0] == SHARED_SPACE
    finally:
        plugins.unregister_plugin("extra-axis")
    plugins.register_plugin(_BadAxis(), "bad-axis")
    try:
        with pytest.raises(ConfigError, match="only add new axes"):
            search_space("none", "ppo", "cartpole", extended=True)
    finally:
        plugins.unregister_plugin("bad-axis")


def test_bad_storage_and_changed_settings_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="neither an RDB URL"):
        open_study(prepare(tiny_spec(tmp_path, storage="nowhere")), {})
    spec = prepare(tiny_spec(tmp_path))
    space, record = study_setup(spec)
    open_study(spec, record)
    other = prepare(tiny_spec(tmp_path, seeds=2))
    with pytest.raises(ConfigError, match="was run with seeds 1"):
        open_study(other, study_setup(other)[1])


# --- running the grid ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid3(tmp_path_factory):
    """The 9-cell grid run by 3 worker processes on one SQLite storage."""
    out = tmp_path_factory.mktemp("grid3")
    spec = tiny_spec(out, workers=3, plots=True)
    summary = tune(spec)
    return spec, out, summary


def test_three_workers_evaluate_each_cell_exactly_once(grid3):
    spec, out, summary = grid3
    assert summary["cells_done"] == 9 and summary["space_name"] == "shared"
    assert_each_cell_once(load(spec), out)


def test_grid_exports_best_config_table_and_plots_and_train_runs_from_it(grid3, tmp_path):
    spec, out, summary = grid3
    study = load(spec)
    best = study.best_trial
    assert summary["best"]["params"] == best.params and summary["best"]["value"] == pytest.approx(best.value)
    rows = (out / "trials.csv").read_text().splitlines()
    assert rows[0].startswith("trial,state,agent.gamma,agent.learning_rate,value")
    assert len(rows) == 1 + len(study.trials)
    for name in ("optimization_history", "slice", "contour", "timeline"):
        assert (out / "plots" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    config = yaml.safe_load((out / "best.yaml").read_text())
    assert config["agent"]["gamma"] == best.params["agent.gamma"]
    assert config["agent"]["learning_rate"] == best.params["agent.learning_rate"]
    run = tmp_path / "run"
    assert cli.main(["train", "--config", str(out / "best.yaml"), "--run-dir", str(run), "--quiet"]) == 0
    trained = yaml.safe_load((run / "config.yaml").read_text())
    assert trained["agent"] == config["agent"] and trained["experiment"]["total_steps"] == 64
    assert set(json.loads((run / "results.json").read_text())["regimes"]) == {"train", "moderate", "extreme"}


def test_trials_train_on_the_split_and_are_scored_on_validation_only(grid3):
    spec, out, _ = grid3
    sets = CartPoleSampler(CartPoleSampler.config_model(), seed=0).task_sets()
    split = validation_split(sets, spec.validation_fraction)
    val = {t.id for d in split[VALIDATION] for t in d.tasks}
    runs = sorted((out / "trials").glob("trial-*/seed-0/results.json"))
    assert runs
    for results_path in runs:
        provenance = json.loads((results_path.parent / "provenance.json").read_text())
        assert provenance["task_sets"] == task_set_hashes(split)  # trained on the split, not on all of "train"
        results = json.loads(results_path.read_text())
        assert set(results["regimes"]) == {"train", VALIDATION}  # never the test regimes
        assert set(results["regimes"][VALIDATION]["envs"]["train"]["tasks"]) <= val


def test_a_drawn_cell_that_is_taken_is_skipped_and_max_trials_caps_the_study(tmp_path):
    spec = prepare(tiny_spec(tmp_path, max_trials=2))
    space, record = study_setup(spec)
    study = open_study(spec, record)
    first = cells(space)[4]
    study.enqueue_trial(first)
    study.enqueue_trial(first)  # as if two workers had drawn the same cell
    tune(spec)
    trials = study.get_trials()
    assert trials[1].user_attrs[SKIPPED] == "duplicate" and not (tmp_path / "trials" / "trial-0001").exists()
    done = evaluated_cells(study)
    assert len(done) == 2 and set(done.values()) == {1} and done[cell_key(first)] == 1
    free = next(cell_key(c) for c in cells(space) if cell_key(c) not in done)
    assert verdict(study, 100, free, space, cap=2) == "max_trials"
    assert verdict(study, 100, free, space, cap=9) == "run"
    assert verdict(study, 100, cell_key(first), space, cap=9) == "duplicate"
    tune(prepare(tiny_spec(tmp_path, max_trials=2)))  # resuming a capped study evaluates nothing more
    assert evaluated_cells(study) == done


def test_killed_worker_loses_no_completed_trial_and_the_study_finishes(tmp_path):
    spec = prepare(tiny_spec(tmp_path, overrides=[*TINY, "experiment.total_steps=128", "experiment.eval_every=1000"]))
    args = ["--method", "none", "--agent", "ppo", "--family", "cartpole", "--seeds", "1", "--out", str(tmp_path),
            "--heartbeat", "1", "--no-plots", "--quiet", *[a for o in spec.overrides for a in ("--set", o)]]
    def start() -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "metazoo.cli", "tune", *args],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    killed, done_before = _kill_mid_trial(start, spec, min_done=2)
    study = load(spec)
    assert study.trials[killed].state.name == "RUNNING"  # what a killed worker leaves behind
    time.sleep(3)  # a restart comes after the dead worker's heartbeat (1 s, grace 2 s) went stale
    tune(spec)
    trials = study.get_trials()
    assert trials[killed].state.name == "FAIL"
    for number, (state, value) in done_before.items():
        assert (trials[number].state.name, trials[number].value) == (state, value)
    retry = [t for t in trials if t.system_attrs.get("failed_trial") == killed]
    assert len(retry) == 1 and retry[0].params == trials[killed].params
    assert retry[0].state.name in ("COMPLETE", "PRUNED")
    assert_each_cell_once(study, tmp_path, killed=trials[killed].params)


def _kill_mid_trial(start: Callable[[], subprocess.Popen], spec: TuneSpec, min_done: int,
                    attempts: int = 5) -> tuple[int, dict]:
    """SIGKILL a worker while it trains a cell, once ``min_done`` trials are done; the killed trial's number and
    the trials done before it, both read from the storage after the kill.

    A cell can finish between the read that sees it running and the kill, so what the kill left behind is read
    afterwards; if no cell was mid-trial, a new worker carries the study on and the kill is tried again.
    """
    for _ in range(attempts):
        _kill_when_running(start(), spec, min_done)
        done, running = _done_and_running(optuna.load_study(study_name=spec.study_name,
                                                            storage=spec.storage).get_trials())
        if running:
            return running[0], done
    pytest.fail(f"no kill in {attempts} landed inside a trial")


def _done_and_running(trials: list) -> tuple[dict, list[int]]:
    """The finished trials (number: (state, value)) and the numbers of those mid-cell (running, params drawn)."""
    done = {t.number: (t.state.name, t.value) for t in trials if t.state.name in ("COMPLETE", "PRUNED")}
    return done, [t.number for t in trials if t.state.name == "RUNNING" and len(t.params) == 2]


def _kill_when_running(worker: subprocess.Popen, spec: TuneSpec, min_done: int) -> None:
    """SIGKILL ``worker`` once ``min_done`` trials are done and one is running (or let it finish)."""
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and worker.poll() is None:
            time.sleep(0.1)
            if not Path(spec.storage.removeprefix("sqlite:///")).exists():
                continue
            try:
                trials = optuna.load_study(study_name=spec.study_name, storage=spec.storage).get_trials()
            except (KeyError, sqlalchemy.exc.SQLAlchemyError):  # not created yet, or being created
                continue
            done, running = _done_and_running(trials)
            if len(done) >= min_done and running:
                os.kill(worker.pid, signal.SIGKILL)
                break
    finally:
        if worker.poll() is None:
            worker.kill()
        worker.wait()


@pytest.mark.skipif(not os.environ.get("METAZOO_TEST_POSTGRES_URL"), reason="METAZOO_TEST_POSTGRES_URL not set")
def test_three_workers_share_one_postgresql_study(tmp_path):
    url = os.environ["METAZOO_TEST_POSTGRES_URL"]
    spec = tiny_spec(tmp_path, workers=3, storage=url, study_name=f"metazoo-test-{uuid.uuid4().hex[:8]}")
    summary = tune(spec)
    assert summary["cells_done"] == 9 and summary["storage"].startswith("postgresql")
    if "@" in url:  # the password is not written into best.json
        assert summary["storage"] == "postgresql://***@" + url.rsplit("@", 1)[1]
    assert_each_cell_once(load(spec), tmp_path)
