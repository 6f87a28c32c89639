"""Write examples/trajectories/ur5_pick.csv: a UR5 pick-and-place as a planner would export it.

Six waypoints (home, above the pick, pick, above the pick, above the place, place, home),
joined by minimum-jerk (quintic) segments with short dwells, sampled at 50 Hz and written
with 6 decimals (µrad) as t,q_<joint>,… — the format `oft run --trajectory` reads
(docs/trajectories.md). Its jerk jumps at every segment boundary, as a planner's does: the
fit of `oft run` smooths that (knots 0.1 s apart).

    python scripts/make_example_trajectory.py [--out examples/trajectories/ur5_pick.csv]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint", "wrist_3_joint")
HOME = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)
ABOVE_PICK = (0.6, -1.2, 1.3, -1.7, -1.5708, 0.6)
PICK = (0.6, -1.0, 1.45, -2.0, -1.5708, 0.6)
ABOVE_PLACE = (-0.7, -1.25, 1.35, -1.65, -1.5708, -0.7)
PLACE = (-0.7, -1.05, 1.5, -2.0, -1.5708, -0.7)
PLAN = ((HOME, 0.5), (ABOVE_PICK, 1.4), (PICK, 0.8), (ABOVE_PICK, 0.8), (ABOVE_PLACE, 1.6),
        (PLACE, 0.8), (ABOVE_PLACE, 0.8), (HOME, 1.4))
"""(waypoint, duration of the segment that reaches it, s); the first entry is a dwell."""
DWELL = 0.3
"""Pause at each waypoint, s."""
RATE_HZ = 50.0


def min_jerk(s: np.ndarray) -> np.ndarray:
    """10 s³ − 15 s⁴ + 6 s⁵: from 0 to 1 at rest (velocity and acceleration 0) at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


def pick_and_place() -> tuple[np.ndarray, np.ndarray]:
    """(t, q): times (s) and positions (rad, one column per joint)."""
    stops, t_now = [(0.0, np.array(HOME))], PLAN[0][1]
    stops.append((t_now, np.array(HOME)))
    for waypoint, duration in PLAN[1:]:
        t_now += duration
        stops.append((t_now, np.array(waypoint)))
        t_now += DWELL
        stops.append((t_now, np.array(waypoint)))
    t = np.arange(0.0, stops[-1][0] + 0.5 / RATE_HZ, 1.0 / RATE_HZ)
    q = np.tile(np.array(HOME), (t.size, 1))
    for (t0, q0), (t1, q1) in zip(stops[:-1], stops[1:]):
        inside = (t >= t0) & (t <= t1)
        q[inside] = q0 + np.outer(min_jerk((t[inside] - t0) / (t1 - t0)), q1 - q0)
    return t, q


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("examples/trajectories/ur5_pick.csv"))
    args = parser.parse_args()
    t, q = pick_and_place()
    header = "t," + ",".join(f"q_{j}" for j in JOINTS)
    rows = "\n".join(f"{ti:.2f}," + ",".join(f"{x:.6f}" for x in qi) for ti, qi in zip(t, q))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(header + "\n" + rows + "\n")
    print(f"wrote {args.out}: {t.size} samples over {t[-1]:g} s, {len(JOINTS)} joints")


if __name__ == "__main__":
    main()
