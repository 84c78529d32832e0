"""Gap closed, (method - plain) / (oracle - plain), and Welch p against plain, on constructed results."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from conftest import load_benchmark
from scipy.stats import ttest_ind

from metazoo.apps.report import Entry, gap_closed, gap_text, mark_gap_closed, markdown_table


def entry(method: str, values: list[float], agent: str = "sac", regime: str = "test", preset: str = "cpu") -> Entry:
    return Entry("point-goal", regime, None, agent, method, preset, "return", values=values,
                 seeds=list(range(len(values))))


def test_gap_closed_is_the_share_of_the_plain_to_oracle_distance():
    assert gap_closed(-10.0, plain=-15.0, oracle=-5.0) == pytest.approx(50.0)
    assert gap_closed(-15.0, plain=-15.0, oracle=-5.0) == 0.0
    assert gap_closed(-5.0, plain=-15.0, oracle=-5.0) == pytest.approx(100.0)
    assert gap_closed(-20.0, plain=-15.0, oracle=-5.0) == pytest.approx(-50.0)  # worse than plain: negative
    assert math.isnan(gap_closed(-3.0, plain=-5.0, oracle=-5.0))  # no gap to close
    assert math.isnan(gap_closed(150.0, plain=180.0, oracle=80.0))  # an oracle below plain leaves no gap either


def test_gap_cells_read_whole_percent_without_a_negative_zero():
    assert gap_text(-0.3) == "0%" and gap_text(49.6) == "50%" and gap_text(-12.4) == "-12%"
    assert gap_text(math.nan) == ""


def test_every_row_gets_its_gap_and_welch_p_against_plain_of_its_agent():
    plain, oracle = entry("none", [-15.5, -14.5]), entry("oracle", [-5.0, -5.5])
    method = entry("varibad", [-10.0, -9.5])
    other_agent = entry("varibad", [-1.0, -2.0], agent="ppo")
    mark_gap_closed([plain, oracle, method, other_agent])
    assert method.gap == pytest.approx(100 * (-9.75 + 15.0) / (-5.25 + 15.0))
    assert oracle.gap == pytest.approx(100.0) and plain.gap == 0.0
    assert method.p_plain == pytest.approx(ttest_ind(method.values, plain.values, equal_var=False).pvalue)
    assert oracle.p_plain == pytest.approx(ttest_ind(oracle.values, plain.values, equal_var=False).pvalue)
    assert math.isnan(plain.p_plain)
    # PPO has no plain row of its own: SAC's does not serve it.
    assert math.isnan(other_agent.gap) and math.isnan(other_agent.p_plain)


def test_missing_oracle_leaves_the_gap_undefined_but_keeps_p_against_plain():
    plain, method = entry("none", [-16.0, -14.0]), entry("cadm", [-12.0, -11.0])
    mark_gap_closed([plain, method])
    assert math.isnan(method.gap) and not math.isnan(method.p_plain)
    assert "gap closed" not in markdown_table([plain, method])


def test_an_oracle_within_the_seed_spread_of_plain_leaves_the_gap_undefined():
    # Pendulum at the cpu preset: the oracle's lead is smaller than the seeds' spread (Welch p 0.68).
    plain, oracle = entry("none", [-110.0, -140.0, -125.0]), entry("oracle", [-115.0, -130.0, -121.0])
    method = entry("emerald", [-200.0, -300.0, -250.0])
    mark_gap_closed([plain, oracle, method])
    assert oracle.p_plain > 0.05
    assert math.isnan(method.gap) and math.isnan(oracle.gap) and math.isnan(plain.gap)
    assert not math.isnan(method.p_plain)
    assert f"| emerald (SAC) | -250.0 ± 50.0 |  | {method.p_plain:.2g} |" in markdown_table([plain, oracle, method])
    one_seed = [entry("none", [-15.0]), entry("oracle", [-5.0]), entry("pearl", [-10.0])]
    mark_gap_closed(one_seed)  # one seed each: no test of the oracle's lead, so no gap
    assert all(math.isnan(e.gap) for e in one_seed)


def test_missing_plain_leaves_both_undefined():
    oracle, method = entry("oracle", [-5.0, -5.5]), entry("cadm", [-12.0, -11.0])
    mark_gap_closed([oracle, method])
    assert all(math.isnan(x) for x in (method.gap, method.p_plain, oracle.gap, oracle.p_plain))


def test_rows_of_another_preset_or_regime_are_not_mixed():
    plain, oracle = entry("none", [-16.0, -14.0]), entry("oracle", [-5.0, -5.5])
    paper = entry("cadm", [-6.0, -7.0], preset="paper")
    elsewhere = entry("cadm", [-6.0, -7.0], regime="extrapolation")
    mark_gap_closed([plain, oracle, paper, elsewhere])
    assert math.isnan(paper.gap) and math.isnan(elsewhere.gap)


def test_markdown_table_shows_gap_and_p_after_each_column_with_an_oracle():
    plain, oracle = entry("none", [-16.0, -15.0, -14.0]), entry("oracle", [-5.0, -5.0, -5.0])
    method = entry("pearl", [-10.0, -10.0, -10.0])
    mark_gap_closed([plain, oracle, method])
    table = markdown_table([plain, oracle, method])
    assert "| method | point-goal test | point-goal test gap closed | point-goal test p vs plain |" in table
    assert "| SAC | -15.0 ± 1.0 | 0% |  |" in table
    assert f"| pearl (SAC) | -10.0 ± 0.0 | 50% | {method.p_plain:.2g} |" in table
    assert "| oracle (SAC) | -5.0 ± 0.0 | 100% |" in table


def _paper_table():
    return load_benchmark("paper_table")


def _write_run(root: Path, method: str, seed: int, test: float, **times: float) -> None:
    path = root / f"{method}-s{seed}"
    path.mkdir(parents=True)
    regime = {"mean": test, "std": 0.0, "envs": {"test": {"mean": test}}}
    (path / "results.json").write_text(json.dumps({
        "method": method, "agent": "sac", "family": "point-goal", "preset": "cpu", "seed": seed,
        "metric": "return", "env_steps": {"total": 100, "policy": 100, "offline": 0},
        "regimes": {"train": regime, "test": regime}, **times}))


def test_paper_table_times_are_each_rows_mean_minutes_per_run(tmp_path):
    _write_run(tmp_path, "none", 0, -15.0, cpu_time_s=600.0, wall_time_s=900.0)
    _write_run(tmp_path, "none", 1, -13.0, cpu_time_s=1800.0, wall_time_s=2100.0)
    _write_run(tmp_path, "pearl", 0, -10.0)  # an older results file without its times: blank cells
    text = _paper_table().table([str(tmp_path)], "point-goal", "test", times=True)
    assert "| method | test (metazoo, cpu) | CPU min / run | wall min / run | seeds | paper |" in text
    assert "| SAC | -14.0 ± 1.4 | 20 | 25 | 2 |" in text
    assert "| pearl (SAC) | -10.0 |  |  | 1 |" in text
    assert "min / run" not in _paper_table().table([str(tmp_path)], "point-goal", "test")


def test_paper_table_adds_gap_columns_only_for_families_with_an_oracle(tmp_path):
    for seed, (plain, oracle, pearl) in enumerate([(-16.0, -4.0, -10.0), (-14.0, -6.0, -9.0)]):
        _write_run(tmp_path / "with", "none", seed, plain)
        _write_run(tmp_path / "with", "oracle", seed, oracle)
        _write_run(tmp_path / "with", "pearl", seed, pearl)
    paper_table = _paper_table()
    text = paper_table.table([str(tmp_path / "with")], "point-goal", "test")
    assert "| method | test (metazoo, cpu) | test gap closed | test p vs plain | seeds | paper |" in text
    p = ttest_ind([-10.0, -9.0], [-16.0, -14.0], equal_var=False).pvalue
    assert f"| pearl (SAC) | -9.5 ± 0.7 | 55% | {p:.2g} | 2 | — |" in text  # (5.5 / 10) of the gap
    assert "| oracle (SAC) | -5.0 ± 1.4 | 100% |" in text
    for seed in range(2):
        _write_run(tmp_path / "without", "none", seed, -15.0 + seed)
    assert "gap closed" not in paper_table.table([str(tmp_path / "without")], "point-goal", "test")


def test_a_single_seed_shows_its_mean_without_a_spread(tmp_path):
    _write_run(tmp_path, "none", 0, -15.0)
    _write_run(tmp_path, "none", 1, -13.0)
    _write_run(tmp_path, "pearl", 0, -10.0)
    text = _paper_table().table([str(tmp_path)], "point-goal", "test")
    assert "| SAC | -14.0 ± 1.4 |" in text
    assert "| pearl (SAC) | -10.0 | 1 | — |" in text
    assert "| pearl (SAC) | -10.0 (n=1) |" in markdown_table([entry("none", [-16.0, -14.0]), entry("pearl", [-10.0])])
