"""Builds the results ledger, docs/results.md, from its template and the committed runs.

    python benchmarks/make_ledger.py            # writes docs/results.md
    python benchmarks/make_ledger.py --check    # exits 1 if docs/results.md is not what the template gives

The template, ``benchmarks/ledger.md.in``, is the ledger's prose with directives on lines of their own:

- ``@table ARGS``: what ``python benchmarks/paper_table.py ARGS`` prints (tables from run folders);
- ``@curves ARGS``: what ``python benchmarks/curve_table.py ARGS`` prints (learning curves from run folders);
- ``@tasks ARGS``: what ``python benchmarks/task_table.py ARGS`` prints (each row's return per task);
- ``@ablation``: the output of ``python benchmarks/ablation_table.py``;
- ``@include PATH``: a measurement saved by a benchmark script (``benchmarks/measurements/``).

So every table in the ledger is rebuilt from the run folders it names, and the prose sits beside it.
"""

from __future__ import annotations

import argparse
import glob
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
import curve_table  # noqa: E402 - the sibling scripts, imported once rather than run per table
import paper_table  # noqa: E402
import task_table  # noqa: E402

from metazoo.apps.report import load_runs  # noqa: E402

TEMPLATE = ROOT / "benchmarks" / "ledger.md.in"
LEDGER = ROOT / "docs" / "results.md"


def script_output(script: str, args: list[str]) -> str:
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], cwd=ROOT,
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"error: {script} {' '.join(args)} failed: {done.stderr.strip().splitlines()[-1:]}")
    return done.stdout.strip()


def expand(line: str) -> str:
    directive, _, rest = line.partition(" ")
    if directive in ("@table", "@curves", "@tasks"):  # globs are expanded here, relative to the repository
        argv = [x for a in shlex.split(rest) for x in (sorted(glob.glob(a, root_dir=ROOT)) if "*" in a else [a])]
        if directive == "@tasks":
            args = task_table.parser().parse_args(argv)
            return task_table.table(load_runs([str(ROOT / p) for p in args.paths]), args.regimes.split(","))
        if directive == "@curves":
            args = curve_table.parser().parse_args(argv)
            return curve_table.table(curve_table.runs_in([str(ROOT / p) for p in args.paths]),
                                     args.regimes.split(","), args.returns)
        args = paper_table.parser().parse_args(argv)
        return paper_table.table([str(ROOT / p) for p in args.paths], args.families, args.regimes,
                                 args.times).strip()
    if directive == "@ablation":
        return script_output("ablation_table.py", [])
    if directive == "@include":
        path = ROOT / rest.strip()
        if not path.is_file():
            raise SystemExit(f"error: the template includes {rest.strip()}, which does not exist; "
                             "rerun the benchmark that writes it or drop the line")
        return path.read_text().strip()
    return line


def build() -> str:
    lines = TEMPLATE.read_text().splitlines()
    return "\n".join(expand(line) if line.startswith("@") else line for line in lines).rstrip() + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare docs/results.md with the template")
    args = parser.parse_args()
    text = build()
    if args.check:
        if LEDGER.read_text() != text:
            raise SystemExit("docs/results.md is out of date; run python benchmarks/make_ledger.py")
        return
    tmp = LEDGER.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(LEDGER)
    print(f"wrote {LEDGER.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
