"""``oft tune ROBOT``: gains of the adaptive OFT by a batched, robust Optuna search."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..tuning.limits import (
    ARMATURE_ERROR_PCT,
    FRICTION_ERROR_PCT,
    MAX_BATCH,
    MAX_MONTE_CARLO,
    MAX_TRIALS,
    PARAMETER_ERROR_PCT,
    Q0_SPREAD_RAD,
)
from .args import (
    _sigterm_as_interrupt,
    add_plant_arguments,
    add_robot_arguments,
    add_sensor_arguments,
    add_setting_arguments,
    bounded_int,
    non_negative_float,
    non_negative_int,
    positive_int,
    run_spec_from_args,
    seed,
)


def add_parser(sub) -> None:
    """``oft tune ROBOT``: gains of the adaptive OFT by a batched, robust Optuna search."""
    p = sub.add_parser(
        "tune", help="tune the adaptive OFT's gains for an arm, trajectory, limits and sensor",
        description="Search the adaptive OFT's gains (CMA-ES on Optuna; TPE for tiny budgets) "
                    "for one task, judging each candidate by the worst of its Monte Carlo "
                    "members (the plant drawn around --plant …: ±10 % inertias, ±50 % "
                    "friction and armature, initial offsets, noise seeds); write a "
                    "preset file (oft run --preset-file), a report and a convergence figure. "
                    "A killed run resumes from its --study-dir.")
    add_setting_arguments(p, "tune")
    add_robot_arguments(p)
    add_sensor_arguments(p)
    p.add_argument("--trials", type=bounded_int(MAX_TRIALS, "trials of one study"),
                   default=200, metavar="N",
                   help=f"candidates in total, counting a resumed study's (default 200; at "
                        f"most {MAX_TRIALS:,})")
    p.add_argument("--batch", type=bounded_int(MAX_BATCH, "candidates per batch"), default=8,
                   metavar="B", help=f"candidates per batch, simulated together (default 8; at "
                                     f"most {MAX_BATCH:,})")
    p.add_argument("--monte-carlo", type=_monte_carlo, default=8, metavar="M",
                   help=f"members per candidate, judged by the worst (default 8; 1 … "
                        f"{MAX_MONTE_CARLO:,})")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N",
                   help="processes simulating a batch's members (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="simulate a batch's members on the workers of a running Dask scheduler "
                        "(e.g. tcp://10.0.0.5:8786; the same study as local --workers)")
    p.add_argument("--seed", type=seed, default=0,
                   help="seed of the sampler and the Monte Carlo draws, 0 … 2**32 − 1 "
                        "(default 0)")
    p.add_argument("--torque-headroom", type=non_negative_float, default=0.1, metavar="H",
                   help="penalise commanded torques above (1 − H)·τ_max, so that fresh Monte "
                        "Carlo draws do not clip (default 0.1; 0: only clipping counts)")
    p.add_argument("--error-margin", type=non_negative_float, default=0.3, metavar="M",
                   help="penalise a worst final error, or error after 5 s, above "
                        "(1 − M)·1e-3 rad, so that fresh Monte Carlo draws still settle "
                        "(default 0.3; 0: settling only)")
    p.add_argument("--sampler", default="auto", choices=["auto", "cmaes", "tpe"],
                   help="auto: CMA-ES, TPE when the budget is under 3 batches (default auto)")
    p.add_argument("--space-override", action="append", default=[],
                   metavar="NAME=LO,HI", help="search range of one dimension (k_total, k_split, "
                   "sigma, filter_pole, b_over_sigma, xi_fraction, gamma_scale, cap_omega, "
                   "gamma_friction); "
                   "repeatable")
    p.add_argument("--out", type=Path, default=Path("tuned.toml"), metavar="PRESET.toml",
                   help="preset file to write (default tuned.toml); the report and the "
                        "figure go next to it")
    p.add_argument("--study-dir", type=Path, default=None, metavar="DIR",
                   help="resumable study storage (default: <out stem>.study next to --out)")
    p.add_argument("--write-unsettled", action="store_true",
                   help="when no candidate settles on every member, still write the best "
                        "(marked settled = false; the exit status stays 1)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress on stderr (default: on)")
    p.add_argument("--verify", type=Path, default=None, metavar="PRESET.toml",
                   help="no search: print the worst-case figures of this preset file on the "
                        "Monte Carlo set (--monte-carlo, --seed); writes nothing")
    add_plant_arguments(p)
    u = p.add_argument_group("plant uncertainty (Monte Carlo members 1 …; member 0 is the "
                             "nominal plant)")
    u.add_argument("--inertia-error", type=float, default=None, metavar="PCT",
                   help=f"± spread of link masses, centres of mass and inertias, %% (default "
                        f"{PARAMETER_ERROR_PCT:g}; 0 on --plant mujoco)")
    u.add_argument("--friction-error", type=float, default=FRICTION_ERROR_PCT, metavar="PCT",
                   help=f"± spread of each friction level (viscous, Coulomb, static, sigmoid "
                        f"amplitude), %% (default {FRICTION_ERROR_PCT:g})")
    u.add_argument("--armature-error", type=float, default=ARMATURE_ERROR_PCT, metavar="PCT",
                   help=f"± spread of each nonzero armature, %% (default "
                        f"{ARMATURE_ERROR_PCT:g})")
    u.add_argument("--q0-spread", type=float, default=Q0_SPREAD_RAD, metavar="RAD",
                   help=f"± spread of the initial offsets q(0) − q_d(0), rad (default "
                        f"{Q0_SPREAD_RAD:g})")
    p.set_defaults(func=cmd_tune)


def _monte_carlo(text: str) -> int:
    """``--monte-carlo``: 0 passes here, so that `study.prepare` explains why it is refused."""
    value = non_negative_int(text)
    if value > MAX_MONTE_CARLO:
        raise argparse.ArgumentTypeError(f"{text} is more than {MAX_MONTE_CARLO} (members per "
                                         f"candidate)")
    return value


def cmd_tune(args) -> int:
    """Run ``oft tune`` (SIGTERM stops it like Ctrl-C; the study resumes on the next start)."""
    return _sigterm_as_interrupt(_tune, args)


def _tune(args) -> int:
    """``oft tune`` once SIGTERM is handled."""
    import shlex

    from ..tuning import study_folder
    from ..tuning.monte_carlo import PlantUncertainty
    from ..tuning.report import check_out_path, settled, unsettled_reasons, write_outputs
    from ..tuning.space import parse_override
    from ..tuning.study import TuneRequest, prepare, run_study

    out = args.out
    study_dir = study_folder.absolute(args.study_dir or out.with_name(out.stem + ".study"))
    if args.verify is None:
        check_out_path(out, study_dir)
        if study_dir.is_dir():    # in use by another oft tune: refused before building
            from ..tuning.outputs import finish_pending
            with study_folder.hold(study_dir):
                finish_pending(out, study_dir)      # a unit a kill left half renamed
    spec = run_spec_from_args(args, "tune")
    inertia_pct = args.inertia_error
    if inertia_pct is None:      # the documented default: none on a stepping engine (MuJoCo)
        from ..model.engines import engine_named
        inertia_pct = (0.0 if engine_named(spec.plant.engine).kind == "stepping"
                       else PARAMETER_ERROR_PCT)
    uncertainty = PlantUncertainty(inertia_pct=inertia_pct,
                                   friction_pct=args.friction_error,
                                   armature_pct=args.armature_error, q0_spread=args.q0_spread)
    request = TuneRequest(spec=spec, trials=args.trials, batch=args.batch,
                          monte_carlo=args.monte_carlo, workers=args.workers, seed=args.seed,
                          overrides=dict(parse_override(t) for t in args.space_override),
                          sampler=args.sampler,
                          torque_headroom=args.torque_headroom,
                          error_margin=args.error_margin, study_dir=study_dir,
                          uncertainty=uncertainty, scheduler=args.scheduler)
    print(f"oft tune: building {spec.robot} on {spec.plant.summary()} and {args.monte_carlo} "
          f"Monte Carlo members ({uncertainty.summary()}) …",
          file=sys.stderr, flush=True)
    task = prepare(request)
    if args.verify is not None:
        return _verify(task, args.verify)
    with study_folder.hold(study_dir):
        check_out_path(out, study_dir)
        result = run_study(task, progress=args.progress)
        s = result.best.score
        settle = ("not settled" if s["worst_settling_s"] is None
                  else f"{s['worst_settling_s']:.3f} s")
        print(f"best of {result.trials} trials ({result.sampler}, {result.elapsed_s:.0f} s): "
              f"worst of {args.monte_carlo} members settles in {settle}, final error "
              f"{s['worst_final_error_rad']:.3e} rad, clipped "
              f"{100 * s['worst_saturated_fraction']:.3f} %, peak torque "
              f"({', '.join(f'{p:.2f}' for p in s['peak_torque_Nm'])}) N·m "
              f"({100 * s['peak_torque_ratio']:.1f} % of the limit)"
              + (f", {s['failed']} member(s) failed" if s["failed"] else ""))
        ok = settled(result)
        if not ok:
            print("oft tune: no candidate settled on every member; what bound the search:\n"
                  + "\n".join(f"  - {r}" for r in unsettled_reasons(result)), file=sys.stderr)
            if not args.write_unsettled:
                print(f"oft tune: nothing written (the study in {study_dir} resumes with more "
                      f"--trials; --write-unsettled writes the best, marked settled = false)",
                      file=sys.stderr)
                return 1
            if result.best.score.get("pruned"):   # gains no run has ever tried
                print(f"oft tune: nothing written: the best candidate was not simulated "
                      f"({result.best.score['pruned']}); give more --trials or another "
                      f"--space-override", file=sys.stderr)
                return 1
        command = "oft " + shlex.join(getattr(args, "argv", None) or sys.argv[1:])
        paths = write_outputs(result, out, command)
    print(f"preset {paths['preset']}"
          + ("" if ok else " (NOT SETTLED: settled = false)")
          + f", report {paths['report']}, figure {paths['figure']}")
    return 0 if ok else 1


def _verify(task, path: Path) -> int:
    """``oft tune --verify``: the preset's worst case on the Monte Carlo set."""
    from ..results.metrics import SETTLING_TIME
    from ..tuning.verify import verify_preset

    s, metrics = verify_preset(task, path)
    settle = [m[SETTLING_TIME.key] for m in metrics]
    print(f"{path}: {len(metrics)} members, worst settling time (1e-3 rad) "
          f"{'not settled' if s.worst_settling_s is None else f'{s.worst_settling_s:.3f} s'}"
          f" (settled: {sum(x is not None for x in settle)}/{len(settle)}), worst final error "
          f"{s.worst_final_error_rad:.3e} rad, clipped {100 * s.worst_saturated_fraction:.3f} %"
          f", peak torque ({', '.join(f'{p:.2f}' for p in s.peak_torque_Nm)}) N·m "
          f"({100 * s.peak_torque_ratio:.1f} % of the limit), failed {s.failed}, objective "
          f"{s.value:.4g}")
    return 0 if s.failed == 0 else 1

