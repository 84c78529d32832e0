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
