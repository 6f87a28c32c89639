"""The ``oft`` command: ``oft run`` reproduces the paper's two-link experiment and runs any arm;
``oft robots`` lists the loadable arms; ``oft check`` reports a model's integrity checks."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
import unicodedata
from dataclasses import replace
from pathlib import Path

from .controllers.preset_files import bundled_preset_names
from .controllers.registry import CONTROLLER_NAMES
from .errors import OftError

log = logging.getLogger(__name__)

DESCRIPTION = ("oft run reproduces the paper's two-link experiment and runs any arm; oft robots "
               "lists the loadable arms; oft check reports a model's integrity checks; oft "
               "animate, oft experiment and oft bench animate, compare and time runs; oft tune "
               "searches the adaptive OFT's gains for an arm.")
"""The ``oft --help`` description (plain text: argparse prints it as is)."""


def _stage(message: str) -> None:
    """Announce a stage of ``oft run`` before it starts: on stderr when it is a terminal (a
    log gets the stage timings with ``-v``; stdout keeps the summary)."""
    if sys.stderr.isatty():
        print(f"oft run: {message}", file=sys.stderr, flush=True)
    log.info("%s", message)


def float_list(text: str) -> tuple[float, ...]:
    """Parse ``a,b,…`` into floats (argparse type)."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers (e.g. 150,15)") from None
    return values


def _number(text: str, allow_zero: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value >= 0 if allow_zero else value > 0) or value == float("inf"):
        raise argparse.ArgumentTypeError(
            f"{text} must be a finite number {'≥' if allow_zero else '>'} 0")
    return value


def positive_int(text: str) -> int:
    """Parse a whole number ≥ 1 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text} must be ≥ 1")
    return value


def non_negative_int(text: str) -> int:
    """Parse a whole number ≥ 0 (argparse type)."""
    if text.strip().isdigit():
        return int(text)
    raise argparse.ArgumentTypeError(f"{text!r} is not a whole number ≥ 0")


def positive_float(text: str) -> float:
    """Parse a finite float > 0 (argparse type)."""
    return _number(text, allow_zero=False)


def non_negative_float(text: str) -> float:
    """Parse a finite float ≥ 0 (argparse type)."""
    return _number(text, allow_zero=True)


def gain_names() -> tuple[str, ...]:
    """The adaptive OFT's gain names (the fields of `OFTGains`)."""
    from .controllers.gains import OFTGains
    return tuple(OFTGains.field_sizes())


def gain_override(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``name=v1,v2,…`` (argparse type of ``--gain``)."""
    name, sep, values = text.partition("=")
    if not sep or name not in gain_names():
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=V1,V2,… with NAME one of "
                                         f"{', '.join(gain_names())}")
    return name, float_list(values)


def add_run_parser(sub) -> None:
    """``oft run``: simulate one closed-loop run, print a summary, write a results folder."""
    p = sub.add_parser("run", help="simulate one run (default: the paper's two-link experiment)",
                       description="Simulate the adaptive OFT controller and write a results folder.")
    p.add_argument("--robot", default="two_link", metavar="NAME_OR_URDF",
                   help="bundled or example-robot-data name (`oft robots`) or a .urdf path "
                        "(default two_link)")
    p.add_argument("--preset", default="recommended", choices=bundled_preset_names(),
                   help="gain preset of the two-link arm (default recommended)")
    p.add_argument("--preset-file", default=None, metavar="FILE",
                   help="gains from a preset file (e.g. written by oft tune); warns when it was "
                        "tuned for another robot, trajectory, limit, θ̂(0) or sensor")
    p.add_argument("--controller", default="adaptive_oft", choices=list(CONTROLLER_NAMES),
                   help="controller (default adaptive_oft; baselines take gains derived from "
                        "the OFT gains)")
    p.add_argument("--trajectory", default=None, choices=["T1", "T2", "T3", "home"],
                   help="desired trajectory: T1–T3 (two-link arm) or home (two sines per joint "
                        "around the home posture; default T1 on two_link, home otherwise)")
    p.add_argument("--theta0-scale", type=non_negative_float, default=0.8, metavar="X",
                   help="initial estimate θ̂(0) = X·θ (default 0.8; 0 allowed)")
    p.add_argument("--q0-offset", type=float_list, default=None, metavar="A,B",
                   help="initial position offset q(0) − q_d(0), rad; write --q0-offset=-0.1,0.2")
    p.add_argument("--duration", type=positive_float, default=20.0, metavar="S",
                   help="simulated time, s (default 20)")
    p.add_argument("--dt", type=positive_float, default=1e-3, metavar="S",
                   help="RK4 step, s (default 0.001)")
    p.add_argument("--torque-limit", type=float_list, default=None, metavar="T1,T2,…",
                   help="torque limits, N·m, one per joint (default: the URDF's effort limits)")
    p.add_argument("--home", type=float_list, default=None, metavar="Q1,Q2,…",
                   help="home posture of the 'home' trajectory, rad, one per joint")
    p.add_argument("--amplitude", type=positive_float, default=None, metavar="RAD",
                   help="amplitude of the 'home' trajectory, rad (default 0.2)")
    p.add_argument("--gain", action="append", type=gain_override, default=[],
                   metavar="NAME=V1,V2,…",
                   help=f"override one gain ({', '.join(gain_names())}; symbols in "
                        f"docs/theory.md); repeatable")
    add_sensor_arguments(p)
    p.add_argument("--seed", type=non_negative_int, default=0, help="noise seed (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="results folder (default: a fresh folder under results/)")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--html", type=Path, default=None, metavar="FILE",
                   help="also write the run's animation as one offline HTML file")
    add_plant_arguments(p)
    p.set_defaults(func=cmd_run)


def add_sensor_arguments(p) -> None:
    """The sensor options of ``oft run`` and ``oft tune`` (docs/theory.md §8)."""
    p.add_argument("--sample-rate", type=positive_float, default=None, metavar="HZ",
                   help="run the controller sampled at HZ with zero-order hold (default: "
                        "continuous time)")
    p.add_argument("--encoder-counts", type=positive_int, default=None, metavar="N",
                   help="quantize positions to 2π/N rad (needs --sample-rate), e.g. 65536")
    p.add_argument("--noise-std", type=non_negative_float, default=0.0, metavar="RAD",
                   help="additive Gaussian measurement noise, rad (needs --sample-rate)")
    p.add_argument("--delay-samples", type=non_negative_int, default=0, metavar="K",
                   help="measurement delay in whole samples (needs --sample-rate)")


def sensor_from_args(args, seed: int = 0):
    """The `SensorModel` of the sensor options."""
    from .simulation import SensorModel
    return SensorModel(sample_rate_hz=args.sample_rate, encoder_counts_per_rev=args.encoder_counts,
                       noise_std_rad=args.noise_std, delay_samples=args.delay_samples, seed=seed)


def add_plant_arguments(p) -> None:
    """The plant options (docs/theory.md §7): what the arm really is, and friction adaptation."""
    g = p.add_argument_group("plant (what the arm really is; default: the model itself)")
    g.add_argument("--plant", default="pinocchio", choices=["pinocchio", "mujoco"],
                   help="engine: our RK4 on Pinocchio's ABA, or MuJoCo stepping itself with the "
                        "controller sampled at its step (needs --sample-rate)")
    g.add_argument("--friction", default=None, metavar="PRESET",
                   help="joint friction of the plant: cicese_two_link, panda_sigmoid, or urdf "
                        "(the URDF's <dynamics damping friction>)")
    g.add_argument("--friction-model", default=None, metavar="TERMS",
                   help="friction terms joined by '+' (viscous, coulomb, stribeck, sigmoid) "
                        "with --viscous/--coulomb/--coulomb-smoothing")
    g.add_argument("--viscous", type=float_list, default=None, metavar="F1,F2,…",
                   help="viscous friction f_v, N·m·s/rad per joint")
    g.add_argument("--coulomb", type=float_list, default=None, metavar="F1,F2,…",
                   help="Coulomb friction f_c, N·m per joint (smoothed as f_c tanh(q̇/ε))")
    g.add_argument("--coulomb-smoothing", type=positive_float, default=None, metavar="EPS",
                   help="ε of the plant's Coulomb smoothing, rad/s (default 0.01)")
    g.add_argument("--armature", type=float_list, default=None, metavar="J1,J2,…",
                   help="rotor inertia of the plant, kg·m² per joint (unmodelled unless "
                        "--adapt-friction includes rotor_inertia)")
    g.add_argument("--actuator-lag", type=float_list, default=None, metavar="T1,T2,…",
                   help="first-order actuator lag T_a, s per joint")
    g.add_argument("--plant-urdf", default=None, metavar="FILE",
                   help="a plant URDF other than the model's (same joint names)")
    g.add_argument("--adapt-friction", default=None, metavar="TERMS",
                   help="friction-aware adaptive OFT: regressor columns viscous, coulomb, "
                        "rotor_inertia joined by '+' (Γ sized from the torque margins, θ̂_f(0) = 0)")


def plant_spec_from_args(args):
    """The `PlantSpec` of the plant options."""
    from .model.plant_spec import PlantSpec

    coefficients = {k: v for k, v in (("viscous", args.viscous), ("coulomb", args.coulomb),
                                      ("smoothing", args.coulomb_smoothing)) if v is not None}
    return PlantSpec(engine=args.plant, friction=args.friction,
                     friction_terms=args.friction_model, friction_coefficients=coefficients,
                     armature=args.armature, actuator_time_constant=args.actuator_lag,
                     urdf=args.plant_urdf)


def cmd_run(args) -> int:
    """Run ``oft run``."""
    from .results.storage import check_output_folder, claim_result_folder, save_result
    from .experiments.run_spec import RunSpec, build_run, fresh_result_dir, simulate_built

    spec = RunSpec(robot=args.robot, trajectory=args.trajectory, preset=args.preset,
                   controller=args.controller, theta0_scale=args.theta0_scale,
                   q0_offset=args.q0_offset, duration=args.duration, dt=args.dt,
                   torque_limit=args.torque_limit, home=args.home, amplitude=args.amplitude,
                   gains=dict(args.gain) or None,
                   sensor=sensor_from_args(args, args.seed),
                   plant=plant_spec_from_args(args), adapt_friction=args.adapt_friction,
                   preset_file=args.preset_file)
    trajectory = spec.trajectory or ("T1" if spec.robot == "two_link" else "home")
    label = Path(spec.robot).stem if spec.robot.endswith(".urdf") else spec.robot
    out = args.out or fresh_result_dir(Path("results"), f"{label}-{spec.preset}-{trajectory}")
    check_output_folder(out)
    if args.html is not None:
        from .viz.animation import check_html_target
        check_html_target(args.html)
    times: dict[str, float] = {}
    start = time.perf_counter()
    _stage(f"loading {spec.robot} and building the run …")
    built = build_run(spec)
    if args.html is not None:
        from .viz.animation import check_html_robot
        check_html_robot(built.robot)
    times["build"] = time.perf_counter() - start
    log.info("build: %.2f s (robot, regressor, trajectory, feasibility check)", times["build"])
    _stage(f"simulating {spec.duration:g} s …")
    mark = time.perf_counter()
    result = simulate_built(built)
    times["simulation"] = time.perf_counter() - mark
    log.info("simulation: %.2f s for %g s simulated", times["simulation"], spec.duration)
    figures = None
    if not args.no_plots:
        def figures(r, folder) -> None:
            t0 = time.perf_counter()
            from .viz.plots import save_figures
            save_figures(r, folder)
            times["figures"] = time.perf_counter() - t0
    if args.out is None:   # fresh_result_dir only saw the name free: create it exclusively
        out = claim_result_folder(out)
    _stage(f"saving {out}{' and its figures' if figures else ''} …")
    mark = time.perf_counter()
    save_result(result, out, figures=figures)
    times["saving"] = time.perf_counter() - mark - times.get("figures", 0.0)
    log.info("saving: %.2f s (result.npz, summary.json)", times["saving"])
    if "figures" in times:
        log.info("figures: %.2f s", times["figures"])
    sim_time = time.perf_counter() - start
    resolved = replace(spec, trajectory=result.config.get("run_spec", {}).get("trajectory",
                                                                          spec.trajectory))
    print(format_summary(result.metrics(), resolved, out, sim_time, times))
    if args.html is not None:
        from .viz.animation import export_html
        _stage(f"writing the animation {args.html} …")
        summary = export_html(result, args.html, robot=built.robot)
        print(_html_line(args.html, summary))
    return 0 if result.status == "ok" else 1


def _sensor_text(sensor) -> str:
    if sensor.is_continuous:
        return "continuous time, exact q"
    parts = [f"{sensor.sample_rate_hz:g} Hz sampled, zero-order hold"]
    if sensor.encoder_counts_per_rev:
        parts.append(f"{sensor.encoder_counts_per_rev} counts/rev")
    if sensor.noise_std_rad:
        parts.append(f"noise {sensor.noise_std_rad:g} rad")
    if sensor.delay_samples:
        parts.append(f"delay {sensor.delay_samples} samples")
    return ", ".join(parts)


def display_width(text: str) -> int:
    """Columns `text` takes on a terminal: combining marks (the hat of θ̂) take none."""
    return sum(0 if unicodedata.combining(c) else 1 for c in text)


def _wall_text(wall: float, duration: float, times: dict[str, float] | None) -> str:
    text = f"{wall:.2f} s for {duration:g} s simulated"
    if times:
        parts = [f"{name} {times[name]:.2f}" for name in ("build", "simulation", "saving",
                                                          "figures") if name in times]
        text += f" ({', '.join(parts)} s)"
    return text


def format_summary(m: dict, spec, out: Path, wall: float,
                   times: dict[str, float] | None = None) -> str:
    """A readable table of the run's metrics; `wall` is the total wall time, s, and `times`
    its split by stage (build, simulation, saving, figures), s."""
    def vec(values, fmt=None):
        def one(v):
            return fmt.format(v) if fmt else (f"{v:.1f}" if abs(v) >= 1 else f"{v:.3g}")
        return "(" + ", ".join(one(v) for v in values) + ")"

    def params(values):
        return vec(values, "{:.3f}") if len(values) <= 8 else f"{len(values)} values"

    settle = m["settling_time_s"]
    rows = [
        ("robot / trajectory", f"{spec.robot} / {spec.trajectory or 'default'}"),
        ("controller / preset", f"{spec.controller} / "
         f"{spec.preset_file or spec.preset}"
         + (f" + friction columns {spec.adapt_friction}" if spec.adapt_friction else "")),
        ("θ̂(0)", f"{spec.theta0_scale:g} · θ"),
        ("sensor", _sensor_text(spec.sensor)),
        ("plant", spec.plant.summary()),
        ("status", m["status"] + (f" — {m['message']}" if m["message"] else "")),
        ("final error (last 2 s)", f"{m['final_error_rad']:.3e} rad"),
        ("settling time (1e-3 rad)", "not settled" if settle is None else f"{settle:.3f} s"),
        ("max error after 5 s", "n/a" if m["max_error_after_5s_rad"] is None
         else f"{m['max_error_after_5s_rad']:.3e} rad"),
        ("peak torque commanded", vec(m["peak_torque_cmd_Nm"]) + " N·m"),
        ("peak torque applied", vec(m["peak_torque_applied_Nm"]) + " N·m"),
        ("torque limit", vec(m["torque_limit_Nm"]) + " N·m"),
        ("time clipped", f"{m['saturated_time_s']:.3f} s ({100 * m['saturated_fraction']:.2f} %)"),
        ("θ true", params(m["theta_true"])),
        ("θ̂ final", params(m["theta_hat_final"])),
        ("‖θ̂ − θ‖ / ‖θ‖ final", _relative_error(m["theta_hat_final"], m["theta_true"])),
        ("wall time", _wall_text(wall, m["duration_s"], times)),
        ("results", str(out)),
    ]
    width = max(display_width(k) for k, _ in rows)
    return "\n".join(k + " " * (width - display_width(k) + 2) + v for k, v in rows)


def add_animate_parser(sub) -> None:
    """``oft animate``: watch a result in the browser, live or as one offline HTML file."""
    p = sub.add_parser(
        "animate", help="animate a results folder in the browser (meshcat)",
        description="Animate a results folder with meshcat: the arm as simulated, a translucent "
                    "ghost of the desired trajectory and the tip path. Without --html, serve it "
                    "live on 127.0.0.1 until Ctrl-C; with --html, write one offline HTML file "
                    "(open FILE.html#t=2.5 to start paused at t = 2.5 s).")
    p.add_argument("result", type=Path, metavar="RESULT_DIR", help="a folder written by oft run")
    p.add_argument("--html", type=Path, default=None, metavar="FILE",
                   help="write one self-contained HTML file instead of serving live")
    p.add_argument("--fps", type=positive_float, default=30.0, metavar="N",
                   help="animation frames per second, 1–60 (default 30)")
    p.add_argument("--robot", default=None, metavar="NAME_OR_URDF",
                   help="robot to draw (default: the one recorded in the result)")
    p.add_argument("--tip-frame", default=None, metavar="FRAME",
                   help="frame whose path is drawn (default: 'tip', else the last frame)")
    p.add_argument("--no-ghost", action="store_true", help="do not draw the desired-trajectory ghost")
    p.add_argument("--port", type=int, default=None,
                   help="web port of the live server (default: the first free one from 7000)")
    p.add_argument("--serve-for", type=positive_float, default=None, metavar="S",
                   help="stop the live server after S seconds (default: run until Ctrl-C)")
    p.set_defaults(func=cmd_animate)


def cmd_animate(args) -> int:
    """Run ``oft animate``."""
    from .viz.animation import AnimationOptions, export_html, serve_live
    from .results.storage import load_result

    result = load_result(args.result)
    options = AnimationOptions(fps=args.fps, ghost=not args.no_ghost, tip_frame=args.tip_frame)
    if args.html is not None:
        from .viz.animation import check_html_target
        check_html_target(args.html)
        summary = export_html(result, args.html, robot=args.robot, options=options)
        print(_html_line(args.html, summary))
        return 0

    def ready(url, summary) -> None:
        print(f"meshcat scene of {args.result} ({summary.duration_s:g} s, {summary.n_frames} "
              f"frames at {summary.fps:g} frames/s), listening on 127.0.0.1 only:\n{url}\n"
              f"open it in a browser; press Ctrl-C to stop", flush=True)

    try:
        serve_live(result, robot=args.robot, port=args.port, serve_for_s=args.serve_for,
                   options=options, on_ready=ready)
    except KeyboardInterrupt:
        print("oft animate: stopped", file=sys.stderr)
    return 0


def _html_line(path: Path, summary) -> str:
    size = Path(path).stat().st_size
    return (f"animation: {path} ({size / 1e6:.2f} MB, {summary.n_frames} frames at "
            f"{summary.fps:g} frames/s, {summary.duration_s:g} s)")


def _relative_error(estimate, truth) -> str:
    import numpy as np

    estimate, truth = np.asarray(estimate, float), np.asarray(truth, float)
    if estimate.size == 0 or estimate.shape != truth.shape or not np.linalg.norm(truth) > 0:
        return "n/a"
    return f"{np.linalg.norm(estimate - truth) / np.linalg.norm(truth):.3g}"


def add_robots_parser(sub) -> None:
    """``oft robots``: list the robots `load_robot` accepts by name."""
    p = sub.add_parser("robots", help="list the loadable robots",
                       description="List the bundled and example-robot-data arms (a URDF path "
                                   "is accepted as well).")
    p.add_argument("--load", action="store_true",
                   help="load each one and show its joints and torque limits (slower)")
    p.set_defaults(func=cmd_robots)


def cmd_robots(args) -> int:
    """Run ``oft robots``."""
    from .model.catalog import available_robots, load_robot

    entries = available_robots()
    width = max(len(e.name) for e in entries)
    for e in entries:
        line = f"{e.name:<{width}}  {e.source:<18}  {e.detail}"
        if args.load:
            try:
                r = load_robot(e.name)
                line += f"  [{r.nv} joints, limits {', '.join(f'{x:g}' for x in r.effort_limit)} N·m]"
            except OftError as exc:
                line += f"  [not loadable: {exc}]"
        print(line)
    print("Floating-base models of example-robot-data are refused; any fixed-base URDF file "
          "can be given as a path.")
    return 0


def add_check_parser(sub) -> None:
    """``oft check``: integrity checks of a model, with figures and pass/fail."""
    p = sub.add_parser("check", help="check a robot model (dynamics identities, base parameters)",
                       description="Load a robot without the load-time checks and report every "
                                   "integrity check with its figure; exit status 1 on failure.")
    p.add_argument("robot", metavar="ROBOT_OR_URDF", help="robot name or .urdf path")
    p.add_argument("--torque-limit", type=float_list, default=None, metavar="T1,T2,…",
                   help="torque limits, N·m, one per joint (needed when the URDF has none)")
    p.add_argument("--samples", type=positive_int, default=20,
                   help="random states per identity check (1 … 10000, default 20)")
    p.set_defaults(func=cmd_check)


def cmd_check(args) -> int:
    """Run ``oft check``."""
    from .diagnostics import check_robot
    from .model.catalog import load_robot

    robot = load_robot(args.robot, effort_limit=args.torque_limit, check=False)
    report = check_robot(robot, samples=args.samples)
    print(report.format())
    return 0 if report.passed else 1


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
    p.add_argument("--batch-robot", default="two_link", choices=["two_link", "ur5", "panda"],
                   help="arm of the batch (default two_link; ur5 for the tuning-scale figure)")
    p.add_argument("--no-plants", action="store_true",
                   help="skip the plant rows (friction cost, MuJoCo real-time factor)")
    p.add_argument("--quick", action="store_true",
                   help="small settings: 1 rep, batch of 100 × 5 s, solve_ivp over 5 s")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="also write every figure as JSON")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args) -> int:
    """Run ``oft bench``."""
    from .bench import ROBOTS, run_bench, save_json
    from .errors import ConfigError
    if args.json is not None and (args.json.is_dir() or not args.json.parent.is_dir()):
        raise ConfigError(f"--json {str(args.json)!r}: expected a file name in an existing "
                          f"folder")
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
                        log=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(figures["report"])
    if args.json:
        save_json(figures, args.json)
    return 0


def add_experiment_parser(sub) -> None:
    """``oft experiment FILE``: run (or resume) an experiment file."""
    p = sub.add_parser("experiment", help="run or resume an experiment file (TOML)",
                       description="Run the runs of an experiment file that are not finished "
                                   "yet, then write index.csv, comparison.md and figures.")
    p.add_argument("file", type=Path, help="experiment file (.toml), e.g. "
                                            "experiments/compare_two_link.toml")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="experiment folder (default: the file's [experiment] output, "
                        "else results/<name>)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: the file's [experiment] workers)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask distributed scheduler, e.g. tcp://host:8786")
    p.add_argument("--run", type=int, action="append", default=None, metavar="INDEX",
                   dest="only", help="run only this run index (repeatable)")
    p.add_argument("--list", action="store_true",
                   help="check the file and list its runs without running anything")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress on stderr (default: on; a bar on a terminal, a line at most "
                        "every 10 s otherwise)")
    p.add_argument("--force", action="store_true",
                   help="use an --out folder of another experiment (replaces only what oft "
                        "wrote there: runs of the same id, index.csv, comparison.md, figures)")
    p.set_defaults(func=cmd_experiment)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _sigterm_as_interrupt(command, args) -> int:
    """`command(args)` with SIGTERM raising KeyboardInterrupt like Ctrl-C (workers stop,
    a study or experiment resumes on the next start); signals work only in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return command(args)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return command(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def cmd_experiment(args) -> int:
    """Run ``oft experiment``."""
    if args.workers is not None and args.workers < 1:
        raise OftError(f"--workers {args.workers}: expected a whole number ≥ 1")
    return _sigterm_as_interrupt(_experiment, args)


def _experiment(args) -> int:
    """``oft experiment`` once SIGTERM is handled."""
    from .experiments.build import validate_runs
    from .experiments.spec import expand_runs, load_experiment
    from .experiments.runner import run_experiment
    spec = load_experiment(args.file)
    if args.list:
        runs = expand_runs(spec)
        validate_runs(spec, runs)
        for r in runs:
            point = " ".join(f"{k}={v}" for k, v in r.point.items())
            print(f"{r.run_id}  sample {r.sample}  {point}")
        print(f"{len(runs)} runs; the file is valid")
        return 0
    report = run_experiment(spec, output=args.out, workers=args.workers,
                            scheduler=args.scheduler, only=args.only,
                            figures=not args.no_plots, progress=args.progress,
                            force=args.force)
    print(report.table)
    print(f"{report.executed} runs done, {report.skipped} already finished, "
          f"{len(report.failed)} failed, in {report.wall_time_s:.1f} s; results in "
          f"{report.folder}")
    for run_id, message in report.failed:
        print(f"  failed: {run_id}: {message}", file=sys.stderr)
    return 1 if report.failed else 0


def add_tune_parser(sub) -> None:
    """``oft tune ROBOT``: gains of the adaptive OFT by a batched, robust Optuna search."""
    p = sub.add_parser(
        "tune", help="tune the adaptive OFT's gains for an arm, trajectory, limits and sensor",
        description="Search the adaptive OFT's gains (CMA-ES on Optuna; TPE for tiny budgets) "
                    "for one task, judging each candidate by the worst of its Monte Carlo "
                    "members (noise seeds, ±10 % plant parameters, initial offsets); write a "
                    "preset file (oft run --preset-file), a report and a convergence figure. "
                    "A killed run resumes from its --study-dir.")
    p.add_argument("robot", metavar="ROBOT_OR_URDF", help="robot name or .urdf path")
    p.add_argument("--trajectory", default=None, choices=["T1", "T2", "T3", "home"],
                   help="desired trajectory (default T1 on two_link, home otherwise)")
    p.add_argument("--duration", type=positive_float, default=6.0, metavar="S",
                   help="simulated time of each run, s (default 6; settling needs the final "
                        "2 s below 1e-3 rad)")
    p.add_argument("--dt", type=positive_float, default=1e-3, metavar="S",
                   help="RK4 step, s (default 0.001)")
    p.add_argument("--torque-limit", type=float_list, default=None, metavar="T1,T2,…",
                   help="torque limits, N·m, one per joint (default: the URDF's effort limits)")
    p.add_argument("--theta0-scale", type=non_negative_float, default=0.0, metavar="X",
                   help="initial estimate θ̂(0) = X·θ (default 0: no prior knowledge)")
    add_sensor_arguments(p)
    p.add_argument("--adapt-friction", default=None, metavar="TERMS",
                   help="also adapt friction columns, e.g. viscous+coulomb (adds gamma_friction)")
    p.add_argument("--trials", type=positive_int, default=200, metavar="N",
                   help="candidates in total, counting a resumed study's (default 200)")
    p.add_argument("--batch", type=positive_int, default=8, metavar="B",
                   help="candidates per batch, simulated together (default 8)")
    p.add_argument("--monte-carlo", type=non_negative_int, default=8, metavar="M",
                   help="members per candidate, judged by the worst (default 8; ≥ 1)")
    p.add_argument("--workers", type=positive_int, default=1, metavar="N",
                   help="processes simulating a batch's members (default 1)")
    p.add_argument("--seed", type=non_negative_int, default=0,
                   help="seed of the sampler and the Monte Carlo draws (default 0)")
    p.add_argument("--torque-headroom", type=non_negative_float, default=0.1, metavar="H",
                   help="penalise commanded torques above (1 − H)·τ_max, so that fresh Monte "
                        "Carlo draws do not clip (default 0.1; 0: only clipping counts)")
    p.add_argument("--error-margin", type=non_negative_float, default=0.3, metavar="M",
                   help="penalise a worst final error above (1 − M)·1e-3 rad, so that fresh "
                        "Monte Carlo draws still settle (default 0.3; 0: settling only)")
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
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress on stderr (default: on)")
    p.add_argument("--verify", type=Path, default=None, metavar="PRESET.toml",
                   help="no search: print the worst-case figures of this preset file on the "
                        "Monte Carlo set (--monte-carlo, --seed); writes nothing")
    p.set_defaults(func=cmd_tune)


def cmd_tune(args) -> int:
    """Run ``oft tune`` (SIGTERM stops it like Ctrl-C; the study resumes on the next start)."""
    return _sigterm_as_interrupt(_tune, args)


def _tune(args) -> int:
    """``oft tune`` once SIGTERM is handled."""
    import shlex

    from .experiments.run_spec import RunSpec
    from .tuning.report import check_out_path, write_outputs
    from .tuning.space import parse_override
    from .tuning.study import TuneRequest, prepare, run_study

    out = check_out_path(args.out) if args.verify is None else args.out
    spec = RunSpec(robot=args.robot, trajectory=args.trajectory, theta0_scale=args.theta0_scale,
                   duration=args.duration, dt=args.dt, torque_limit=args.torque_limit,
                   sensor=sensor_from_args(args), adapt_friction=args.adapt_friction)
    request = TuneRequest(spec=spec, trials=args.trials, batch=args.batch,
                          monte_carlo=args.monte_carlo, workers=args.workers, seed=args.seed,
                          overrides=dict(parse_override(t) for t in args.space_override),
                          sampler=args.sampler,
                          torque_headroom=args.torque_headroom,
                          error_margin=args.error_margin,
                          study_dir=args.study_dir or out.with_name(out.stem + ".study"))
    print(f"oft tune: building {spec.robot} and {args.monte_carlo} Monte Carlo members …",
          file=sys.stderr, flush=True)
    task = prepare(request)
    if args.verify is not None:
        return _verify(task, args.verify)
    result = run_study(task, progress=args.progress)
    command = "oft " + shlex.join(getattr(args, "argv", None) or sys.argv[1:])
    paths = write_outputs(result, out, command)
    s = result.best.score
    settle = ("not settled" if s["worst_settling_s"] is None
              else f"{s['worst_settling_s']:.3f} s")
    print(f"best of {result.trials} trials ({result.sampler}, {result.elapsed_s:.0f} s): worst "
          f"of {args.monte_carlo} members settles in {settle}, final error "
          f"{s['worst_final_error_rad']:.3e} rad, clipped "
          f"{100 * s['worst_saturated_fraction']:.3f} %, peak torque "
          f"({', '.join(f'{p:.2f}' for p in s['peak_torque_Nm'])}) N·m "
          f"({100 * s['peak_torque_ratio']:.1f} % of the limit)")
    print(f"preset {paths['preset']}, report {paths['report']}, figure {paths['figure']}")
    return 0


def _verify(task, path: Path) -> int:
    """``oft tune --verify``: the preset's worst case on the Monte Carlo set."""
    from .tuning.verify import verify_preset

    s, metrics = verify_preset(task, path)
    settle = [m["settling_time_s"] for m in metrics]
    print(f"{path}: {len(metrics)} members, worst settling time (1e-3 rad) "
          f"{'not settled' if s.worst_settling_s is None else f'{s.worst_settling_s:.3f} s'}"
          f" (settled: {sum(x is not None for x in settle)}/{len(settle)}), worst final error "
          f"{s.worst_final_error_rad:.3e} rad, clipped {100 * s.worst_saturated_fraction:.3f} %"
          f", peak torque ({', '.join(f'{p:.2f}' for p in s.peak_torque_Nm)}) N·m "
          f"({100 * s.peak_torque_ratio:.1f} % of the limit), failed {s.failed}, objective "
          f"{s.value:.4g}")
    return 0 if s.failed == 0 else 1


def build_parser() -> argparse.ArgumentParser:
    """The ``oft`` argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="oft", description=DESCRIPTION)
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log progress and stage timings (e.g. of oft run)")
    sub = parser.add_subparsers(dest="command", required=True)
    add_run_parser(sub)
    add_animate_parser(sub)
    add_robots_parser(sub)
    add_check_parser(sub)
    add_bench_parser(sub)
    add_experiment_parser(sub)
    add_tune_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``oft`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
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
