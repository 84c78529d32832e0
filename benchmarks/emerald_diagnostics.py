"""Kept for the results ledger's commands: the diagnostics live in ``metazoo_emerald.diagnose``.

    python benchmarks/emerald_diagnostics.py RUN [RUN ...]   # same as python -m metazoo_emerald.diagnose
"""

import sys

from metazoo_emerald.diagnose import main

if __name__ == "__main__":
    sys.exit(main())
