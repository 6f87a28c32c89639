"""``oft identify LOG --robot R``: base parameters and friction of an arm from a torque log,
physically consistent, judged on the held-out end of the log (docs/identification.md)."""

from __future__ import annotations

import time
from pathlib import Path

from .args import non_negative_float, positive_float

OUTPUTS = ("report.txt", "identification.json", "identified.urdf", "plant.toml",
           "theta0.json", "torque_held_out.png")
"""Files `oft identify` writes into its output folder."""


def add_parser(sub) -> None:
    """The ``oft identify`` subcommand."""
    p = sub.add_parser("identify", help="identify an arm's parameters and friction from a log",
                       description=__doc__.splitlines()[0] + " The log is a CSV with t (s), "
                       "q_<joint> (rad), optionally dq_<joint> (rad/s), and tau_<joint> (N·m).")
    p.add_argument("log", type=Path, metavar="LOG.csv", help="the torque log")
    p.add_argument("--robot", required=True, metavar="ROBOT_OR_URDF",
                   help="catalogue name (oft robots) or URDF path of the logged arm")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder, new or empty (default: a fresh folder under results/)")
    p.add_argument("--cutoff", type=positive_float, default=5.0, metavar="HZ",
                   help="cut-off of the zero-phase filter on τ and the regressor, Hz (default 5)")
    p.add_argument("--signal-cutoff", type=positive_float, default=None, metavar="HZ",
                   help="cut-off of the filter on q before differentiation, Hz (default 4 × "
                        "--cutoff)")
    p.add_argument("--holdout", type=positive_float, default=0.3, metavar="F",
                   help="fraction of the log held out at its end for validation (default 0.3)")
    p.add_argument("--friction-columns", default="viscous+coulomb", metavar="TERMS",
                   help="friction columns joined by '+': viscous, coulomb, offset; or none "
                        "(default viscous+coulomb)")
    p.add_argument("--armature", action="store_true", help="identify rotor inertias too")
    p.add_argument("--coulomb-smoothing", type=positive_float, default=0.01, metavar="EPS",
                   help="ε of the Coulomb column tanh(q̇/ε), rad/s (default 0.01)")
    p.add_argument("--regularisation", type=non_negative_float, default=1e-4, metavar="L",
                   help="λ of the consistent fit's pull toward the URDF, (N·m)² (default 1e-4)")
    p.add_argument("--poor-excitation", type=positive_float, default=10.0, metavar="PCT",
                   help="report parameters with σ/|θ| above PCT %% (default 10)")
    p.add_argument("--compare-friction", default=None, metavar="PRESET",
                   help="also judge the catalogue URDF + this friction preset (e.g. "
                        "panda_sigmoid)")
    p.add_argument("--max-log-gb", type=positive_float, default=2.0, metavar="GB",
                   help="largest log read, GB (default 2; checked before reading)")
    p.add_argument("--no-plots", action="store_true", help="do not write the figure")
    p.set_defaults(func=cmd_identify)


def _friction_columns(text: str) -> tuple[str, ...]:
    from ..errors import ConfigError
    from ..identification.model import FRICTION_COLUMNS

    if text.strip().lower() == "none":
        return ()
    terms = tuple(t.strip() for t in text.split("+"))
    bad = [t for t in terms if t not in FRICTION_COLUMNS]
    if bad:
        raise ConfigError(f"--friction-columns {text!r}: unknown term(s) {bad}; valid: "
                          f"{list(FRICTION_COLUMNS)} joined by '+', or none",
                          where="--friction-columns", value=text, valid=list(FRICTION_COLUMNS))
    return terms


def _output_folder(out: Path | None, label: str) -> Path:
    from ..errors import ConfigError
    from ..experiments.run_spec import fresh_result_dir

    if out is None:
        out = fresh_result_dir(Path("results"), f"identify-{label}")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"{out} exists and is not an empty folder; oft identify writes into "
                          f"a new or empty folder only", where="--out", value=str(out))
    return out


def cmd_identify(args) -> int:
    """Run ``oft identify``."""
    import json

    from ..identification.log import read_log
    from ..identification.outputs import (
        adapt_friction_options,
        plant_table,
        run_options,
        write_identified_urdf,
        write_theta0_file,
    )
    from ..identification.pipeline import IdentifyOptions, identify
    from ..identification.report import format_report, report_dict
    from ..model.catalog import load_robot

    start = time.perf_counter()
    options = IdentifyOptions(cutoff_hz=args.cutoff, signal_cutoff_hz=args.signal_cutoff,
                              holdout=args.holdout,
                              friction=_friction_columns(args.friction_columns),
                              armature=args.armature, coulomb_smoothing=args.coulomb_smoothing,
                              regularisation=args.regularisation,
                              poor_excitation_pct=args.poor_excitation,
                              compare_friction=args.compare_friction)
    out = _output_folder(args.out, args.log.stem)
    robot = load_robot(args.robot)
    log = read_log(args.log, robot.joint_names, robot.position_limits,
                   max_bytes=int(args.max_log_gb * 1e9))
    found = identify(log, robot, options)
    out.mkdir(parents=True, exist_ok=True)
    report = format_report(found)
    (out / "report.txt").write_text(report + "\n")
    (out / "identification.json").write_text(json.dumps(report_dict(found), indent=1) + "\n")
    identified = found.identified_robot()
    urdf = None
    if robot.urdf_path is not None:
        urdf = write_identified_urdf(out / "identified.urdf", robot,
                                     found.consistent.full_parameters[:10 * robot.num_bodies])
    friction, armature = found.identified_friction(), found.identified_armature()
    (out / "plant.toml").write_text(
        "# the identified plant (oft identify); [plant] of an experiment file\n"
        + plant_table("identified.urdf" if urdf else None, friction, armature))
    theta0 = write_theta0_file(out / "theta0.json", robot, identified, source=str(args.log),
                               friction=friction, armature=armature)
    if not args.no_plots:
        from ..viz.identification import save_torque_figure
        t, measured, _ = found.held_out()
        keep = ("catalogue URDF", "consistent fit")
        save_torque_figure(out / "torque_held_out.png", t, measured,
                           {k: v for k, v in found.predictions.items() if k in keep},
                           robot.joint_names, f"{robot.name}: held-out torque ({args.log.name})")
    print(report)
    print(f"\nwall time           {time.perf_counter() - start:.2f} s")
    print(f"results             {out}")
    print(f"oft run options     --theta0-file {out / 'theta0.json'} "
          + run_options(str(urdf) if urdf else None, friction, armature))
    adapt = adapt_friction_options(json.loads(theta0.read_text()))
    if adapt:
        print(f"and to adapt them   {adapt} (θ̂_f(0) from theta0.json)")
    return 0
