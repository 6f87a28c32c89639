"""``oft plot RESULT``: the figures of a saved run (those ``oft run`` draws), redrawn."""

from __future__ import annotations

from pathlib import Path


def add_parser(sub) -> None:
    """``oft plot``: redraw the run figures of a saved result."""
    p = sub.add_parser(
        "plot", help="draw the run figures of a results folder (e.g. one run with --no-plots)",
        description="Draw the four figures oft run draws (tracking, tracking error, parameter "
                    "estimates, torques) from a saved result, verified like oft animate (a "
                    "tampered folder is refused). They go into the result folder (listed in "
                    "its manifest, replacing the earlier figures) or into --out; a file oft "
                    "did not write is never overwritten.")
    p.add_argument("result", type=Path, metavar="RESULT_DIR", help="a folder written by oft run")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="folder for the figures (default: the result folder)")
    p.set_defaults(func=cmd_plot)


def figure_bytes(result) -> dict[str, bytes]:
    """The run figures of `result` as PNG bytes by file name (those of
    `viz.plots.save_figures`, drawn side by side by `viz.figure_workers.FigureWorkers` when a
    core is free)."""
    import tempfile

    from ..viz.figure_workers import FigureWorkers

    with tempfile.TemporaryDirectory(prefix="oft-plot-") as tmp, FigureWorkers() as workers:
        return {path.name: path.read_bytes() for path in workers.save(result, Path(tmp))}


def cmd_plot(args) -> int:
    """Run ``oft plot``."""
    from ..results.storage import load_result, write_owned_files

    result = load_result(args.result)
    paths = write_owned_files(args.result if args.out is None else args.out,
                              figure_bytes(result))
    for path in paths:
        print(f"wrote {path}")
    return 0
