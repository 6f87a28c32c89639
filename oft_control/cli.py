"""The ``oft`` command: ``oft run`` reproduces the paper's two-link experiment (and more)."""

from __future__ import annotations

import argparse
import logging
import os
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


def positive_float(text: str) -> float:
    """Parse a finite float > 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number > 0")
    return value


def non_negative_float(text: str) -> float:
    """Parse a finite float ≥ 0 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number ≥ 0")
    return value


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


def add_bench_parser(sub) -> None:
    """``oft bench``: the speed benchmark of issue 6 (prints a Markdown table)."""
    p = sub.add_parser("bench", help="speed benchmark: single runs, batches, solve_ivp ratio",
                       description="Time 20 s runs of the adaptive OFT on two_link, ur5 and "
                                   "panda, a batch of two-link runs, and a solve_ivp reference.")
    p.add_argument("--robots", default="two_link,ur5,panda",
                   help="comma-separated robots (default two_link,ur5,panda)")
    p.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                   help="simulated time of a single run, s (default 20)")
    p.add_argument("--reps", type=int, default=3, help="repetitions, median reported (default 3)")
    p.add_argument("--batch-size", type=int, default=1000, metavar="B",
                   help="runs in the batch (default 1000; 0 skips the batch)")
    p.add_argument("--batch-duration", type=positive_float, default=20.0, metavar="S",
                   help="simulated time of each batch run, s (default 20)")
    p.add_argument("--threads", type=int, default=None,
                   help="abaInParallel threads per batch process (default 1)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes sharing the batch (default: all CPUs)")
    p.add_argument("--no-ivp", action="store_true", help="skip the solve_ivp comparison")
    p.add_argument("--quick", action="store_true",
                   help="small settings: 1 rep, batch of 100 × 5 s, solve_ivp over 5 s")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="also write every figure as JSON")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    """Run ``oft bench``."""
    from .bench import ROBOTS, run_bench, save_json
    from .errors import ConfigError
    robots = [r for r in args.robots.split(",") if r]
    unknown = sorted(set(robots) - set(ROBOTS))
    if unknown:
        raise ConfigError(f"unknown bench robot(s) {unknown}; valid: {list(ROBOTS)}")
    if args.reps < 1 or args.batch_size < 0 or (args.threads is not None and args.threads < 1) \
            or (args.workers is not None and args.workers < 1):
        raise ConfigError(f"--reps {args.reps} must be ≥ 1, --batch-size {args.batch_size} ≥ 0, "
                          f"--threads {args.threads} and --workers {args.workers} ≥ 1")
    reps, size, bdur = args.reps, args.batch_size, args.batch_duration
    if args.quick:
        reps, size, bdur = 1, min(size, 100), min(bdur, 5.0)
    if os.environ.get("OMP_WAIT_POLICY", "").upper() != "PASSIVE":
        print("note: OMP_WAIT_POLICY is not PASSIVE: batched ABA threads may spin "
              "(export OMP_WAIT_POLICY=PASSIVE before starting Python)", file=sys.stderr)
    figures = run_bench(robots, duration=args.duration, reps=reps, batch_size=size,
                        batch_duration=bdur, threads=args.threads, workers=args.workers,
                        ivp=not args.no_ivp, ivp_duration=5.0 if args.quick else None,
                        log=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(figures["report"])
    if args.json:
        save_json(figures, args.json)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``oft`` argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="oft", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)
    add_run_parser(sub)
    add_bench_parser(sub)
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
