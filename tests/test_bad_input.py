"""Bad input and faults through the real command line.

Every bad input must end in one line on stderr, no traceback, a non-zero exit and nothing left
behind; every fault must leave a run that still resumes to completion. Most cases call the CLI's
``main()`` in this process (an uncaught exception fails the test with its traceback); the cases whose
point is the printed output run ``python -m metazoo.cli`` in a subprocess.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import run_cli

import metazoo
from metazoo.cli import main
from metazoo.rundir import CHECKPOINTS, LATEST

TINY = ["--set", "experiment.total_steps=300", "--set", "experiment.eval_every=100000", "--set",
        "experiment.eval_episodes=1", "--set", "experiment.checkpoint_every=100", "--set",
        "agent.learning_starts=50", "--set", "agent.batch_size=16", "--set", "agent.net_arch=[8]"]
SAC = ["train", "--method", "none", "--agent", "sac", "--family", "cartpole", "--quiet"]


def one_line_error(capsys: pytest.CaptureFixture[str], args: list[str], expected: str) -> str:
    """Run ``metazoo ARGS`` in-process; assert a non-zero exit and one error line containing ``expected``."""
    capsys.readouterr()
    code = main(args)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code != 0, err
    assert len(lines) == 1 and lines[0].startswith("metazoo: error: "), err
    assert expected in lines[0], err
    assert "Traceback" not in err
    return lines[0]


def listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny SAC run: checkpoints at 200 and 300 policy steps (and their replay buffers)."""
    run = tmp_path_factory.mktemp("finished") / "run"
    assert main([*SAC, *TINY, "--run-dir", str(run)]) == 0
    return run


def copy_run(run: Path, to: Path) -> Path:
    shutil.copytree(run, to, ignore=shutil.ignore_patterns(".lock"))
    return to


def checkpoint_folders(run: Path) -> list[Path]:
    return sorted(p for p in (run / CHECKPOINTS).iterdir() if p.is_dir())


def truncate(file: Path, keep: float = 0.5) -> None:
    data = file.read_bytes()
    file.write_bytes(data[: int(len(data) * keep)])


# --- train: bad values ----------------------------------------------------------------------------------
TRAIN_CASES = [
    (["--set", "agent.net_arch=[-5]"], "agent.net_arch.0: Input should be greater than 0"),
    (["--set", "agent.net_arch=[]"], "agent.net_arch: List should have at least 1 item"),
    (["--set", "agent.net_arch=banana"], "agent.net_arch: Input should be a valid list"),
    (["--set", "agent.ent_coef=banana"], "neither a number nor 'auto'"),
    (["--set", "agent.ent_coef=auto_0"], "must be positive"),
    (["--set", "agent.ent_coef=-0.5"], "must be a non-negative number"),
    (["--set", "experiment.seed=99999999999"], "experiment.seed: Input should be less than or equal to 4294967295"),
    (["--seed", "-1"], "experiment.seed: Input should be greater than or equal to 0"),
    (["--seed", "abc"], "argument --seed: invalid int value: 'abc'; see `metazoo train --help`"),
    (["--frobnicate"], "unrecognized arguments: --frobnicate"),
    (["--set", "experiment.total_steps=0"], "experiment.total_steps: Input should be greater than 0"),
    (["--set", "agent.batch_size=2000000"], "larger than the replay buffer"),
    (["--set", "agent.batch_size=5000"], "agent.batch_size=5000 is larger than the 300 policy steps"),
    (["--set", "agent.learnig_rate=0.1"], "agent.learnig_rate: unknown key; did you mean 'learning_rate'?"),
    (["--set", "=5"], "is not of the form section.key=value"),
]


@pytest.mark.parametrize(("args", "expected"), TRAIN_CASES, ids=[" ".join(a) for a, _ in TRAIN_CASES])
def test_bad_train_values_are_one_line_and_leave_nothing(capsys, tmp_path, args, expected):
    run = tmp_path / "run"
    one_line_error(capsys, [*SAC, *TINY, *args, "--run-dir", str(run)], expected)
    assert listing(tmp_path) == set()


def test_a_ppo_minibatch_larger_than_its_rollout_is_refused(capsys, tmp_path):
    one_line_error(capsys, ["train", "--method", "none", "--agent", "ppo", "--family", "cartpole", "--set",
                            "agent.n_steps=64", "--set", "agent.n_envs=2", "--set", "agent.batch_size=4096",
                            "--run-dir", str(tmp_path / "run")], "larger than a rollout of n_steps x n_envs = 128")
    assert listing(tmp_path) == set()


def test_an_offline_phase_larger_than_the_budget_is_refused_before_anything_runs(capsys, tmp_path):
    """EMERALD's cpu preset collects 5000 offline transitions: a 1000-step budget is refused at once."""
    one_line_error(capsys, ["train", "--method", "emerald", "--agent", "ppo", "--family", "cartpole", "--set",
                            "experiment.total_steps=1000", "--run-dir", str(tmp_path / "run")],
                   "leaves no policy steps after method.offline_steps=5000")
    assert listing(tmp_path) == set()


# --- config files ------------------------------------------------------------------------------------------
def test_config_file_problems(capsys, tmp_path):
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes("agent: {learning_rate: 0.001}  # caf\xe9\n".encode("latin-1"))
    listed = tmp_path / "list.yaml"
    listed.write_text("- agent\n- method\n")
    typo = tmp_path / "typo.yaml"
    typo.write_text("experiment: {seed: 1}\nagent:\n  learnig_rate: 0.1\n")
    before = listing(tmp_path)
    cases = [
        (latin1, f"config file {latin1} is not UTF-8 text"),
        (tmp_path / "missing.yaml", "does not exist"),
        (tmp_path, "cannot read config file"),
        (listed, "must hold a mapping of sections, not a list"),
        (typo, f"agent.learnig_rate: unknown key in {typo} line 3; did you mean 'learning_rate'?"),
    ]
    for config, expected in cases:
        one_line_error(capsys, [*SAC, "--config", str(config), "--run-dir", str(tmp_path / "run")], expected)
    assert listing(tmp_path) == before


# --- run directories ----------------------------------------------------------------------------------------
def test_run_directory_problems(capsys, tmp_path):
    """What fails for root too: a path under a file, a file, a too-long name, '.', non-UTF-8 bytes."""
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    cases = [
        (a_file / "run", "cannot create run directory"),
        (a_file, "is a file, not a folder"),
        (tmp_path, "already exists and is not empty"),
        (tmp_path / ("r" * 300), "longer than the"),
        (Path("."), "names an existing folder"),
        (tmp_path / "caf\udce9", "is not valid UTF-8"),
    ]
    for run_dir, expected in cases:
        one_line_error(capsys, [*SAC, *TINY, "--run-dir", str(run_dir)], expected)
    assert listing(tmp_path) == {"a-file"}


def test_a_run_directory_on_a_read_only_folder(capsys, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("this user (root) may write into read-only folders")
        one_line_error(capsys, [*SAC, *TINY, "--run-dir", str(folder / "run")], "cannot create run directory")
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o700)


# --- resume and evaluate ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("extra", [["--seed", "5"], ["--set", "agent.gamma=0.9"], ["--run-dir", "elsewhere"],
                                   ["--method", "none"]])
def test_resume_refuses_other_options(capsys, tmp_path, finished_run, extra):
    one_line_error(capsys, ["train", "--resume", str(finished_run), *extra],
                   f"--resume continues a run with its saved config and folder; drop {extra[0]}")
    assert not (tmp_path / "elsewhere").exists()


@pytest.mark.parametrize(("episodes", "expected"), [("0", "must be at least 1, not 0"),
                                                    ("-3", "must be at least 1, not -3"),
                                                    ("many", "invalid int value: 'many'")])
def test_evaluate_refuses_a_bad_episode_count(capsys, finished_run, episodes, expected):
    one_line_error(capsys, ["evaluate", str(finished_run), "--episodes", episodes, "--quiet"], expected)
    assert not (finished_run / "evaluation.json").exists()


def test_evaluate_of_a_missing_folder_or_a_folder_that_is_no_run(capsys, tmp_path):
    one_line_error(capsys, ["evaluate", str(tmp_path / "nope")], "does not exist")
    one_line_error(capsys, ["evaluate", str(tmp_path)], "is not a metazoo run directory")


@pytest.mark.parametrize("damage", ["truncated", "empty"])
@pytest.mark.parametrize("name", ["agent.zip", "replay_buffer.pkl"])
def test_a_damaged_agent_file_in_every_checkpoint_is_named(capsys, tmp_path, finished_run, name, damage):
    run = copy_run(finished_run, tmp_path / "run")
    for folder in checkpoint_folders(run):
        truncate(folder / name, 0.5 if damage == "truncated" else 0.0)
    latest = (run / CHECKPOINTS / LATEST).read_text().strip()
    for args in (["evaluate", str(run), "--quiet"], ["train", "--resume", str(run), "--quiet"]):
        one_line_error(capsys, args, f"checkpoint file {run / CHECKPOINTS / latest / name} is missing, truncated "
                                     "or altered, and no earlier checkpoint is readable")
    assert not (run / "evaluation.json").exists()


def test_a_damaged_checkpoint_is_reported_by_the_real_command_without_a_traceback(tmp_path, finished_run):
    run = copy_run(finished_run, tmp_path / "run")
    for folder in checkpoint_folders(run):
        (folder / "agent.zip").write_bytes(b"")
    out = run_cli("evaluate", str(run), "--quiet")
    assert out.returncode != 0
    assert len(out.stderr.strip().splitlines()) == 1 and "agent.zip is missing, truncated" in out.stderr
    assert "Traceback" not in out.stderr


# --- report ---------------------------------------------------------------------------------------------------------
def _results(finished_run: Path) -> dict:
    return json.loads((finished_run / "results.json").read_text())


@pytest.mark.parametrize(("change", "expected"), [
    (lambda r: [r], "the top level: Input should be a valid dictionary"),
    (lambda r: {k: v for k, v in r.items() if k != "regimes"}, "regimes: Field required"),
    (lambda r: {**r, "regimes": {"moderate": 3}}, "regimes.moderate: Input should be a valid dictionary"),
    (lambda r: {**r, "regimes": {}}, "regimes: Dictionary should have at least 1 item"),
    (lambda r: {**r, "seed": "zero"}, "seed: Input should be a valid integer"),
])
def test_report_refuses_results_of_the_wrong_shape(capsys, tmp_path, finished_run, change, expected):
    run = tmp_path / "runs" / "one"
    run.mkdir(parents=True)
    (run / "results.json").write_text(json.dumps(change(_results(finished_run))))
    line = one_line_error(capsys, ["report", str(tmp_path / "runs"), "--out", str(tmp_path / "report"),
                                   "--no-figures"], expected)
    assert str(run / "results.json") in line
    assert not (tmp_path / "report").exists()


def test_report_of_results_that_are_not_json(capsys, tmp_path):
    (tmp_path / "results.json").write_text("{not json")
    one_line_error(capsys, ["report", str(tmp_path), "--out", str(tmp_path / "report")], "is corrupt (not valid JSON)")
    assert not (tmp_path / "report").exists()


# --- tune storage and output -------------------------------------------------------------------------------------
def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


TUNE = ["tune", "--method", "none", "--agent", "ppo", "--family", "cartpole", "--seeds", "1", "--quiet"]


@pytest.mark.parametrize(("storage", "expected"), [
    ("study.db", "is neither an RDB URL"),
    ("nosuchdb://host/x", "cannot open it"),
    ("sqlite:///{tmp}/missing/folder/study.db", "cannot open it"),
    ("postgresql://user:secret@127.0.0.1:{port}/db", "postgresql://"),
], ids=["not-a-url", "unknown-scheme", "sqlite-missing-folder", "postgres-unreachable"])
def test_tune_storage_errors_leave_nothing(capsys, tmp_path, storage, expected):
    url = storage.format(tmp=tmp_path, port=_closed_port())
    line = one_line_error(capsys, [*TUNE, "--storage", url, "--out", str(tmp_path / "out")], expected)
    assert "secret" not in line
    assert listing(tmp_path) == set()


def test_tune_checks_every_cells_budget_before_writing(capsys, tmp_path):
    one_line_error(capsys, [*TUNE, "--set", "agent.batch_size=5000", "--set", "agent.n_steps=4096", "--set",
                            "experiment.total_steps=1000", "--out", str(tmp_path / "out")],
                   "agent.batch_size=5000 is larger than the 1000 policy steps")
    assert listing(tmp_path) == set()


def test_tune_output_folder_that_is_a_file_or_below_one(capsys, tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("x")
    for out in (a_file, a_file / "out"):
        one_line_error(capsys, [*TUNE, "--out", str(out)], f"--out {out}: cannot create it")
    assert listing(tmp_path) == {"a-file"}


# --- bench --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("item", "expected"), [("unknown.key=1", "keys start with one of"),
                                                ("agent.nope=1", "agent.nope: unknown key"),
                                                ("emerald:experiment.total_steps=1000",
                                                 "cell emerald-ppo-cartpole-cpu-s0: experiment.total_steps=1000 "
                                                 "leaves no policy steps")])
def test_bench_with_a_bad_setting_leaves_no_bench_folder(capsys, tmp_path, item, expected):
    out = tmp_path / "bench"
    one_line_error(capsys, ["bench", "--methods", "none,emerald", "--agents", "ppo", "--families", "cartpole",
                            "--seeds", "1", "--out", str(out), "--set", item, "--quiet"], expected)
    assert listing(tmp_path) == set()


# --- usage -----------------------------------------------------------------------------------------------------------
def test_a_usage_error_is_one_line_in_the_real_command():
    out = run_cli("train", "--seed", "abc")
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and "invalid int value: 'abc'" in lines[0], out.stderr
    assert lines[0].startswith("metazoo: error: ") and "usage:" not in out.stderr


@pytest.mark.parametrize(("args", "expected"), [([], "the following arguments are required: command"),
                                                (["frobnicate"], "invalid choice: 'frobnicate'"),
                                                (["config"], "required: config_command"),
                                                (["tune", "--trials", "3"],
                                                 "unrecognized arguments: --trials 3; see `metazoo tune --help`"),
                                                (["config", "show", "--bogus"],
                                                 "see `metazoo config show --help`")])
def test_usage_errors_are_one_line(capsys, args, expected):
    one_line_error(capsys, args, expected)


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"metazoo {metazoo.__version__}"


def test_config_show_validates_like_train(capsys):
    one_line_error(capsys, ["config", "show", "--set", "agent.net_arch=[0]"], "agent.net_arch.0")


# --- faults: a damaged latest checkpoint -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def partial_run(tmp_path_factory: pytest.TempPathFactory, finished_run: Path) -> Path:
    """``finished_run`` with its budget raised to 400 steps: a run to resume, checkpoints at 200 and 300."""
    run = copy_run(finished_run, tmp_path_factory.mktemp("partial") / "run")
    (run / "results.json").unlink()
    config = yaml.safe_load((run / "config.yaml").read_text())
    config["experiment"].update(total_steps=400, eval_every=100)
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    return run


def _eval_steps(run: Path) -> list[int]:
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return [r["policy_steps"] for r in records if r.get("phase") == "eval"]


def test_a_damaged_file_of_the_latest_checkpoint_falls_back_to_the_previous_one(capsys, tmp_path, partial_run):
    latest = (partial_run / CHECKPOINTS / LATEST).read_text().strip()
    names = sorted(p.name for p in (partial_run / CHECKPOINTS / latest).iterdir())
    assert names == ["agent.zip", "method.pt", "replay_buffer.pkl", "state.json"]
    for name in names:
        run = copy_run(partial_run, tmp_path / name)
        previous = checkpoint_folders(run)[0].name
        truncate(run / CHECKPOINTS / latest / name)
        capsys.readouterr()
        assert main(["train", "--resume", str(run), "--quiet"]) == 0, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"{run / CHECKPOINTS / latest / name}" in err[0], err
        assert f"continuing from the previous checkpoint {previous} (200 policy steps)" in err[0]
        results = json.loads((run / "results.json").read_text())
        assert results["env_steps"]["policy"] == 400
        assert _eval_steps(run) == [300, 400], name
    assert main(["train", "--resume", str(run), "--quiet"]) == 0  # the repaired run resumes silently
    assert capsys.readouterr().err == ""


def test_evaluate_falls_back_without_changing_the_run(capsys, tmp_path, finished_run):
    run = copy_run(finished_run, tmp_path / "run")
    latest = (run / CHECKPOINTS / LATEST).read_text().strip()
    truncate(run / CHECKPOINTS / latest / "agent.zip")
    before = listing(run)
    capsys.readouterr()
    assert main(["evaluate", str(run), "--quiet", "--episodes", "1"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "continuing from the previous checkpoint" in err[0]
    assert listing(run) - {".lock"} == before | {"evaluation.json"}


# --- faults: two processes on one run ----------------------------------------------------------------------------
def test_two_resumes_at_once_exactly_one_trains(tmp_path, partial_run):
    run = copy_run(partial_run, tmp_path / "run")
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    procs = [subprocess.Popen([sys.executable, "-m", "metazoo.cli", "train", "--resume", str(run), "--quiet"],
                              stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)]
    outcomes = [(p.pid, p.wait(timeout=300), p.stderr.read()) for p in procs]
    winners = [o for o in outcomes if o[1] == 0]
    losers = [o for o in outcomes if o[1] != 0]
    assert len(winners) == 1 and len(losers) == 1, outcomes
    lines = losers[0][2].strip().splitlines()
    assert len(lines) == 1 and f"is in use by process {winners[0][0]}" in lines[0], lines
    assert _eval_steps(run) == [400]
    assert json.loads((run / "results.json").read_text())["env_steps"]["policy"] == 400


def test_a_missing_latest_checkpoint_folder_falls_back_with_a_notice(capsys, tmp_path, finished_run):
    run = copy_run(finished_run, tmp_path / "run")
    latest = (run / CHECKPOINTS / LATEST).read_text().strip()
    shutil.rmtree(run / CHECKPOINTS / latest)
    capsys.readouterr()
    assert main(["evaluate", str(run), "--quiet", "--episodes", "1"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"metazoo: warning: the latest checkpoint {latest!r} is missing; continuing from the previous "
                   f"checkpoint {checkpoint_folders(run)[0].name} (200 policy steps)"]
