"""``oft experiment FILE``: run (or resume) an experiment file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import OftError
from .args import _sigterm_as_interrupt


def add_parser(sub) -> None:
    """``oft experiment FILE``: run (or resume) an experiment file."""
    p = sub.add_parser("experiment", help="run or resume an experiment file (TOML)",
                       description="Run the runs of an experiment file that are not finished "
                                   "yet, then write index.csv, comparison.md and figures.")
    p.add_argument("file", type=Path, help="experiment file (.toml), e.g. "
                                            "experiments/compare_two_link.toml")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="experiment folder (default: the file's [experiment] output, "
                        "else results/<name>)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: the file's [experiment] workers)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask distributed scheduler, e.g. tcp://host:8786")
    p.add_argument("--run", type=int, action="append", default=None, metavar="INDEX",
                   dest="only", help="run only this run index (repeatable)")
    p.add_argument("--list", action="store_true",
                   help="check the file and list its runs without running anything")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress on stderr (default: on; a bar on a terminal, a line at most "
                        "every 10 s otherwise)")
    p.add_argument("--force", action="store_true",
                   help="use an --out folder of another experiment (replaces only what oft "
                        "wrote there: runs of the same id, index.csv, comparison.md, figures)")
    p.set_defaults(func=cmd_experiment)


def cmd_experiment(args) -> int:
    """Run ``oft experiment``."""
    if args.workers is not None and args.workers < 1:
        raise OftError(f"--workers {args.workers}: expected a whole number ≥ 1")
    return _sigterm_as_interrupt(_experiment, args)


def _experiment(args) -> int:
    """``oft experiment`` once SIGTERM is handled."""
    from ..experiments.build import validate_runs
    from ..experiments.runner import run_experiment
    from ..experiments.spec import expand_runs, load_experiment
    spec = load_experiment(args.file)
    if args.list:
        runs = expand_runs(spec)
        validate_runs(spec, runs)
        for r in runs:
            point = " ".join(f"{k}={v}" for k, v in r.point.items())
            print(f"{r.run_id}  sample {r.sample}  {point}")
        print(f"{len(runs)} runs; the file is valid")
        return 0
    report = run_experiment(spec, output=args.out, workers=args.workers,
                            scheduler=args.scheduler, only=args.only,
                            figures=not args.no_plots, progress=args.progress,
                            force=args.force)
    print(report.table)
    print(f"{report.executed} runs done, {report.skipped} already finished, "
          f"{len(report.failed)} failed, in {report.wall_time_s:.1f} s; results in "
          f"{report.folder}")
    for run_id, message in report.failed:
        print(f"  failed: {run_id}: {message}", file=sys.stderr)
    return 1 if report.failed else 0

