"""``metazoo report RUN_DIRS...``: paper-style tables and figures over finished runs (DESIGN §9, §11).

Tables (Markdown and CSV): per family and test regime, the mean +- std over seeds of each run's regime
score (mean return, or success rate), one row per method and agent; in each column the best row of an
agent's group (PPO-based, SAC-based, as in the paper's Table 1) is bold where Welch's t-test against
every other row of the group gives p < alpha (0.01). Where a column has a plain (``none``) and an
``oracle`` row of the same agent, each row also gets its gap closed, (method - plain) / (oracle - plain)
in %, and its Welch p against plain (the CSV carries both wherever they are defined; the gap only where the
oracle beats plain at Welch p < 0.05). Per-test-environment
tables the same way;
optional IQM over seeds x environments with percentile-bootstrap intervals (resampling seeds).

Figures (PNG): learning curves (mean +- std over seeds per regime, x = env transitions with the
offline ones counted, as the paper's Figure 4), adaptation curves (return by episode within a trial,
for methods that keep a task over several episodes) and, for methods with an ARM, the PCA of the
observations the policy sees over the first 50 steps of train and test tasks (the paper's Figure 6).
"""

from __future__ import annotations

import argparse
import csv
import math
import shlex
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, Field, ValidationError

from metazoo.errors import ConfigError
from metazoo.rundir import PROVENANCE, RESULTS, RunDir, read_json

PLAIN_METHOD = "none"
#: The reference row whose distance to plain is the gap a method can close (``metazoo_oracle``).
ORACLE_METHOD = "oracle"
TRAIN = "train"


# --- runs ---------------------------------------------------------------------------------------
@dataclass
class Run:
    """A finished run: its folder, its ``results.json`` and its variant (``name_variants``)."""

    path: Path
    results: dict[str, Any]
    variant: str = ""

    @property
    def row(self) -> tuple[str, str, str]:
        """(agent, method, preset): the row of the tables this run is a seed of.

        A variant is a row of its own, ``emerald [method.task_aware=false]``: runs that differ in their
        settings are never pooled as seeds of one row.
        """
        r = self.results
        method = f"{r['method']} [{self.variant}]" if self.variant else r["method"]
        return r["agent"], method, r["preset"]

    @property
    def family(self) -> str:
        return self.results["family"]

    @property
    def metric(self) -> str:
        return self.results.get("metric", "return")


BOOKKEEPING = frozenset({"experiment.eval_every", "experiment.checkpoint_every", "experiment.torch_threads"})
"""Overrides that change when a run evaluates or saves, not what it learns: they make no variant."""


def run_settings(provenance: dict[str, Any]) -> list[str]:
    """What a run asked for beyond its preset: ``--config NAME`` for a config file, then its ``--set``
    overrides, sorted, without the ``BOOKKEEPING`` ones.

    Read from the provenance's ``config_file`` and ``overrides``; runs recorded before those keys existed
    give them through the ``--config`` and ``--set`` arguments of their ``command``.
    """
    if "overrides" in provenance:
        config, sets = provenance.get("config_file"), list(provenance["overrides"])
    else:
        given = _flag_values(shlex.split(provenance.get("command", "")))
        config, sets = (given.get("--config") or [None])[-1], given.get("--set", [])
    kept = sorted(item for item in sets if item.partition("=")[0].strip() not in BOOKKEEPING)
    return ([f"--config {Path(config).name}"] if config else []) + kept


def name_variants(runs: Sequence[Run], settings: Sequence[Sequence[str]]) -> None:
    """Set each run's ``variant``: its settings that not every run of its method, agent and preset shares.

    A grid whose cells all share some overrides (a budget, a test's small networks) stays one row per
    method; an ablation beside its method's runs becomes a row of its own, named by what it changed.
    """
    groups: dict[tuple[str, str, str], list[int]] = {}
    for i, run in enumerate(runs):
        groups.setdefault((run.results["agent"], run.results["method"], run.results["preset"]), []).append(i)
    for members in groups.values():
        common = set.intersection(*(set(settings[i]) for i in members))
        for i in members:
            runs[i].variant = " ".join(item for item in settings[i] if item not in common)


def _flag_values(args: Sequence[str]) -> dict[str, list[str]]:
    """The values of each ``--flag VALUE`` / ``--flag=VALUE`` in a command line, in order."""
    values: dict[str, list[str]] = {}
    for i, arg in enumerate(args):
        name, eq, value = arg.partition("=")
        if name.startswith("--") and (eq or i + 1 < len(args)):
            values.setdefault(name, []).append(value if eq else args[i + 1])
    return values


def find_runs(paths: Iterable[str | Path]) -> list[Path]:
    """Run directories with a ``results.json``: each path itself, or any folder below it."""
    found: dict[Path, None] = {}
    for p in map(Path, paths):
        if not p.exists():
            raise ConfigError(f"{p} does not exist; pass run directories or a folder that holds them")
        hits = [p / RESULTS] if (p / RESULTS).is_file() else sorted(p.rglob(RESULTS))
        for hit in hits:
            if not any(part.startswith(".") for part in hit.relative_to(p).parts):
                found[hit.parent.resolve()] = None
    if not found:
        raise ConfigError("no finished run (results.json) under " + ", ".join(map(str, paths)))
    return list(found)


class _Score(BaseModel):
    """The figures of one regime or one test environment that the tables read."""

    mean: float
    std: float = 0.0
    success: float | None = None


class _RegimeShape(_Score):
    envs: dict[str, _Score]


class _ResultsShape(BaseModel):
    """What ``metazoo report`` reads of a ``results.json`` (other keys are allowed and ignored)."""

    method: str
    agent: str
    family: str
    preset: str
    seed: int
    metric: Literal["return", "success"] = "return"
    env_steps: dict[str, int]
    regimes: dict[str, _RegimeShape] = Field(min_length=1)


def load_runs(paths: Iterable[str | Path]) -> list[Run]:
    """Every finished run under ``paths``, its variant named; a ``results.json`` of the wrong shape is a one-line
    error naming it."""
    runs: list[Run] = []
    settings: list[list[str]] = []
    for p in find_runs(paths):
        data = read_json(p / RESULTS)
        try:
            _ResultsShape.model_validate(data)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(map(str, first["loc"])) or "the top level"
            raise ConfigError(f"{p / RESULTS} is not a metazoo results file ({where}: {first['msg']}); leave that "
                              "run out, or move the file away") from None
        runs.append(Run(p, data))
        settings.append(run_settings(read_json(p / PROVENANCE) if (p / PROVENANCE).is_file() else {}))
    name_variants(runs, settings)
    return runs


def label(agent: str, method: str, preset: str | None = None) -> str:
    """``PPO`` for the plain baseline, ``emerald (PPO)`` otherwise, as in the paper's tables."""
    text = agent.upper() if method == PLAIN_METHOD else f"{method} ({agent.upper()})"
    return f"{text} [{preset}]" if preset else text


def score(result: dict[str, Any], metric: str) -> float:
    return float(result["success"] if metric == "success" else result["mean"])


# --- tables -------------------------------------------------------------------------------------
@dataclass
class Entry:
    """One table cell: a row (agent, method, preset) in a column (family, regime, env), over seeds."""

    family: str
    regime: str
    env: str | None
    agent: str
    method: str
    preset: str
    metric: str
    values: list[float] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    bold: bool = False
    p: float = math.nan
    gap: float = math.nan
    p_plain: float = math.nan

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return float(np.mean(self.values))

    @property
    def std(self) -> float:
        """Sample standard deviation over seeds (0 for a single seed)."""
        return float(np.std(self.values, ddof=1)) if self.n > 1 else 0.0

    @property
    def sem(self) -> float:
        """Standard error of the mean over seeds (the paper's Meta-World tables)."""
        return self.std / math.sqrt(self.n)

    @property
    def column(self) -> tuple[str, str, str | None]:
        return self.family, self.regime, self.env


def collect(runs: Sequence[Run], *, regimes: Sequence[str] | None = None, per_env: bool = False) -> list[Entry]:
    """Entries of the regime table (or, with ``per_env``, of the per-environment table)."""
    table: dict[tuple, Entry] = {}
    for run in sorted(runs, key=lambda r: r.results["seed"]):
        for regime, res in run.results["regimes"].items():
            if regimes is not None and regime not in regimes:
                continue
            cells = res["envs"].items() if per_env else [(None, res)]
            for env, value in cells:
                key = (run.family, regime, env, *run.row)
                entry = table.setdefault(key, Entry(run.family, regime, env, *run.row, metric=run.metric))
                entry.values.append(score(value, run.metric))
                entry.seeds.append(int(run.results["seed"]))
    return list(table.values())


def welch_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Welch's t-test p-value; NaN where it is undefined (fewer than 2 seeds, no variance)."""
    from scipy.stats import ttest_ind

    if len(a) < 2 or len(b) < 2:
        return math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(ttest_ind(a, b, equal_var=False).pvalue)


def mark_best(entries: Sequence[Entry], alpha: float = 0.01) -> None:
    """Bold the best row of each (column, agent) group where it beats every other row at p < alpha.

    Each row's ``p`` is its p-value against the group's best; the best row's ``p`` is its largest.
    """
    groups: dict[tuple, list[Entry]] = {}
    for e in entries:
        groups.setdefault((e.column, e.agent), []).append(e)
    for group in groups.values():
        best = max(group, key=lambda e: e.mean)
        others = [e for e in group if e is not best]
        for e in others:
            e.p = welch_p(best.values, e.values)
        if others:
            ps = [e.p for e in others]
            best.p = max(ps)
            best.bold = all(p < alpha for p in ps)  # NaN compares False: no bold without a test


GAP_ALPHA = 0.05
"""Welch p below which the oracle's lead over plain counts as a gap to close."""


def gap_closed(value: float, plain: float, oracle: float) -> float:
    """``(value - plain) / (oracle - plain)`` in %: 0 is plain PPO / SAC, 100 the oracle.

    NaN unless the oracle is above plain: then there is no gap to close (CartPole's oracle, at the cpu
    preset, does worse than plain SAC on the unseen tasks), and a ratio over a negative span would read
    a method worse than plain as closing the gap.
    """
    span = oracle - plain
    return 100.0 * (value - plain) / span if span > 0 else math.nan


def gap_text(gap: float) -> str:
    """A gap-closed cell: the whole percent (``-0.3`` reads ``0%``), blank where the gap is undefined."""
    return "" if math.isnan(gap) else f"{round(gap) + 0}%"


def mark_gap_closed(entries: Sequence[Entry]) -> None:
    """Set each row's Welch p against the plain row and, where an oracle row exists, its gap closed.

    Rows are compared within their column, agent and preset: plain SAC is the baseline of the SAC
    rows only. Without a plain row both stay NaN; without an oracle row only ``p_plain`` is set. The gap
    is defined only where the oracle beats plain significantly (Welch p < ``GAP_ALPHA``, so at least two
    seeds each): a gap within the seed spread (Pendulum's at the cpu preset) would turn noise into
    percentages like -5000%.
    """
    groups: dict[tuple, dict[str, Entry]] = {}
    for e in entries:
        groups.setdefault((e.column, e.agent, e.preset), {})[e.method] = e
    for group in groups.values():
        plain, oracle = group.get(PLAIN_METHOD), group.get(ORACLE_METHOD)
        if plain is None:
            continue
        for e in group.values():
            if e is not plain:
                e.p_plain = welch_p(e.values, plain.values)
        if oracle is not None and oracle.p_plain < GAP_ALPHA:
            for e in group.values():
                e.gap = gap_closed(e.mean, plain.mean, oracle.mean)


def table_rows(entries: Sequence[Entry]) -> list[tuple[str, str, str]]:
    """Rows grouped by agent; the plain baseline first in each group, then the methods by name."""
    rows = {(e.agent, e.method, e.preset) for e in entries}
    return sorted(rows, key=lambda r: (r[0], r[1] != PLAIN_METHOD, r[1], r[2]))


def _columns(entries: Sequence[Entry]) -> list[tuple[str, str, str | None]]:
    return list(dict.fromkeys(e.column for e in sorted(entries, key=lambda e: e.family)))


def _fmt(value: float, metric: str) -> str:
    return f"{value:.2f}" if metric == "success" else f"{value:.1f}"


def mean_spread_text(mean: float, spread: float, n: int, decimals: int = 1) -> str:
    """``mean ± spread`` over ``n`` seeds; the mean alone for one seed, which has no spread to show."""
    text = f"{mean:.{decimals}f}"
    return text + f" ± {spread:.{decimals}f}" if n > 1 else text


def _cell_text(e: Entry, common_n: int | None, spread: str) -> str:
    text = mean_spread_text(e.mean, e.sem if spread == "sem" else e.std, e.n, 2 if e.metric == "success" else 1)
    if common_n is None:
        text += f" (n={e.n})"
    return f"**{text}**" if e.bold else text


def gap_cells(e: Entry | None) -> list[str]:
    """The gap-closed and p-against-plain cells of one row (blank where undefined)."""
    if e is None:
        return ["", ""]
    return [gap_text(e.gap), "" if math.isnan(e.p_plain) else f"{e.p_plain:.2g}"]


def markdown_table(entries: Sequence[Entry], spread: str = "std") -> str:
    """Rows = method (agent), columns = family / regime (/ env); mean ± std (or sem) over seeds.

    A column with a plain and an oracle row (``mark_gap_closed``) is followed by its gap closed and
    each row's Welch p against plain.
    """
    if not entries:
        return "(no results)\n"
    rows, cols = table_rows(entries), _columns(entries)
    presets = {r[2] for r in rows}
    ns = {e.n for e in entries}
    common_n = ns.pop() if len(ns) == 1 else None
    index = {(e.column, (e.agent, e.method, e.preset)): e for e in entries}
    gapped = ({e.column for e in entries if e.method == ORACLE_METHOD}
              & {e.column for e in entries if e.method == PLAIN_METHOD})
    head = ["method"]
    for c in cols:
        name = " ".join(x for x in c if x)
        head += [name, f"{name} gap closed", f"{name} p vs plain"] if c in gapped else [name]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [label(row[0], row[1], row[2] if len(presets) > 1 else None)]
        for c in cols:
            e = index.get((c, row))
            cells.append(_cell_text(e, common_n, spread) if e else "")
            cells += gap_cells(e) if c in gapped else []
        lines.append("| " + " | ".join(cells) + " |")
    seeds = f"{common_n} seed{'s' if common_n != 1 else ''}" if common_n else "n seeds"
    what = "standard error" if spread == "sem" else "std"
    note = ("; gap closed: (method - plain) / (oracle - plain), same agent, blank unless the oracle beats plain "
            f"at Welch p < {GAP_ALPHA}") if gapped else ""
    return "\n".join(lines) + (f"\n\nMean ± {what} over {seeds}; bold: best of its agent group, Welch p < alpha"
                               f"{note}.\n")


def write_csv(entries: Sequence[Entry], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["family", "regime", "env", "method", "agent", "preset", "label", "metric", "n", "mean", "std",
                    "sem", "bold", "p_vs_best", "gap_closed", "p_vs_plain", "seeds", "values"])
        for e in entries:
            w.writerow([e.family, e.regime, e.env or "", e.method, e.agent, e.preset, label(e.agent, e.method),
                        e.metric, e.n, f"{e.mean:.6g}", f"{e.std:.6g}", f"{e.sem:.6g}", int(e.bold),
                        *("" if math.isnan(x) else f"{x:.4g}" for x in (e.p, e.gap, e.p_plain)),
                        ";".join(map(str, e.seeds)),
                        ";".join(f"{v:.6g}" for v in e.values)])


# --- IQM ----------------------------------------------------------------------------------------
def iqm_with_ci(scores: np.ndarray, n_boot: int = 2000, confidence: float = 0.95,
                seed: int = 0) -> tuple[float, float, float]:
    """IQM of a (seeds, envs) score matrix and its percentile-bootstrap interval over seeds."""
    from scipy.stats import trim_mean

    point = float(trim_mean(scores.ravel(), 0.25))
    n = scores.shape[0]
    if n < 2:
        return point, point, point
    idx = np.random.default_rng(seed).integers(n, size=(n_boot, n))
    stats = trim_mean(scores[idx].reshape(n_boot, -1), 0.25, axis=1)
    lo, hi = np.quantile(stats, [(1 - confidence) / 2, (1 + confidence) / 2])
    return point, float(lo), float(hi)


def iqm_rows(runs: Sequence[Run], regimes: Sequence[str] | None, n_boot: int = 2000) -> list[dict[str, Any]]:
    """One row per (family, regime, method, agent, preset): IQM over seeds x envs with its 95% CI."""
    out = []
    per_env = collect(runs, regimes=regimes, per_env=True)
    groups: dict[tuple, list[Entry]] = {}
    for e in per_env:
        groups.setdefault((e.family, e.regime, e.agent, e.method, e.preset), []).append(e)
    for (family, regime, agent, method, preset), envs in groups.items():
        n = min(e.n for e in envs)
        scores = np.array([e.values[:n] for e in envs]).T
        point, lo, hi = iqm_with_ci(scores, n_boot)
        out.append({"family": family, "regime": regime, "method": method, "agent": agent, "preset": preset,
                    "label": label(agent, method), "n": n, "iqm": point, "ci_low": lo, "ci_high": hi,
                    "metric": envs[0].metric})
    return out


def iqm_markdown(rows: Sequence[dict[str, Any]]) -> str:
    lines = ["| family | regime | method | seeds | IQM [95% CI] |", "|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["family"], r["regime"], r["agent"], r["method"] != PLAIN_METHOD,
                                         r["method"])):
        f = r["metric"]
        lines.append(f"| {r['family']} | {r['regime']} | {r['label']} | {r['n']} | {_fmt(r['iqm'], f)} "
                     f"[{_fmt(r['ci_low'], f)}, {_fmt(r['ci_high'], f)}] |")
    return "\n".join(lines) + "\n"


# --- figures ------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _band(ax, xs: Sequence[float], series: Sequence[Sequence[float]], name: str) -> None:
    mean = np.array([np.mean(v) for v in series])
    std = np.array([np.std(v, ddof=1) if len(v) > 1 else 0.0 for v in series])  # as in the tables
    line = ax.plot(xs, mean, marker="o", markersize=3, label=name)[0]
    ax.fill_between(xs, mean - std, mean + std, color=line.get_color(), alpha=0.2)


def _family_rows(runs: Sequence[Run], family: str) -> dict[tuple, list[Run]]:
    rows: dict[tuple, list[Run]] = {}
    for r in runs:
        if r.family == family:
            rows.setdefault(r.row, []).append(r)
    return dict(sorted(rows.items(), key=lambda kv: (kv[0][0], kv[0][1] != PLAIN_METHOD, kv[0][1])))


def learning_curve(run: Run, regime: str, metric: str | None = None) -> dict[int, float]:
    """Env steps (offline included) -> regime score at each evaluation, the final one last; ``metric``
    ``return`` gives the mean return of a family scored by success."""
    metric = metric or run.metric
    key = f"{regime}/success" if metric == "success" else f"{regime}/mean"
    points = {int(m["env_steps"]): float(m[key]) for m in RunDir(run.path).metrics()
              if m.get("phase") == "eval" and key in m}
    points[int(run.results["env_steps"]["total"])] = score(run.results["regimes"][regime], metric)
    return dict(sorted(points.items()))


def plot_learning_curves(runs: Sequence[Run], family: str, path: Path) -> Path:
    """One panel per regime: mean ± std over seeds at each evaluation step, one line per row."""
    plt = _pyplot()
    regimes = list(next(r for r in runs if r.family == family).results["regimes"])
    fig, axes = plt.subplots(1, len(regimes), figsize=(4.5 * len(regimes), 3.6), squeeze=False)
    for ax, regime in zip(axes[0], regimes, strict=True):
        for (agent, method, _), group in _family_rows(runs, family).items():
            curves = [learning_curve(r, regime) for r in group if regime in r.results["regimes"]]
            xs = sorted({x for c in curves for x in c})
            _band(ax, xs, [[c[x] for c in curves if x in c] for x in xs], label(agent, method))
        ax.set_title(f"{family}: {regime}")
        ax.set_xlabel("env transitions (offline included)")
        ax.set_ylabel("success rate" if runs[0].metric == "success" else "return")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _trial_length(run: Run) -> int:
    """Episodes per evaluation trial of ``run`` (1 for methods that do not adapt across episodes)."""
    regime = next(iter(run.results["regimes"].values()))
    return len(next(iter(regime["envs"].values()))["by_episode_in_trial"])


def plot_adaptation(runs: Sequence[Run], family: str, path: Path) -> Path | None:
    """Return by episode within a trial, per regime, for rows whose trials span several episodes."""
    def curve(run: Run, regime: str) -> list[float]:
        envs = run.results["regimes"][regime]["envs"].values()
        return np.mean([e["by_episode_in_trial"] for e in envs], axis=0).tolist()

    rows = {k: g for k, g in _family_rows(runs, family).items() if _trial_length(g[0]) > 1}
    if not rows:
        return None
    plt = _pyplot()
    regimes = list(next(iter(rows.values()))[0].results["regimes"])
    fig, axes = plt.subplots(1, len(regimes), figsize=(4.5 * len(regimes), 3.6), squeeze=False)
    for ax, regime in zip(axes[0], regimes, strict=True):
        for (agent, method, _), group in rows.items():
            curves = [curve(r, regime) for r in group]
            k = min(map(len, curves))
            _band(ax, list(range(1, k + 1)), [[c[i] for c in curves] for i in range(k)], label(agent, method))
        ax.set_title(f"{family}: {regime}")
        ax.set_xlabel("episode within the trial")
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.set_ylabel("return")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def rollout_observations(trainer: Any, task: Any, steps: int, seed: int,
                         carried: list[Any] | None = None) -> np.ndarray:
    """The first ``steps`` observations the trained policy sees on ``task`` (through the method's pipeline).

    ``carried``, if given, receives the state the agent returns for each observation (a recurrent policy's
    hidden state after reading it; None for the others)."""
    from metazoo.envs import make_vec_env
    from metazoo.interfaces import TaskDistribution

    dist = TaskDistribution(name=task.id, tasks=(task,))
    venv = trainer.method.wrap_env(
        make_vec_env(trainer.sampler, [dist], n_envs=1, action_kind=trainer.action_kind,
                     episodes_per_trial=trainer.method.episodes_per_trial, schedules=[[task]], seed=seed),
        training=False,
    )
    obs = venv.reset()
    seen, state, starts = [np.asarray(obs[0]).ravel()], None, np.ones(1, dtype=bool)
    while True:
        actions, state = trainer.agent.predict(obs, state=state, episode_start=starts, deterministic=True)
        if carried is not None:
            carried.append(None if state is None else np.array(state, copy=True))
        if len(seen) == steps:
            break
        obs, _, starts, _ = venv.step(actions)
        seen.append(np.asarray(obs[0]).ravel())
    venv.close()
    return np.stack(seen)


def pca_project(points: np.ndarray, k: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Projection of ``points`` (N, d) onto its first min(k, d) principal axes, and their variance shares."""
    centred = points - points.mean(axis=0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    k = min(k, vt.shape[0])
    share = s**2 / max(float((s**2).sum()), 1e-12)
    return centred @ vt[:k].T, share[:k]


def latent_pca(run_path: Path, path: Path, *, steps: int = 50, train_tasks: int = 5,
               test_regime: str | None = None) -> Path | None:
    """The paper's Figure 6 for one run whose method has an ARM; None for other methods."""
    from metazoo.interfaces import ARM
    from metazoo.progress import Progress
    from metazoo.train import Trainer

    trainer = Trainer.resume(run_path, Progress(enabled=False), lock=False)  # reads the run, writes nothing
    if not isinstance(getattr(trainer.method, "arm", None), ARM) or not trainer.load_latest():
        return None
    sets = trainer.sets
    pool = [t for d in sets[TRAIN] for t in d.tasks]
    chosen = [pool[i] for i in np.unique(np.linspace(0, len(pool) - 1, train_tasks).round().astype(int))]
    regime = test_regime or next((r for r in sets if r != TRAIN), None)
    tests = [d.tasks[0] for d in sets[regime]] if regime else []
    seed = trainer.exp.settings.seed + 20_000
    trajectories = [(t, TRAIN, rollout_observations(trainer, t, steps, seed)) for t in chosen]
    trajectories += [(t, regime, rollout_observations(trainer, t, steps, seed)) for t in tests]
    projected, share = pca_project(np.concatenate([x for _, _, x in trajectories]), 3)
    plt = _pyplot()
    fig = plt.figure(figsize=(6.5, 5.5))
    ax = fig.add_subplot(projection="3d" if projected.shape[1] == 3 else None)
    cmaps = {TRAIN: plt.get_cmap("Blues"), regime: plt.get_cmap("Reds")}
    counts = {TRAIN: len(chosen), regime: max(len(tests), 1)}
    index = {TRAIN: 0, regime: 0}
    for i, (task, kind, _) in enumerate(trajectories):
        part = projected[i * steps:(i + 1) * steps]
        if part.shape[1] == 1:
            part = np.column_stack([np.arange(steps), part])
        index[kind] += 1
        color = cmaps[kind](0.35 + 0.6 * index[kind] / counts[kind])
        ax.plot(*part.T, marker="o", markersize=2, linewidth=0.8, color=color, label=f"{kind}: {task.id}")
    ax.set_xlabel(f"PC1 ({100 * share[0]:.1f}%)")
    if len(share) > 1:
        ax.set_ylabel(f"PC2 ({100 * share[1]:.1f}%)")
    if len(share) > 2:
        ax.set_zlabel(f"PC3 ({100 * share[2]:.1f}%)")
    r = trainer.exp.settings
    ax.set_title(f"{r.method} ({r.agent.upper()}) on {r.family}, seed {r.seed}: first {steps} steps")
    ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# --- the report ---------------------------------------------------------------------------------
def _test_regimes(runs: Sequence[Run], regimes: Sequence[str] | None) -> list[str]:
    if regimes:
        return list(regimes)
    every = dict.fromkeys(r for run in runs for r in run.results["regimes"])
    return [r for r in every if r != TRAIN] or list(every)


def write_report(paths: Iterable[str | Path], out: str | Path, *, figures: bool = True, pca: bool = True,
                 iqm: bool = False, alpha: float = 0.01, regimes: Sequence[str] | None = None,
                 n_boot: int = 2000, pca_steps: int = 50, pca_train_tasks: int = 5, spread: str = "std") -> str:
    """Write tables (Markdown, CSV) and figures to ``out``; returns the Markdown report."""
    runs = load_runs(paths)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    chosen = _test_regimes(runs, regimes)
    main = collect(runs, regimes=chosen)
    mark_best(main, alpha)
    mark_gap_closed(main)
    write_csv(main, out / "table.csv")
    parts = [f"# Results of {len(runs)} runs\n", "## Test regimes\n", markdown_table(main, spread)]
    envs = collect(runs, per_env=True)
    mark_best(envs, alpha)
    mark_gap_closed(envs)
    write_csv(envs, out / "envs.csv")
    for family in sorted({r.family for r in runs}):
        mine = [e for e in envs if e.family == family]
        parts += [f"## {family}: per test environment\n", markdown_table(mine, spread)]
    (out / "table.md").write_text(markdown_table(main, spread))
    if iqm:
        rows = iqm_rows(runs, chosen, n_boot)
        _write_iqm_csv(rows, out / "iqm.csv")
        parts += ["## IQM over seeds x environments (95% bootstrap CI)\n", iqm_markdown(rows)]
    if figures:
        parts += ["## Figures\n", *_figures(runs, out, pca, pca_steps, pca_train_tasks)]
    text = "\n".join(parts)
    (out / "report.md").write_text(text)
    return text


def _write_iqm_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["family"])
        w.writeheader()
        w.writerows(rows)


def _figures(runs: Sequence[Run], out: Path, with_pca: bool, steps: int, train_tasks: int) -> list[str]:
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    links = []
    for family in sorted({r.family for r in runs}):
        made = [plot_learning_curves(runs, family, fig_dir / f"learning-{family}.png"),
                plot_adaptation(runs, family, fig_dir / f"adaptation-{family}.png")]
        if with_pca:
            for group in _family_rows(runs, family).values():
                first = min(group, key=lambda r: r.results["seed"])
                name = f"pca-{family}-{first.results['method']}-{first.results['agent']}-s{first.results['seed']}"
                made.append(latent_pca(first.path, fig_dir / f"{name}.png", steps=steps, train_tasks=train_tasks))
        links += [f"![{p.stem}](figures/{p.name})\n" for p in made if p is not None]
    return links


def cmd_report(args: argparse.Namespace) -> int:
    regimes = [r for r in (args.regimes or "").split(",") if r] or None
    if regimes == ["all"]:
        regimes = list(dict.fromkeys(r for run in load_runs(args.run_dirs) for r in run.results["regimes"]))
    write_report(args.run_dirs, args.out, figures=args.figures, pca=args.pca and args.figures, iqm=args.iqm,
                 alpha=args.alpha, regimes=regimes, n_boot=args.bootstrap, pca_steps=args.pca_steps,
                 pca_train_tasks=args.pca_train_tasks, spread=args.spread)
    print((Path(args.out) / "table.md").read_text(), end="")
    print(f"[report] {Path(args.out) / 'report.md'} (tables .md/.csv, figures/)")
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("report", help="paper-style tables (Markdown, CSV) and figures over finished runs")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories, or folders that hold them")
    p.add_argument("--out", default="report", help="output folder (default: report)")
    p.add_argument("--regimes", help="comma-separated regimes of the main table (default: every test regime; "
                                     "'all' adds train)")
    p.add_argument("--alpha", type=float, default=0.01, help="Welch's t-test level for bold (default: 0.01)")
    p.add_argument("--spread", choices=("std", "sem"), default="std",
                   help="after the ±: std over seeds (Tables 1, 2) or its standard error (Tables 3, 4)")
    p.add_argument("--iqm", action="store_true", help="add IQM tables with bootstrap confidence intervals")
    p.add_argument("--bootstrap", type=int, default=2000, help="bootstrap resamples for the IQM (default: 2000)")
    p.add_argument("--no-figures", dest="figures", action="store_false", help="tables only")
    p.add_argument("--no-pca", dest="pca", action="store_false", help="skip the latent PCA (it loads checkpoints)")
    p.add_argument("--pca-steps", type=int, default=50, help="steps per task in the PCA (default: 50)")
    p.add_argument("--pca-train-tasks", type=int, default=5, help="train tasks in the PCA (default: 5)")
    p.set_defaults(func=cmd_report)


__all__ = ["Entry", "Run", "add_parser", "collect", "gap_cells", "gap_closed", "gap_text", "iqm_with_ci",
           "load_runs", "mark_best", "mark_gap_closed", "markdown_table", "pca_project", "write_report"]
