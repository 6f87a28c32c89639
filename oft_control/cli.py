"""The ``oft`` command: ``oft run`` reproduces the paper's two-link experiment (and more)."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from .errors import OftError
from .results import check_output_folder, save_result
from .scenarios import CONTROLLERS, RunSpec, fresh_result_dir, run

log = logging.getLogger("oft_control")


def float_list(text: str) -> tuple[float, ...]:
    """Parse ``a,b,…`` into floats (argparse type)."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers (e.g. 150,15)") from None
    return values


def _number(text: str, allow_zero: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value >= 0 if allow_zero else value > 0) or value == float("inf"):
        raise argparse.ArgumentTypeError(
            f"{text} must be a finite number {'≥' if allow_zero else '>'} 0")
    return value


def positive_float(text: str) -> float:
    """Parse a finite float > 0 (argparse type)."""
    return _number(text, allow_zero=False)


def non_negative_float(text: str) -> float:
    """Parse a finite float ≥ 0 (argparse type)."""
    return _number(text, allow_zero=True)


def add_run_parser(sub) -> None:
    """``oft run``: simulate one closed-loop run, print a summary, write a results folder."""
    p = sub.add_parser("run", help="simulate one run (default: the paper's two-link experiment)",
                       description="Simulate the adaptive OFT controller and write a results folder.")
    p.add_argument("--robot", default="two_link", help="robot name or URDF path (default two_link)")
    p.add_argument("--preset", default="recommended", choices=["recommended", "seed"],
                   help="gain preset (default recommended)")
    p.add_argument("--controller", default="adaptive_oft", choices=list(CONTROLLERS),
                   help="controller (default adaptive_oft)")
    p.add_argument("--trajectory", default="T1", choices=["T1", "T2", "T3"],
                   help="desired trajectory (default T1)")
    p.add_argument("--theta0-scale", type=non_negative_float, default=0.8, metavar="X",
                   help="initial estimate θ̂(0) = X·θ (default 0.8; 0 allowed)")
    p.add_argument("--q0-offset", type=float_list, default=None, metavar="A,B",
                   help="initial position offset q(0) − q_d(0), rad; write --q0-offset=-0.1,0.2")
    p.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                   help="simulated time, s (default 20)")
    p.add_argument("--dt", type=positive_float, default=1e-3, metavar="S",
                   help="RK4 step, s (default 0.001)")
    p.add_argument("--torque-limit", type=float_list, default=None, metavar="A,B",
                   help="torque limits per joint, N·m (default: the URDF's, 150,15)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="results folder (default: a fresh folder under results/)")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.set_defaults(func=cmd_run)


def cmd_run(args) -> int:
    """Run ``oft run``."""
    spec = RunSpec(robot=args.robot, trajectory=args.trajectory, preset=args.preset,
                   controller=args.controller, theta0_scale=args.theta0_scale,
                   q0_offset=args.q0_offset, duration=args.duration, dt=args.dt,
                   torque_limit=args.torque_limit)
    out = args.out or fresh_result_dir(Path("results"), f"{spec.robot}-{spec.preset}-{spec.trajectory}")
    check_output_folder(out)
    start = time.perf_counter()
    result = run(spec)
    sim_time = time.perf_counter() - start
    figures = None
    if not args.no_plots:
        from .plots import save_figures
        figures = save_figures
    save_result(result, out, figures=figures)
    print(format_summary(result.metrics(), spec, out, sim_time))
    return 0 if result.status == "ok" else 1


def format_summary(m: dict, spec: RunSpec, out: Path, wall: float) -> str:
    """A readable table of the run's metrics."""
    def vec(values, fmt="{:.1f}"):
        return "(" + ", ".join(fmt.format(v) for v in values) + ")"

    settle = m["settling_time_s"]
    rows = [
        ("robot / trajectory", f"{spec.robot} / {spec.trajectory}"),
        ("controller / preset", f"{spec.controller} / {spec.preset}"),
        ("θ̂(0)", f"{spec.theta0_scale:g} · θ"),
        ("status", m["status"] + (f" — {m['message']}" if m["message"] else "")),
        ("final error (last 2 s)", f"{m['final_error_rad']:.3e} rad"),
        ("settling time (1e-3 rad)", "not settled" if settle is None else f"{settle:.3f} s"),
        ("max error after 5 s", "n/a" if m["max_error_after_5s_rad"] is None
         else f"{m['max_error_after_5s_rad']:.3e} rad"),
        ("peak torque commanded", vec(m["peak_torque_cmd_Nm"]) + " N·m"),
        ("peak torque applied", vec(m["peak_torque_applied_Nm"]) + " N·m"),
        ("torque limit", vec(m["torque_limit_Nm"]) + " N·m"),
        ("time clipped", f"{m['saturated_time_s']:.3f} s ({100 * m['saturated_fraction']:.2f} %)"),
        ("θ true", vec(m["theta_true"], "{:.3f}")),
        ("θ̂ final", vec(m["theta_hat_final"], "{:.3f}")),
        ("wall time", f"{wall:.2f} s for {m['duration_s']:g} s simulated"),
        ("results", str(out)),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def add_experiment_parser(sub) -> None:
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
                   help="progress bar (default: only on a terminal)")
    p.set_defaults(func=cmd_experiment)


def cmd_experiment(args) -> int:
    """Run ``oft experiment``."""
    from .experiment_build import validate_runs
    from .experiment_spec import expand_runs, load_experiment
    from .experiments import run_experiment
    if args.workers is not None and args.workers < 1:
        raise OftError(f"--workers {args.workers}: expected a whole number ≥ 1")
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
                            figures=not args.no_plots, progress=args.progress)
    print(report.table)
    print(f"{report.executed} runs done, {report.skipped} already finished, "
          f"{len(report.failed)} failed, in {report.wall_time_s:.1f} s; results in "
          f"{report.folder}")
    for run_id, message in report.failed:
        print(f"  failed: {run_id}: {message}", file=sys.stderr)
    return 1 if report.failed else 0


def build_parser() -> argparse.ArgumentParser:
    """The ``oft`` argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="oft", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)
    add_run_parser(sub)
    add_experiment_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``oft`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except OftError as exc:
        print(f"oft {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"oft {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
