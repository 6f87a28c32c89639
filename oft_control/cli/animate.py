"""``oft animate``: watch a result in the browser, live or as one offline HTML file."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import ConfigError
from .args import add_robot_arguments, positive_float, robot_options


def add_parser(sub) -> None:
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
    add_robot_arguments(p, torque_limit=False)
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
    from ..results.storage import load_result
    from ..viz.animation import AnimationOptions, export_html, serve_live

    result = load_result(args.result)
    robot = args.robot
    if args.package_dir or args.lock_joint:
        if robot is None:
            raise ConfigError("--package-dir and --lock-joint apply to --robot (the recorded "
                              "robot is loaded as it was run): add --robot NAME_OR_URDF")
        from ..model.catalog import load_robot
        robot = load_robot(robot, effort_limit=list(result.torque_limit), check=False,
                           **robot_options(args))
    options = AnimationOptions(fps=args.fps, ghost=not args.no_ghost, tip_frame=args.tip_frame)
    if args.html is not None:
        from ..viz.animation import check_html_target
        check_html_target(args.html)
        summary = export_html(result, args.html, robot=robot, options=options)
        print(html_line(args.html, summary))
        return 0

    def ready(url, summary) -> None:
        print(f"meshcat scene of {args.result} ({summary.duration_s:g} s, {summary.n_frames} "
              f"frames at {summary.fps:g} frames/s), listening on 127.0.0.1 only:\n{url}\n"
              f"open it in a browser; press Ctrl-C to stop", flush=True)

    try:
        serve_live(result, robot=robot, port=args.port, serve_for_s=args.serve_for,
                   options=options, on_ready=ready)
    except KeyboardInterrupt:
        print("oft animate: stopped", file=sys.stderr)
    return 0


def html_line(path: Path, summary) -> str:
    size = Path(path).stat().st_size
    return (f"animation: {path} ({size / 1e6:.2f} MB, {summary.n_frames} frames at "
            f"{summary.fps:g} frames/s, {summary.duration_s:g} s)")

