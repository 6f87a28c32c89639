#!/usr/bin/env python3
"""Every arm that `oft robots` lists, run as ``oft run --robot NAME`` would run it: default
(margin-sized) gains, the ``home`` trajectory, θ̂(0) = 0.8 θ, 20 s, by default sampled at
1 kHz on a 16-bit encoder. Prints one row per arm (status, final error, settling time, time
clipped, the sampled loop's bounds g* and g*_Γ of the gains used, docs/theory.md §8) and a
count; an arm that ``oft run`` refuses is listed with the reason.

    python scripts/survey_arms.py [--workers 2] [--continuous] [--duration 20]
                                  [--sample-rate 1000] [--encoder-counts 65536] [ROBOT …]

The table of docs/survey.md is this script's output.
"""

from __future__ import annotations

import argparse
import logging
import re
import time
from concurrent.futures import ProcessPoolExecutor

SETTLED_BELOW = 1e-3
"""rad: an arm settles when its final error (max |q̃| over the last 2 s) is below this."""


def survey_row(name: str, duration: float, sample_rate: float | None,
               encoder_counts: int | None) -> dict:
    """One arm's run as a row: name, status ('ok', 'diverged', 'refused'), final error (rad),
    settling time (s or None), clipped fraction, wall time (s), and the message."""
    from oft_control.errors import OftError
    from oft_control.experiments.run_spec import RunSpec, build_run, simulate_built
    from oft_control.simulation import SensorModel
    from oft_control.tuning.objective import StabilityCheck

    sensor = SensorModel(sample_rate_hz=sample_rate,
                         encoder_counts_per_rev=encoder_counts if sample_rate else None)
    start = time.perf_counter()
    try:
        built = build_run(RunSpec(robot=name, duration=duration, sensor=sensor))
        result = simulate_built(built)
    except OftError as exc:
        return {"robot": name, "status": "refused", "message": str(exc),
                "wall_s": time.perf_counter() - start}
    m = result.metrics()
    bounds = StabilityCheck(built).factors(built.controller.gains)
    return {"robot": name, "status": m["status"], "final": m["final_error_rad"],
            "settle": m["settling_time_s"], "clipped": m["saturated_fraction"],
            "t_end": float(result.t[-1]), "message": m["message"], "bounds": bounds,
            "wall_s": time.perf_counter() - start}


def format_table(rows: list[dict]) -> str:
    """A Markdown table of the rows and a count of diverged and settled arms."""
    lines = ["| arm | status | final error (rad) | settling (s) | clipped | g*, g*_Γ | wall (s) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["status"] == "refused":
            reason = re.sub(r"\S*/(\w+\.urdf)", r"\1", r["message"]).replace("|", "/")[:90]
            lines.append(f"| {r['robot']} | refused: {reason} | | | | | "
                         f"{r['wall_s']:.0f} |")
            continue
        status = r["status"] if r["status"] == "ok" else f"{r['status']} at {r['t_end']:.2f} s"
        settle = "not settled" if r["settle"] is None else f"{r['settle']:.2f}"
        bounds = ", ".join(f"{v:.3g}" for v in r["bounds"].values()) or "—"
        lines.append(f"| {r['robot']} | {status} | {r['final']:.2e} | {settle} | "
                     f"{100 * r['clipped']:.2f} % | {bounds} | {r['wall_s']:.0f} |")
    ran = [r for r in rows if r["status"] != "refused"]
    diverged = [r["robot"] for r in ran if r["status"] != "ok"]
    settled = [r for r in ran if r["status"] == "ok" and r["settle"] is not None
               and r["final"] < SETTLED_BELOW]
    lines.append("")
    lines.append(f"{len(ran)} arms run ({len(rows) - len(ran)} refused): {len(diverged)} "
                 f"diverged{' (' + ', '.join(diverged) + ')' if diverged else ''}, "
                 f"{len(settled)} of {len(ran)} ({100 * len(settled) / max(len(ran), 1):.0f} %) "
                 f"settle below {SETTLED_BELOW:g} rad")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the survey and print its table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("robots", nargs="*", help="arms to run (default: every arm of oft robots)")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated time, s")
    p.add_argument("--sample-rate", type=float, default=1000.0, help="controller rate, Hz")
    p.add_argument("--encoder-counts", type=int, default=65536, help="encoder counts per rev")
    p.add_argument("--continuous", action="store_true",
                   help="continuous-time feedback on exact positions instead")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    if args.robots:
        names = args.robots
    else:
        from oft_control.model.catalog import available_robots
        names = [e.name for e in available_robots()]
    rate = None if args.continuous else args.sample_rate
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        rows = list(pool.map(survey_row, names, [args.duration] * len(names),
                             [rate] * len(names), [args.encoder_counts] * len(names)))
    sensor = ("continuous time, exact q" if rate is None
              else f"{rate:g} Hz, {args.encoder_counts} counts/rev")
    print(f"survey: {len(names)} arms, default gains and trajectory (T1 on two_link, home "
          f"otherwise), θ̂(0) = 0.8 θ, "
          f"{args.duration:g} s, {sensor}")
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
