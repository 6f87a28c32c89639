"""``oft bench``: the speed benchmark (prints a Markdown table)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .args import non_negative_int, positive_float


def add_parser(sub) -> None:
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
    p.add_argument("--batch-robot", default="two_link", choices=["two_link", "ur5", "panda"],
                   help="arm of the batch (default two_link; ur5 for the tuning-scale figure)")
    p.add_argument("--no-plants", action="store_true",
                   help="skip the plant rows (friction cost, MuJoCo real-time factor)")
    p.add_argument("--online-ticks", type=non_negative_int, default=100_000, metavar="N",
                   help="ticks per OnlineController.step latency row (default 100000; 0 "
                        "skips the online rows)")
    p.add_argument("--no-command", action="store_true",
                   help="skip the whole-command columns (each robot's `oft run --no-plots` "
                        "timed in a fresh process, with its stages)")
    p.add_argument("--quick", action="store_true",
                   help="small settings: 1 rep, batch of 100 × 5 s, solve_ivp over 5 s")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="also write every figure as JSON (a new file, or one oft bench wrote and nobody "
                        "edited; anything else is refused)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    """Run ``oft bench``."""
    from ..bench import ROBOTS, check_json_target, run_bench, save_json
    from ..errors import ConfigError
    if args.json is not None:          # refused before minutes of timing, not after
        check_json_target(args.json)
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
                        plants=not args.no_plants, batch_robot=args.batch_robot,
                        online_ticks=args.online_ticks,
                        command=not args.no_command,
                        log=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(figures["report"])
    if args.json:
        save_json(figures, args.json)
    return 0

