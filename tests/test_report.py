"""``metazoo report``: tables, Welch bold, CSV, IQM and figures on results with known numbers."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import trim_mean, ttest_ind

from metazoo.apps.report import (
    collect,
    find_runs,
    iqm_with_ci,
    learning_curve,
    load_runs,
    mark_best,
    markdown_table,
    pca_project,
    write_report,
)
from metazoo.cli import main
from metazoo.errors import ConfigError

# per (agent, method): regime -> per-seed scores; each regime has two envs at score -/+ 10.
SCORES = {
    ("ppo", "none"): {"moderate": [100, 101, 102, 103], "extreme": [150, 160, 170, 180]},
    ("ppo", "emerald"): {"moderate": [190, 191, 192, 193], "extreme": [152, 162, 172, 182]},
    ("sac", "none"): {"moderate": [50, 60, 70, 80], "extreme": [10, 20, 30, 40]},
}


def _regime(mean: float, k: int) -> dict:
    envs = {name: {"mean": mean + d, "std": 1.0, "returns": [mean + d], "tasks": ["t"],
                   "by_episode_in_trial": [mean + d + 5 * i for i in range(k)]}
            for name, d in (("low", -10.0), ("high", 10.0))}
    return {"mean": mean, "std": 2.0, "envs": envs}


def _write_run(root: Path, agent: str, method: str, seed: int, k: int = 1) -> Path:
    path = root / f"{method}-{agent}-cartpole-cpu-s{seed}"
    path.mkdir(parents=True)
    scores = SCORES[(agent, method)]
    regimes = {"train": _regime(200.0 + seed, k)} | {r: _regime(float(v[seed]), k) for r, v in scores.items()}
    results = {"method": method, "agent": agent, "family": "cartpole", "preset": "cpu", "seed": seed,
               "metric": "return", "env_steps": {"offline": 0, "policy": 3000, "total": 3000},
               "eval_episodes": 1, "regimes": regimes, "wall_time_s": 1.0}
    (path / "results.json").write_text(json.dumps(results))
    (path / "config.yaml").write_text("experiment: {}\n")
    metrics = [{"phase": "pretrain", "offline_steps": 0}]
    metrics += [{"phase": "eval", "policy_steps": s, "env_steps": s, **{f"{r}/mean": s / 10 + seed for r in regimes}}
                for s in (1000, 2000)]
    (path / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in metrics))
    return path


@pytest.fixture
def runs_root(tmp_path: Path) -> Path:
    root = tmp_path / "runs"
    for agent, method in SCORES:
        for seed in range(4):
            _write_run(root, agent, method, seed, k=3 if method == "emerald" else 1)
    (root / "unfinished").mkdir()
    (root / "unfinished" / "config.yaml").write_text("experiment: {}\n")
    hidden = root / ".bench" / "x"
    hidden.mkdir(parents=True)
    (hidden / "results.json").write_text("{}")
    return root


def test_find_runs_takes_finished_runs_only(runs_root, tmp_path):
    found = find_runs([runs_root])
    assert len(found) == 12 and all((p / "results.json").is_file() and ".bench" not in str(p) for p in found)
    assert find_runs([found[0], runs_root]) == found[:1] + [p for p in found if p != found[0]]
    with pytest.raises(ConfigError, match="no finished run"):
        find_runs([runs_root / "unfinished"])


def test_means_stds_and_welch_bold(runs_root):
    entries = collect(load_runs([runs_root]), regimes=["moderate", "extreme"])
    mark_best(entries, alpha=0.01)
    by = {(e.agent, e.method, e.regime): e for e in entries}
    none_mod = by[("ppo", "none", "moderate")]
    assert none_mod.mean == pytest.approx(101.5) and none_mod.std == pytest.approx(np.std([100, 101, 102, 103], ddof=1))
    assert none_mod.seeds == [0, 1, 2, 3]
    em_mod = by[("ppo", "emerald", "moderate")]
    p = ttest_ind([190, 191, 192, 193], [100, 101, 102, 103], equal_var=False).pvalue
    assert em_mod.bold and em_mod.p == pytest.approx(p) and p < 1e-6
    assert not none_mod.bold and none_mod.p == pytest.approx(p)
    em_ext = by[("ppo", "emerald", "extreme")]  # best mean, but p ~ 0.8: not bold
    assert em_ext.mean == pytest.approx(167.0) and not em_ext.bold and em_ext.p > 0.5
    assert not any(e.bold for e in entries if e.agent == "sac")  # alone in its group: nothing to beat
    table = markdown_table(entries)
    assert "| emerald (PPO) | **191.5 ± 1.3** | 167.0 ± 12.9 |" in table
    assert "| PPO | 101.5 ± 1.3 | 165.0 ± 12.9 |" in table
    assert table.index("| PPO |") < table.index("| emerald (PPO) |") < table.index("| SAC |")
    assert "over 4 seeds" in table
    assert "| emerald (PPO) | **191.5 ± 0.6** |" in markdown_table(entries, "sem")  # 1.29 / sqrt(4)


def test_bold_needs_every_rival_beaten(runs_root):
    runs = load_runs([runs_root])
    entries = collect(runs, regimes=["moderate"])
    mark_best(entries, alpha=1e-30)  # no real test reaches this level
    assert not any(e.bold for e in entries)


def test_report_writes_csv_markdown_iqm_and_figures(runs_root, tmp_path):
    out = tmp_path / "report"
    text = write_report([runs_root], out, figures=True, pca=False, iqm=True, n_boot=500)
    with open(out / "table.csv") as fh:
        rows = {(r["method"], r["agent"], r["regime"]): r for r in csv.DictReader(fh)}
    assert set(rows) == {(m, a, g) for a, m in SCORES for g in ("moderate", "extreme")}
    r = rows[("emerald", "ppo", "moderate")]
    assert (r["n"], r["mean"], r["bold"], r["seeds"], r["values"]) == ("4", "191.5", "1", "0;1;2;3", "190;191;192;193")
    assert float(r["p_vs_best"]) < 0.01 and rows[("none", "sac", "moderate")]["p_vs_best"] == ""
    with open(out / "envs.csv") as fh:
        envs = [x for x in csv.DictReader(fh) if x["method"] == "none" and x["agent"] == "ppo"]
    low = next(x for x in envs if x["regime"] == "moderate" and x["env"] == "low")
    assert float(low["mean"]) == pytest.approx(91.5)
    assert {x["regime"] for x in envs} == {"train", "moderate", "extreme"}
    with open(out / "iqm.csv") as fh:
        iqm = {(x["method"], x["agent"], x["regime"]): x for x in csv.DictReader(fh)}
    scores = np.array([[v - 10, v + 10] for v in SCORES[("ppo", "none")]["moderate"]])
    x = iqm[("none", "ppo", "moderate")]
    assert float(x["iqm"]) == pytest.approx(trim_mean(scores.ravel(), 0.25))
    assert float(x["ci_low"]) <= float(x["iqm"]) <= float(x["ci_high"])
    figures = out / "figures"
    assert (figures / "learning-cartpole.png").stat().st_size > 10_000
    assert (figures / "adaptation-cartpole.png").stat().st_size > 10_000  # emerald's trials are 3 episodes
    assert "figures/learning-cartpole.png" in text and "IQM" in text and (out / "report.md").read_text() == text
    assert "## cartpole: per test environment" in text


def test_iqm_interval_is_tight_for_constant_scores_and_wide_otherwise():
    point, lo, hi = iqm_with_ci(np.full((5, 2), 3.0), n_boot=200)
    assert point == lo == hi == 3.0
    rng = np.random.default_rng(1)
    point, lo, hi = iqm_with_ci(rng.normal(0, 1, size=(10, 3)), n_boot=500)
    assert lo < point < hi and 0.2 < hi - lo < 3


def test_learning_curve_adds_the_final_evaluation(runs_root):
    run = next(r for r in load_runs([runs_root]) if r.row == ("ppo", "none", "cpu") and r.results["seed"] == 2)
    assert learning_curve(run, "moderate") == {1000: 102.0, 2000: 202.0, 3000: 102.0}


def test_pca_project_finds_the_main_axis():
    rng = np.random.default_rng(0)
    t = rng.normal(size=(200, 1))
    points = np.hstack([t, 2 * t, -t]) + 1e-3 * rng.normal(size=(200, 3)) + 5.0
    projected, share = pca_project(points, 3)
    assert projected.shape == (200, 3) and share[0] > 0.999
    assert math.isclose(abs(np.corrcoef(projected[:, 0], t[:, 0])[0, 1]), 1.0, rel_tol=1e-4)
    assert pca_project(points[:, :2], 3)[0].shape == (200, 2)


def test_report_cli(runs_root, tmp_path, capsys):
    out = tmp_path / "cli-report"
    assert main(["report", str(runs_root), "--out", str(out), "--no-figures", "--regimes", "moderate"]) == 0
    printed = capsys.readouterr().out
    assert "| method | cartpole moderate |" in printed and "**191.5 ± 1.3**" in printed
    assert not (out / "figures").exists()
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_latent_pca_of_a_trained_emerald_run(tmp_path):
    from metazoo.apps.report import latent_pca
    from metazoo.experiment import resolve
    from metazoo.progress import Progress
    from metazoo.train import Trainer

    exp = resolve(method="emerald", agent="ppo", family="cartpole", overrides=[
        "experiment.total_steps=400", "experiment.eval_episodes=1", "agent.n_steps=32",
        "method.offline_steps=150", "method.epochs=1"])
    Trainer.start(exp, tmp_path / "run", Progress(enabled=False)).run()
    png = latent_pca(tmp_path / "run", tmp_path / "pca.png", steps=20, train_tasks=3)
    assert png is not None and png.stat().st_size > 10_000
    plain = resolve(method="none", agent="ppo", family="cartpole", overrides=[
        "experiment.total_steps=200", "experiment.eval_episodes=1", "agent.n_steps=32"])
    Trainer.start(plain, tmp_path / "plain", Progress(enabled=False)).run()
    assert latent_pca(tmp_path / "plain", tmp_path / "none.png") is None  # no ARM, no latent space


def _with_provenance(path: Path, provenance: dict) -> Path:
    (path / "provenance.json").write_text(json.dumps(provenance))
    return path


def test_runs_that_differ_in_their_overrides_are_separate_rows_never_pooled_seeds(tmp_path):
    ablated = "method.task_aware=false"
    for seed in (0, 1):
        _with_provenance(_write_run(tmp_path / "main", "ppo", "emerald", seed),
                         {"overrides": ["experiment.eval_every=500"], "config_file": None})
    for seed in (2, 3):  # an ablation in the same folder, one recorded before provenance had "overrides"
        path = _write_run(tmp_path / "ablation", "ppo", "emerald", seed)
        command = f"metazoo train --method emerald --set {ablated} --quiet" if seed == 2 else ""
        _with_provenance(path, {"command": command} if command else {"overrides": [ablated], "config_file": None})
    runs = load_runs([tmp_path])
    assert sorted({r.variant for r in runs}) == ["", ablated]  # bookkeeping overrides make no variant
    rows = {e.method: e for e in collect(runs) if e.regime == "moderate"}
    assert rows["emerald"].seeds == [0, 1]
    assert rows[f"emerald [{ablated}]"].seeds == [2, 3]
    assert f"emerald [{ablated}] (PPO)" in markdown_table(list(rows.values()))


def test_a_runs_settings_name_its_config_file_and_sort_its_overrides():
    from metazoo.apps.report import run_settings

    legacy = "metazoo train --config /x/ablate.yaml --set=method.beta=1 --set agent.gamma=0.9 --quiet"
    assert run_settings({"command": legacy}) == ["--config ablate.yaml", "agent.gamma=0.9", "method.beta=1"]
    assert run_settings({"overrides": ["method.beta=1", "experiment.eval_every=9"], "config_file": "/x/ablate.yaml"}) \
        == ["--config ablate.yaml", "method.beta=1"]
    assert run_settings({}) == []


def test_overrides_every_run_of_a_method_shares_name_no_variant(tmp_path):
    budget = ["experiment.total_steps=1200", "method.epochs=1"]  # a grid's shared settings
    for seed in (0, 1, 2):
        extra = ["method.task_aware=false"] if seed == 2 else []
        _with_provenance(_write_run(tmp_path, "ppo", "emerald", seed), {"overrides": budget + extra})
    variants = sorted(r.variant for r in load_runs([tmp_path]))
    assert variants == ["", "", "method.task_aware=false"]
