"""``oft animate``: watch results in the browser, live or as one offline HTML file."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import ConfigError
from .args import add_robot_arguments, positive_float, robot_options


def add_parser(sub) -> None:
    """``oft animate``: watch results in the browser, live or as one offline HTML file."""
    p = sub.add_parser(
        "animate", help="animate results folders in the browser (meshcat)",
        description="Animate results folders with meshcat: the arm as simulated on its floor, a "
                    "translucent ghost of the desired trajectory, the tip paths and a legend. "
                    "Several folders (or an experiment folder with --runs) share one page and "
                    "one clock. Without --html, serve it live on 127.0.0.1 until Ctrl-C; with "
                    "--html, write one offline HTML file (open FILE.html#t=2.5 to start paused "
                    "at t = 2.5 s).")
    p.add_argument("result", type=Path, nargs="+", metavar="RESULT_DIR",
                   help="folders written by oft run, or one experiment folder (with --runs)")
    p.add_argument("--runs", default=None, metavar="A,B,…",
                   help="runs of an experiment folder: run indices, run ids (folder names "
                        "under runs/) or controller labels, comma-separated")
    p.add_argument("--layout", default="side", choices=["side", "overlay"],
                   help="several runs side by side (default) or overlaid in per-run colours")
    p.add_argument("--label", action="append", default=None, metavar="TEXT",
                   help="label of each run on the page, in order (repeatable; default: the "
                        "controller, or the run id)")
    p.add_argument("--html", type=Path, default=None, metavar="FILE",
                   help="write one self-contained HTML file instead of serving live")
    p.add_argument("--fps", type=positive_float, default=30.0, metavar="N",
                   help="animation frames per second, 1–60 (default 30)")
    p.add_argument("--robot", default=None, metavar="NAME_OR_URDF",
                   help="robot to draw (default: the one recorded in each result)")
    add_robot_arguments(p, torque_limit=False)
    p.add_argument("--tip-frame", default=None, metavar="FRAME",
                   help="frame whose path is drawn (default: 'tip', else the last frame)")
    p.add_argument("--no-ghost", action="store_true", help="do not draw the desired-trajectory ghost")
    p.add_argument("--port", type=int, default=None,
                   help="web port of the live server (default: the first free one from 7000)")
    p.add_argument("--serve-for", type=positive_float, default=None, metavar="S",
                   help="stop the live server after S seconds (default: run until Ctrl-C)")
    p.set_defaults(func=cmd_animate)


def result_folders(paths: list[Path], runs: str | None) -> list[tuple[Path, str | None]]:
    """The results folders to show and their default labels: `paths` themselves, or the
    runs of one experiment folder (``runs/<index>-<label>/``) chosen by `runs`."""
    from ..viz.animation.options import MAX_RUNS

    run_dir = paths[0] / "runs"
    if len(paths) == 1 and run_dir.is_dir() and not (paths[0] / "result.npz").exists():
        found = sorted(p for p in run_dir.iterdir() if (p / "result.npz").is_file())
        if runs is None:
            if len(found) > MAX_RUNS:
                raise ConfigError(f"experiment folder {str(paths[0])!r} has {len(found)} runs; "
                                  f"choose at most {MAX_RUNS} with --runs (e.g. --runs 0,1; "
                                  f"runs: {', '.join(p.name for p in found[:12])}…)")
            chosen = found
        else:
            chosen = _pick(found, runs, paths[0])
        if not chosen:
            raise ConfigError(f"experiment folder {str(paths[0])!r} has no finished runs in runs/")
        return [(p, p.name) for p in chosen]
    if runs is not None:
        raise ConfigError(f"--runs picks runs of one experiment folder; {str(paths[0])!r} "
                          f"{'is one of several folders' if len(paths) > 1 else 'has no runs/'}")
    return [(p, None) for p in paths]


def _pick(found: list[Path], runs: str, folder: Path) -> list[Path]:
    chosen: list[Path] = []
    for token in (t.strip() for t in runs.split(",")):
        if token.isdigit():
            hits = [p for p in found if p.name.split("-", 1)[0].isdigit()
                    and int(p.name.split("-", 1)[0]) == int(token)]
        else:
            hits = [p for p in found if p.name == token or p.name.split("-", 1)[-1] == token]
        if not hits:
            raise ConfigError(f"--runs {token!r}: no such run in {str(folder)!r}; give run "
                              f"indices, run ids or labels: "
                              f"{', '.join(p.name for p in found[:12])}")
        chosen.extend(h for h in hits if h not in chosen)
    return chosen


def cmd_animate(args) -> int:
    """Run ``oft animate``."""
    from ..results.storage import load_result
    from ..viz.animation import AnimationOptions, export_html, serve_live
    from ..viz.animation.options import MAX_RUNS
    from ..viz.animation.scene import run_label

    folders = result_folders(args.result, args.runs)
    if len(folders) > MAX_RUNS:
        raise ConfigError(f"{len(folders)} results given; one page shows at most {MAX_RUNS}")
    if args.label is not None and len(args.label) != len(folders):
        raise ConfigError(f"{len(args.label)} --label for {len(folders)} runs; give one per run")
    if args.html is not None:
        from ..viz.animation import check_html_target
        check_html_target(args.html)
    results = [load_result(folder) for folder, _ in folders]
    robot = args.robot
    if args.package_dir or args.lock_joint:
        if robot is None:
            raise ConfigError("--package-dir and --lock-joint apply to --robot (the recorded "
                              "robot is loaded as it was run): add --robot NAME_OR_URDF")
        from ..model.catalog import load_robot
        robot = load_robot(robot, effort_limit=list(results[0].torque_limit), check=False,
                           **robot_options(args))
    labels = args.label or _labels(results, folders, run_label)
    options = AnimationOptions(fps=args.fps, ghost=not args.no_ghost, tip_frame=args.tip_frame,
                               layout=args.layout)
    if args.html is not None:
        summary = export_html(results, args.html, robot=robot, options=options,
                              labels=labels)
        print(html_line(args.html, summary))
        return 0
    what = str(folders[0][0]) if len(folders) == 1 else f"{len(folders)} runs"

    def ready(url, summary) -> None:
        print(f"meshcat scene of {what} ({summary.duration_s:g} s, {summary.n_frames} "
              f"frames at {summary.fps:g} frames/s), listening on 127.0.0.1 only:\n{url}\n"
              f"open it in a browser; press Ctrl-C to stop", flush=True)

    try:
        serve_live(results, robot=robot, port=args.port, serve_for_s=args.serve_for,
                   options=options, on_ready=ready, labels=labels)
    except KeyboardInterrupt:
        print("oft animate: stopped", file=sys.stderr)
    return 0


def _labels(results, folders, run_label) -> list[str]:
    """Default labels: the controller; where two runs would read the same, their folder."""
    labels = [run_label(r, i) for i, r in enumerate(results)]
    if len(set(labels)) < len(labels):
        labels = [name or folder.name for folder, name in folders]
    return labels


def html_line(path: Path, summary) -> str:
    runs = len(getattr(summary, "runs", ())) or 1
    size = Path(path).stat().st_size
    return (f"animation: {path} ({size / 1e6:.2f} MB, {runs} run{'s' if runs > 1 else ''}, "
            f"{summary.n_frames} frames at {summary.fps:g} frames/s, {summary.duration_s:g} s)")
