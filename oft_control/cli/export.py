"""``oft export RESULT --format csv``: a saved result as CSV files, one per signal group."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    """``oft export``: a saved result as CSV files for the user's own tools."""
    p = sub.add_parser(
        "export", help="export a results folder as CSV files (joints, parameters, controller)",
        description="Write a saved result (verified like oft animate: a tampered folder is "
                    "refused) as one CSV file per signal group: joints.csv (t, q, q_desired, "
                    "error, v, v_desired, tau_cmd, tau_applied per joint), parameters.csv "
                    "(t, θ̂) and controller.csv (t, ϑ, z). Each has '#' comment lines, then "
                    "a header row of 'name [unit]' columns; pandas reads it with "
                    "pandas.read_csv(path, comment=\"#\"). The files go into the result folder "
                    "(listed in its manifest) or into --out; a file oft did not write is never "
                    "overwritten.")
    p.add_argument("result", type=Path, metavar="RESULT_DIR", help="a folder written by oft run")
    p.add_argument("--format", default="csv", choices=["csv"], help="file format (default csv)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for the files (default: the result folder)")
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    """Run ``oft export``."""
    from ..results.export import PANDAS_HINT, export_result

    paths = export_result(args.result, args.out, args.format)
    for path in paths:
        print(f"wrote {path}")
    print(f"read with {PANDAS_HINT}")
    return 0
