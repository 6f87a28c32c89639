"""Measure what `oft run --live` costs the simulation (README and docs/animation.md figures).

    python scripts/animation_live_overhead.py [REPEATS]     # in the venv

For the two-link arm and the Panda (20 s, `oft run` defaults otherwise), runs the simulation
without and with the live view (a real loopback meshcat server, no browser attached) and
prints the time loop's wall time (`SimResult.wall_time_s`, best of REPEATS, default 3), the
updates drawn and the time spent drawing inside the loop (what the live view costs the run;
on a busy machine the difference of the two loop times is mostly noise).
"""

from __future__ import annotations

import sys

import numpy as np

from oft_control.experiments.run_spec import RunSpec, build_run, simulate_built
from oft_control.viz.animation.live import LiveRun


def main() -> None:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    for robot in ("two_link", "panda"):
        built = build_run(RunSpec(robot=robot, duration=20.0))
        simulate_built(built)                                   # compile / warm up
        plain = min(simulate_built(built).wall_time_s for _ in range(repeats))
        q0 = built.trajectory.evaluate(0.0).q.reshape(-1)
        live = LiveRun(built.robot, built.trajectory, q0, 20.0)
        try:
            rows = []
            for _ in range(repeats):
                live.stream.updates, live.stream.busy_s = 0, 0.0
                live.stream._last_sent = -np.inf
                loop = simulate_built(built, on_step=live.stream).wall_time_s
                live.stream.flush()
                rows.append((loop, live.stream.updates, live.stream.busy_s))
        finally:
            live.close()
        loop, updates, busy = min(rows)
        print(f"{robot}: time loop {plain:.2f} s without the live view, {loop:.2f} s with it "
              f"({100 * (loop / plain - 1):+.1f} %); {updates} updates, {busy:.3f} s drawing "
              f"= {100 * busy / loop:.1f} % of the loop ({1e3 * busy / max(updates, 1):.1f} ms "
              f"per update)")


if __name__ == "__main__":
    main()
