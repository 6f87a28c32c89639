#!/usr/bin/env python3
"""Speed benchmark (issue 6): the same as ``oft bench``; see ``oft bench --help``.

    OMP_WAIT_POLICY=PASSIVE python scripts/bench.py              # full table (~3–5 min)
    python scripts/bench.py --quick                               # a smaller, faster table
"""

import os
import sys

# OpenMP workers of pin.abaInParallel must sleep, not spin, while Python runs between calls.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from oft_control.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
