"""Measure the size of the offline animation HTML (README figures).

    python scripts/animation_sizes.py [OUT_DIR]     # in the venv (source .venv/bin/activate)

Writes and measures: the two-link arm, paper experiment (20 s, `oft run` defaults), a UR5
(example-robot-data, DAE meshes) moving every joint sinusoidally for 20 s, a 20 s Panda run
(`oft run --robot panda` defaults), and 4-run comparisons on one page (20 s each: the two-link
arm under four controllers; the Panda under four controllers). At 30 frames/s, lowered so
that a page holds at most 1800 frames in all (4 runs: 450 frames each, 22.45 frames/s).
The UR5 motion is synthesised rather than simulated (``oft run --robot ur5 --html FILE``
animates a real run): the size depends on the meshes and the number of frames, not on the
motion, and the synthetic motion needs no 20 s simulation.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from oft_control.viz.animation import export_html
from oft_control.results.sim_result import SimResult
from oft_control.model.robot import Robot
from oft_control.experiments.run_spec import RunSpec, run


def ur5() -> Robot:
    """The example-robot-data UR5 with its URDF and mesh package folder."""
    import example_robot_data as erd

    wrapper = erd.load("ur5")
    urdf = Path(wrapper.urdf).resolve()
    share = next(p for p in urdf.parents if (p / "example-robot-data").is_dir())
    return Robot(wrapper.model, "ur5", urdf, (share,))


def sine_result(robot: Robot, duration: float, dt: float = 1e-3) -> SimResult:
    """Every joint q_i = A_i sin(2π·0.25 t), desired motion leading by 0.3 s."""
    t = np.arange(0.0, duration + dt / 2, dt)
    n = robot.nq
    amp = np.linspace(0.8, 0.3, n)
    q = pin.neutral(robot.model) + amp * np.sin(2 * np.pi * 0.25 * t)[:, None]
    qd = pin.neutral(robot.model) + amp * np.sin(2 * np.pi * 0.25 * (t + 0.3))[:, None]
    z = np.zeros_like(q)
    return SimResult(t=t, q=q, v=z, q_desired=qd, qd_desired=z, tau_cmd=z, tau_applied=z,
                     theta_hat=np.zeros((t.size, 0)), filter_output=z, controller_state=z,
                     theta_true=np.zeros(0), torque_limit=np.ones(n),
                     joint_names=robot.joint_names,
                     config={"robot": {"name": "ur5", "urdf": str(robot.urdf_path)}})


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    out.mkdir(parents=True, exist_ok=True)
    cases = [("two_link_20s.html", run(RunSpec(duration=20.0)), None)]
    robot = ur5()
    cases.append(("ur5_20s.html", sine_result(robot, 20.0), robot))
    controllers = ("adaptive_oft", "oft_fixed_model", "pd_fd", "pd_fd_gravity")
    panda = [run(RunSpec(robot="panda", duration=20.0, controller=c)) for c in controllers]
    cases.append(("panda_20s.html", panda[0], None))
    cases.append(("two_link_4_runs_20s.html",
                  [run(RunSpec(duration=20.0, controller=c)) for c in controllers], None))
    cases.append(("panda_4_runs_20s.html", panda, None))
    for name, result, rob in cases:
        path = out / name
        if path.exists():
            path.unlink()
        s = export_html(result, path, robot=rob)
        print(f"{name}: {path.stat().st_size / 1e6:.2f} MB ({path.stat().st_size} bytes), "
              f"{len(s.runs)} run(s), {s.n_frames} frames at {s.fps:.4g} frames/s over "
              f"{s.duration_s:g} s")


if __name__ == "__main__":
    main()
