"""The Panda targets of `oft identify` (issue 25) on logs simulated by oft itself.

Plant: the catalogue Panda + the friction of experiments/friction_panda.toml on the Pinocchio
engine (viscous 0.05 N·m·s/rad, Coulomb (0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56) N·m as
f_c tanh(q̇/0.01), armature (0.15 ×4, 0.05 ×3) kg·m²), driven by the fixed-model OFT sampled
at 1 kHz on a 16-bit encoder. Log: every 1 ms, q quantised to 2π/65536 rad after 1e-4 rad of
Gaussian noise, τ + 0.05 N·m of noise. Logs of `--duration` s on an `oft excite` trajectory:

1. first pass: the controller's model is the catalogue θ (no friction, no armature), gains
   margin-sized (ω = 80 rad/s);
2. second pass, as an identification is done on a real arm: the controller's feedforward is
   the first pass's consistent fit (links, viscous + Coulomb friction, rotor inertias), the
   gains sized with ω = `--second-omega` (30 rad/s) so that the feedback's response and the
   encoder counts it amplifies stay within the identification filter's band;

and on the `home` trajectory (first-pass controller). Each is identified (viscous + Coulomb +
armature) and compared with the truth.

    python scripts/identify_panda.py [--duration 20] [--out DIR] [--excite-iterations 60] [--only excite] [--cutoff-sweep] [--second-omega 30]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from oft_control.controllers.sizing import GainSizing
from oft_control.experiments.run_spec import RunSpec
from oft_control.identification.excitation import design_excitation
from oft_control.identification.log import write_log
from oft_control.identification.model import IdentificationModel
from oft_control.identification.pipeline import IdentifyOptions, identify
from oft_control.identification.report import format_report
from oft_control.identification.simulated import log_from_result, simulate_on
from oft_control.model.catalog import load_robot
from oft_control.model.friction import JointFriction
from oft_control.model.plant_spec import PlantSpec
from oft_control.simulation import SensorModel
from oft_control.trajectory import home_trajectory

COULOMB = (0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56)
ARMATURE = (0.15, 0.15, 0.15, 0.15, 0.05, 0.05, 0.05)
TAU_NOISE = 0.05


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="log length, s")
    parser.add_argument("--out", type=Path, default=None, help="also write the logs here")
    parser.add_argument("--only", choices=["excite"], default=None,
                        help="only the two excite logs")
    parser.add_argument("--cutoff-sweep", action="store_true",
                        help="also identify each log at cut-offs 5, 10, 20, 40 Hz")
    parser.add_argument("--excite-iterations", type=int, default=60,
                        help="SLSQP iterations of the excitation design (default 60)")
    parser.add_argument("--second-omega", type=float, default=30.0,
                        help="ω (rad/s) of the gain sizing of the second pass (default 30)")
    args = parser.parse_args()
    robot = load_robot("panda")
    friction = JointFriction("viscous+coulomb", viscous=(0.05,) * 7, coulomb=COULOMB,
                             smoothing=0.01)
    plant = PlantSpec(friction_terms="viscous+coulomb",
                      friction_coefficients={"viscous": 0.05, "coulomb": list(COULOMB),
                                             "smoothing": 0.01}, armature=ARMATURE)
    sensor = SensorModel(sample_rate_hz=1000.0, encoder_counts_per_rev=65536)
    spec = RunSpec(robot="panda", controller="oft_fixed_model", theta0_scale=1.0,
                   duration=args.duration, plant=plant, sensor=sensor)
    mark = time.perf_counter()
    design = design_excitation(robot, max_iterations=args.excite_iterations)
    print(f"oft excite: cond {design.condition_number:.4g} (home {design.home_condition_number:.4g}), "
          f"{time.perf_counter() - mark:.1f} s")
    lower, upper = robot.position_limits
    options = IdentifyOptions(armature=True)
    truth = IdentificationModel(robot, options.friction, True).theta(
        robot, friction, armature=np.asarray(ARMATURE))
    first = run_one(args, "excite, first pass (catalogue feedforward)", "excite_first", spec,
                    design.trajectory, robot, truth, options)
    run_one(args, f"excite, second pass (first pass's feedforward, ω = {args.second_omega:g} "
                  f"rad/s)", "excite_second", spec, design.trajectory, robot, truth, options,
            GainSizing(omega=args.second_omega), first)
    if not args.only:
        run_one(args, "home (catalogue feedforward)", "home", spec,
                home_trajectory(robot.home_posture(), lower, upper), robot, truth, options)


def run_one(args, title: str, name: str, spec: RunSpec, trajectory, robot, truth, options,
            sizing: GainSizing | None = None, identified=None):
    """Simulate, log, identify and print the targets of one log; its `Identification`."""
    mark = time.perf_counter()
    result = simulate_on(spec, trajectory, sizing, identified)
    log = log_from_result(result, encoder_counts=65536, position_noise=1e-4,
                          torque_noise=TAU_NOISE, seed=1)
    print(f"\n== {title}: simulated {args.duration:g} s in {time.perf_counter() - mark:.1f} s "
          f"({result.status}), {log.num_samples} samples, max |q_d − q| "
          f"{np.abs(result.q - result.q_desired).max():.2e} rad")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_log(args.out / f"panda_{name}.csv", log)
    mark = time.perf_counter()
    found = identify(log, robot, options, true_theta=truth)
    wall = time.perf_counter() - mark
    print(format_report(found))
    print(f"identify wall time {wall:.1f} s")
    for norm, rms in (("measured τ", found.rms), ("τ through L", found.rms_filtered)):
        print(f"target: held-out RMS / τ noise against the {norm}, worst joint: consistent "
              f"{max(rms['consistent fit'] / TAU_NOISE):.3f}, least squares "
              f"{max(rms['least squares'] / TAU_NOISE):.3f}, true θ "
              f"{max(rms['true θ'] / TAU_NOISE):.3f} (≤ 1.2)")
    band = max(np.sqrt(np.mean((found.held_out()[1] - found.predictions_filtered[
        "consistent fit"]) ** 2, 0)) / TAU_NOISE)
    print(f"the band-limited prediction L Y θ of the consistent fit against the measured τ "
          f"(the figure before the friction columns went unfiltered), worst joint: {band:.3f}")
    print("target: parameters within 2 % in the norm the held-out torque sees, worst joint: "
          f"consistent {max(found.truth_error['consistent fit']):.4f}, least squares "
          f"{max(found.truth_error['least squares']):.4f} (≤ 0.02)")
    _, measured, smooth = found.held_out()
    print("τ content above the cut-off (RMS of measured − filtered τ, N·m): "
          + ", ".join(f"{v:.4f}" for v in np.sqrt(np.mean((measured - smooth) ** 2, 0))))
    if args.cutoff_sweep:
        for cutoff in (5.0, 10.0, 20.0, 40.0):
            other = identify(log, robot, IdentifyOptions(armature=True, cutoff_hz=cutoff),
                             true_theta=truth)
            coulomb = other.model.block("coulomb")
            print(f"cut-off {cutoff:4g} Hz: held-out RMS / τ noise (vs measured τ), worst "
                  f"joint {max(other.rms['consistent fit']) / TAU_NOISE:.3f}; truth error "
                  f"{max(other.truth_error['consistent fit']):.4f}; Coulomb error "
                  f"{max(abs(other.consistent.theta[coulomb] / truth[coulomb] - 1)):.4f}")
    for block in ("viscous", "coulomb"):
        est = found.consistent.theta[found.model.block(block)]
        true = truth[found.model.block(block)]
        print(f"target: {block} relative error per joint (≤ 0.10 for Coulomb): "
              + ", ".join(f"{v:.3f}" for v in np.abs(est - true) / np.abs(true)))
    return found


if __name__ == "__main__":
    main()
