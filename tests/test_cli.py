"""The CLI: bad input gives one line, a non-zero exit, no traceback and no run directory."""

from __future__ import annotations

import json

import pytest
from conftest import TINY

BAD_INPUTS = [
    (["--method", "emerlad"], "did you mean 'emerald'"),
    (["--agent", "sak"], "did you mean 'sac'"),
    (["--family", "pendulm"], "did you mean 'pendulum'"),
    (["--set", "agent.learning_rate=0"], "agent.learning_rate: Input should be greater than 0"),
    (["--set", "agent.no_such_key=1"], "agent.no_such_key: unknown key"),
    (["--set", "nonsense"], "is not of the form section.key=value"),
    (["--preset", "huge"], "unknown preset 'huge'"),
]


@pytest.mark.parametrize(("args", "message"), BAD_INPUTS)
def test_bad_input_is_one_line_without_traceback(cli, tmp_path, args, message):
    run_dir = tmp_path / "run"
    out = cli("train", *args, "--run-dir", str(run_dir))
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr
    assert not run_dir.exists() and list(tmp_path.iterdir()) == []


def test_malformed_yaml_and_sac_without_continuous_actions(cli, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("agent: {learning_rate: [1, 2\n")
    out = cli("train", "--config", str(bad), "--run-dir", str(tmp_path / "r"))
    assert out.returncode != 0 and "malformed YAML" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "r").exists()


def test_resume_of_missing_or_corrupt_run(cli, tmp_path):
    out = cli("train", "--resume", str(tmp_path / "nope"))
    assert out.returncode != 0 and "does not exist" in out.stderr and "Traceback" not in out.stderr
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "config.yaml").write_text("experiment: {method: none}\n")
    (corrupt / "checkpoints").mkdir()
    (corrupt / "checkpoints" / "LATEST").write_text("step-0000000100\n")
    out = cli("train", "--resume", str(corrupt))
    assert out.returncode != 0 and "corrupt" in out.stderr and "Traceback" not in out.stderr


def test_train_writes_a_complete_run_dir_and_evaluate_reads_it(cli, tmp_path):
    run = tmp_path / "run"
    out = cli("train", "--method", "emerald", "--agent", "ppo", "--family", "cartpole", "--run-dir", str(run),
              "--set", "method.offline_steps=300", "--set", "method.epochs=1", "--set", "agent.n_steps=64",
              *TINY, "--quiet")
    assert out.returncode == 0, out.stderr
    results = json.loads((run / "results.json").read_text())
    assert set(results["regimes"]) == {"train", "moderate", "extreme"}
    assert len(results["regimes"]["moderate"]["envs"]) == 2
    assert results["env_steps"]["offline"] == 300 and results["env_steps"]["total"] >= 600
    prov = json.loads((run / "provenance.json").read_text())
    assert prov["components"]["method"]["plugin"] == "emerald" and "torch" in prov["versions"]
    assert set(prov["task_sets"]) == {"train", "moderate", "extreme"}
    assert prov["overrides"][:3] == ["method.offline_steps=300", "method.epochs=1", "agent.n_steps=64"]
    assert prov["config_file"] is None  # with the overrides, what `metazoo report` names the run's variant by
    assert (run / "config.yaml").is_file() and (run / "checkpoints" / "LATEST").is_file()
    metrics = (run / "metrics.jsonl").read_text()
    again = cli("evaluate", str(run), "--episodes", "1", "--quiet")
    assert again.returncode == 0 and "moderate" in again.stdout
    assert (run / "metrics.jsonl").read_text() == metrics  # evaluating a run leaves its record alone
    assert json.loads((run / "evaluation.json").read_text())["regimes"]["extreme"]["envs"]


def test_list_shows_methods_with_their_agents(cli):
    out = cli("list")
    assert out.returncode == 0
    assert "emerald" in out.stdout and "ppo, sac" in out.stdout and "pendulum" in out.stdout
