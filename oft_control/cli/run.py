"""``oft run``: simulate one closed-loop run, print a summary, write a results folder."""

from __future__ import annotations

import logging
import sys
import time
import unicodedata
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from ..errors import ConfigError
from .animate import html_line
from .args import (
    add_plant_arguments,
    add_robot_arguments,
    add_sensor_arguments,
    add_setting_arguments,
    gain_names,
    gain_override,
    positive_float,
    run_spec_from_args,
    seed,
    sensor_from_args,
)

log = logging.getLogger(__name__)


def _stage(message: str) -> None:
    """Announce a stage of ``oft run`` before it starts: on stderr when it is a terminal (a
    log gets the stage timings with ``-v``; stdout keeps the summary)."""
    if sys.stderr.isatty():
        print(f"oft run: {message}", file=sys.stderr, flush=True)
    log.info("%s", message)


def add_parser(sub) -> None:
    """``oft run``: simulate one closed-loop run, print a summary, write a results folder."""
    p = sub.add_parser("run", help="simulate one run (default: the paper's two-link experiment)",
                       description="Simulate the adaptive OFT controller and write a results folder.")
    add_setting_arguments(p, "run")
    add_robot_arguments(p)
    p.add_argument("--gain", action="append", type=gain_override, default=[],
                   metavar="NAME=V1,V2,…",
                   help=f"override one gain ({', '.join(gain_names())}; symbols in "
                        f"docs/theory.md); repeatable")
    add_sensor_arguments(p)
    p.add_argument("--seed", type=seed, default=0, help="noise seed, 0 … 2**32 − 1 (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="results folder (default: a fresh folder under results/)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier oft result in --out (without it, one is refused)")
    p.add_argument("--no-plots", action="store_true", help="do not write the figures")
    p.add_argument("--html", type=Path, default=None, metavar="FILE",
                   help="also write the run's animation as one offline HTML file")
    add_plant_arguments(p)
    g = p.add_argument_group("live view (meshcat on 127.0.0.1)")
    g.add_argument("--live", action="store_true",
                   help="draw the arm in the browser while the run computes, then serve the "
                        "finished animation until Ctrl-C")
    g.add_argument("--live-pace", type=positive_float, default=None, metavar="X",
                   help="with --live: at most X simulated seconds per second (1: real time; "
                        "default: as fast as the run computes)")
    g.add_argument("--port", type=int, default=None,
                   help="with --live: web port (default: the first free one from 7000)")
    g.add_argument("--serve-for", type=positive_float, default=None, metavar="S",
                   help="with --live: stop serving S seconds after the run (default: Ctrl-C)")
    p.set_defaults(func=cmd_run)


def cmd_run(args) -> int:
    """Run ``oft run``."""
    if args.no_plots:
        return _run(args, None)
    from ..viz.figure_workers import FigureWorkers

    # forked before anything heavy is imported: the workers import matplotlib and load its
    # fonts while this process builds and simulates the run, then draw the figures side by side
    with FigureWorkers() as workers:
        return _run(args, workers)


def _run(args, workers) -> int:
    """``oft run`` with `workers` (`viz.figure_workers.FigureWorkers`) to draw the figures
    (None: --no-plots)."""
    from ..experiments.run_spec import (
        build_run,
        fresh_result_dir,
        is_trajectory_file,
        simulate_built,
    )
    from ..results.storage import (
        check_output_folder,
        claim_result_folder,
        folder_state,
        save_result,
    )

    spec = run_spec_from_args(args, "run", sensor=sensor_from_args(args, args.seed))
    trajectory = Path(str(spec.trajectory)).stem if is_trajectory_file(spec.trajectory) else (
        spec.trajectory or ("T1" if spec.robot == "two_link" else "home"))
    label = Path(spec.robot).stem if spec.robot.endswith(".urdf") else spec.robot
    out = args.out or fresh_result_dir(Path("results"), f"{label}-{spec.preset}-{trajectory}")
    # without --out the folder is claimed afresh before saving: nothing earlier is replaced
    check_output_folder(out, overwrite=args.overwrite or args.out is None)
    state = folder_state(out) if args.out is not None else False   # must hold until the save
    _check_live_flags(args)
    if args.html is not None:
        from ..viz.animation import check_html_target
        check_html_target(args.html)
    times: dict[str, float] = {}
    start = time.perf_counter()
    _stage(f"loading {spec.robot} and building the run …")
    built = build_run(spec)
    if args.html is not None:
        from ..viz.animation import check_html_robot
        check_html_robot(built.robot)
    times["build"] = time.perf_counter() - start
    log.info("build: %.2f s (robot, regressor, trajectory, feasibility check)", times["build"])
    live = _start_live(args, built)
    from ..simulation.warm import COMPILE_SECONDS, cache_is_cold
    if cache_is_cold():
        print(f"oft run: compiling the simulation kernels once ({COMPILE_SECONDS}; later runs "
              f"load them from the cache)", file=sys.stderr, flush=True)
    _stage(f"simulating {spec.duration:g} s …")
    mark = time.perf_counter()
    result = simulate_built(built, on_step=live.stream if live else None)
    # one wall time: "simulation" is the loop's, as summary.json's wall_time_s; the rest of
    # simulate_built (the plan, loading the compiled kernels) counts as building
    times["simulation"] = float(result.wall_time_s)
    times["build"] += max(time.perf_counter() - mark - times["simulation"], 0.0)
    log.info("simulation: %.2f s for %g s simulated", times["simulation"], spec.duration)
    figures: Callable[..., None] | None = None
    if workers is not None:
        def draw(r, folder) -> None:
            t0 = time.perf_counter()
            workers.save(r, folder)
            times["figures"] = time.perf_counter() - t0
        figures = draw
    if args.out is None:   # fresh_result_dir only saw the name free: create it exclusively
        out = claim_result_folder(out)
    _stage(f"saving {out}{' and its figures' if figures else ''} …")
    mark = time.perf_counter()
    save_result(result, out, figures=figures, overwrite=args.overwrite, expected=state)
    times["saving"] = time.perf_counter() - mark - times.get("figures", 0.0)
    log.info("saving: %.2f s (result.npz, summary.json)", times["saving"])
    if "figures" in times:
        log.info("figures: %.2f s", times["figures"])
    sim_time = time.perf_counter() - start
    resolved = replace(spec, trajectory=result.config.get("run_spec", {}).get("trajectory",
                                                                          spec.trajectory))
    print(format_summary(result.metrics(), resolved, out, sim_time, times,
                         fit=getattr(built.trajectory, "fit_summary", None)))
    if args.html is not None:
        from ..viz.animation import export_html
        _stage(f"writing the animation {args.html} …")
        summary = export_html(result, args.html, robot=built.robot)
        print(html_line(args.html, summary))
    if live is not None:
        _finish_live(live, args, result)
    return 0 if result.status == "ok" else 1


def _check_live_flags(args) -> None:
    """The live view's options need ``--live``."""
    if not args.live:
        for flag in ("live_pace", "port", "serve_for"):
            if getattr(args, flag) is not None:
                raise ConfigError(f"--{flag.replace('_', '-')} needs --live")


def _start_live(args, built):
    """With ``--live``: the live server, started (and its URL printed) before the run."""
    if not args.live:
        return None
    import numpy as np

    from ..viz.animation import check_html_robot
    from ..viz.animation.live import LiveRun

    check_html_robot(built.robot)
    q0 = built.trajectory.evaluate(0.0).q.reshape(-1)
    if built.options.q0_offset is not None:
        q0 = q0 + np.asarray(built.options.q0_offset, float)
    live = LiveRun(built.robot, built.trajectory, q0, built.options.duration, port=args.port,
                   pace=args.live_pace)
    print(f"live view on 127.0.0.1 only: {live.url} (the arm moves as the run computes)",
          flush=True)
    return live


def _finish_live(live, args, result) -> None:
    """After the run: say what the live view cost, then serve the finished animation."""
    print(live.overhead(result.wall_time_s), flush=True)

    def ready(url, summary) -> None:
        print(f"the finished run is playable at {url} ({summary.n_frames} frames at "
              f"{summary.fps:g} frames/s); press Ctrl-C to stop", flush=True)

    try:
        live.finish(result, serve_for_s=args.serve_for, on_ready=ready)
    except KeyboardInterrupt:
        print("oft run: live view stopped", file=sys.stderr)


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
                   times: dict[str, float] | None = None, fit: str | None = None) -> str:
    """A readable table of the run's metrics; `wall` is the total wall time, s, `times`
    its split by stage (build, simulation, saving, figures), s, and `fit` what was fitted
    to a user's trajectory samples."""
    from ..results.metrics import DURATION, THETA_HAT_FINAL, THETA_TRUE, summary_rows

    rows = [
        ("robot / trajectory", f"{spec.robot} / {spec.trajectory or 'default'}"),
        *([("trajectory fit", fit)] if fit else []),
        ("controller / preset", f"{spec.controller} / "
         f"{spec.preset_file or spec.preset}"
         + (f" + friction columns {spec.adapt_friction}" if spec.adapt_friction else "")),
        ("θ̂(0)", f"from {spec.theta0_file}" if getattr(spec, "theta0_file", None)
         else f"{spec.theta0_scale:g} · θ"),
        ("sensor", _sensor_text(spec.sensor)),
        ("plant", spec.plant.summary()),
        *summary_rows(m),
        ("‖θ̂ − θ‖ / ‖θ‖ final", _relative_error(m[THETA_HAT_FINAL.key], m[THETA_TRUE.key])),
        ("wall time", _wall_text(wall, m[DURATION.key], times)),
        ("results", str(out)),
    ]
    width = max(display_width(k) for k, _ in rows)
    return "\n".join(k + " " * (width - display_width(k) + 2) + v for k, v in rows)


def _relative_error(estimate, truth) -> str:
    import numpy as np

    estimate, truth = np.asarray(estimate, float), np.asarray(truth, float)
    if estimate.size == 0 or estimate.shape != truth.shape or not np.linalg.norm(truth) > 0:
        return "n/a"
    return f"{np.linalg.norm(estimate - truth) / np.linalg.norm(truth):.3g}"

