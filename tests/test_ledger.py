"""The results ledger is generated from its template and the committed runs; it must be up to date."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_benchmark

ROOT = Path(__file__).resolve().parent.parent


def _make_ledger():
    return load_benchmark("make_ledger")


def test_results_ledger_is_what_its_template_and_the_committed_runs_give():
    built = _make_ledger().build()
    assert "\n@" not in built  # every directive was expanded
    assert (ROOT / "docs" / "results.md").read_text() == built, "run python benchmarks/make_ledger.py"


def test_a_missing_measurement_is_a_one_line_error(tmp_path, monkeypatch):
    ledger = _make_ledger()
    template = tmp_path / "t.md.in"
    template.write_text("# t\n@include benchmarks/measurements/not-there.md\n")
    monkeypatch.setattr(ledger, "TEMPLATE", template)
    with pytest.raises(SystemExit, match="not-there.md, which does not exist"):
        ledger.build()


def test_a_curve_table_lists_every_evaluation_of_a_run_and_ends_at_its_result():
    import json

    run = ROOT / "benchmarks" / "runs" / "none-sac-metaworld-ml1-door-open-cpu-s0"
    evals = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    evals = [m for m in evals if m.get("phase") == "eval"]
    final = json.loads((run / "results.json").read_text())
    curves = load_benchmark("curve_table")
    lines = curves.table(curves.runs_in([str(run)]), ["train", "test"]).splitlines()
    assert lines[0] == "| env transitions (success, %) | SAC s0 train | SAC s0 test |"
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    steps = sorted({m["env_steps"] for m in evals} | {final["env_steps"]["total"]})
    assert [int(r[0].replace(",", "")) for r in rows] == steps
    assert rows[-1][1:] == [f"{100 * final['regimes'][g]['success']:.0f}" for g in ("train", "test")]
    returns = curves.table(curves.runs_in([str(run)]), ["train"], returns=True).splitlines()
    assert returns[0] == "| env transitions | SAC s0 train |"
    assert returns[-1] == f"| {final['env_steps']['total']:,} | {final['regimes']['train']['mean']:.1f} |"


def test_the_table_scripts_refuse_a_folder_without_finished_runs_in_one_line(tmp_path):
    (tmp_path / "unfinished").mkdir()
    for name in ("curve_table", "paper_table", "task_table"):
        with pytest.raises(SystemExit, match=r"^error: no finished run \(results.json\) under "):
            load_benchmark(name).main([str(tmp_path / "unfinished")])


def test_a_task_table_averages_each_task_over_its_episodes_then_over_seeds(tmp_path):
    from metazoo.apps.report import Run

    def run(seed: int, method: str, returns: list[float]) -> Run:  # two trials of two episodes: tasks a, b
        env = {"returns": returns, "tasks": ["fam[d=a]", "fam[d=b]"]}
        results = {"agent": "sac", "method": method, "preset": "cpu", "seed": seed, "family": "fam",
                   "regimes": {"train": {"envs": {"e0": env}}}}
        return Run(tmp_path / f"{method}-{seed}", results)

    tasks = load_benchmark("task_table")
    runs = [run(0, "pearl", [1, 3, 10, 10]), run(1, "pearl", [3, 5, 20, 20]), run(0, "none", [0, 0, -4, -6])]
    lines = tasks.table(runs, ["train", "test"]).splitlines()
    assert lines[0] == "| method | train d=a | train d=b | seeds |"  # no run has a test regime: no column
    assert lines[2] == "| SAC | 0.0 | -5.0 | 1 |"  # plain first
    assert lines[3] == "| pearl (SAC) | 3.0 ± 1.4 | 15.0 ± 7.1 | 2 |"  # seeds' task means 2, 4 and 10, 20
