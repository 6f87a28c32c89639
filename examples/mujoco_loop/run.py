"""A user's own MuJoCo loop driven by oft_control's online controller at 1 kHz.

The arm is ``arm.xml`` next to this file, an MJCF model written for this example (its own
armature, damping and a heavier first link; not compiled from oft_control's URDF). The
controller is the adaptive OFT that ``oft run --sample-rate 1000 --encoder-counts 65536``
builds for the bundled two-link arm (trajectory T1, recommended gains, θ̂(0) = 0.8 θ). Every
1 ms the loop reads the joint angles through its own 16-bit encoder model, asks
``OnlineController.step`` for the torque, holds it for two MuJoCo steps of 0.5 ms, and records
what it saw (`OnlineRecorder`). The record is saved in oft_control's results format with the
usual figures, so ``oft animate`` and comparisons work on it.

    python examples/mujoco_loop/run.py                  # 10 s → results/mujoco_loop/
    python examples/mujoco_loop/run.py --duration 2 --out /tmp/loop --no-plots
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco
import numpy as np

from oft_control import OnlineController, OnlineRecorder, OftError, RunSpec, SensorModel

HERE = Path(__file__).resolve().parent
RATE_HZ = 1000.0
COUNTS = 65536


def encoder(q: np.ndarray) -> np.ndarray:
    """The loop's own 16-bit encoder: q rounded to 2π/65536 rad."""
    step = 2 * np.pi / COUNTS
    return np.round(q / step) * step


def run(duration: float, out: Path, plots: bool = True) -> Path:
    """Drive arm.xml for `duration` s; save the record in `out`; return the folder."""
    model = mujoco.MjModel.from_xml_path(str(HERE / "arm.xml"))
    data = mujoco.MjData(model)
    spec = RunSpec(robot="two_link", duration=duration,
                   sensor=SensorModel(sample_rate_hz=RATE_HZ, encoder_counts_per_rev=COUNTS))
    controller = OnlineController.from_spec(spec)
    recorder = OnlineRecorder(controller, capacity=int(duration * RATE_HZ) + 1)
    period = 1.0 / RATE_HZ
    substeps = round(period / model.opt.timestep)
    data.qpos[:] = controller.trajectory.evaluate(0.0).q       # start on the trajectory
    mujoco.mj_forward(model, data)
    controller.reset(0.0, encoder(data.qpos))
    ticks = int(round(duration * RATE_HZ))
    for j in range(ticks + 1):
        tau = controller.step(j * period, encoder(data.qpos))   # sat(τ_j), N·m
        recorder.record(q_true=data.qpos, v_true=data.qvel)
        if j == ticks:
            break
        data.ctrl[:] = tau                                       # held for one period
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    figures = None
    if plots:
        from oft_control.viz.plots import save_figures
        figures = save_figures
    return recorder.save(out, figures=figures)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=10.0, help="seconds to run (default 10)")
    p.add_argument("--out", type=Path, default=Path("results/mujoco_loop"),
                   help="results folder to write (default results/mujoco_loop)")
    p.add_argument("--no-plots", action="store_true", help="save the record without figures")
    args = p.parse_args(argv)
    if not (np.isfinite(args.duration) and args.duration > 0):
        p.error(f"--duration {args.duration} must be a number of seconds > 0")
    try:
        folder = run(args.duration, args.out, plots=not args.no_plots)
    except OftError as exc:
        print(f"mujoco_loop: error: {exc}", file=sys.stderr)
        return 2
    from oft_control import load_result
    m = load_result(folder).metrics()
    print(f"mujoco_loop: {args.duration:g} s at {RATE_HZ:g} Hz on arm.xml, "
          f"final error {m['final_error_rad']:.2e} rad, "
          f"saturated {100 * m['saturated_fraction']:.1f} % of ticks → {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
