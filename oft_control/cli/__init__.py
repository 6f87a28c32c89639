"""The ``oft`` command, one module per subcommand: ``oft run`` reproduces the paper's two-link
experiment and runs any arm; ``oft robots`` lists the loadable arms; ``oft check`` reports a
model's integrity checks; the others animate, compare, time and tune runs."""

from __future__ import annotations

import argparse
import logging
import sys

from ..errors import OftError
from . import (
    animate,
    bench,
    check,
    compare,
    excite,
    experiment,
    export,
    identify,
    plot,
    robots,
    run,
    tune,
)
from .args import flag_hint
from .run import format_summary  # noqa: F401  (public: the README test prints it)

DESCRIPTION = ("oft run reproduces the paper's two-link experiment and runs any arm; oft robots "
               "lists the loadable arms; oft check reports a model's integrity checks; oft "
               "animate, oft experiment and oft bench animate, compare and time runs; oft "
               "plot, oft compare and oft export redraw, compare and export saved results; oft "
               "tune searches the adaptive OFT's gains for an arm; oft identify finds an arm's "
               "parameters and friction from a torque log, and oft excite designs a trajectory "
               "for it.")
"""The ``oft --help`` description (plain text: argparse prints it as is)."""

COMMANDS = (run, animate, plot, compare, export, robots, check, bench, experiment, tune, identify,
            excite)
"""The subcommand modules, in `oft --help` order; each offers ``add_parser(sub)``."""


def build_parser() -> argparse.ArgumentParser:
    """The ``oft`` argument parser with all subcommands."""
    parser = argparse.ArgumentParser(prog="oft", description=DESCRIPTION)
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log progress and stage timings (e.g. of oft run)")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _flags(parser: argparse.ArgumentParser, args) -> set[str]:
    """The option strings of the subcommand that ran (for `args.flag_hint`)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):   # the subcommands' action
            command = action.choices.get(args.command)
            if command is not None:
                return set(command._option_string_actions)
    return set()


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
        print(f"oft {args.command}: error: {exc}{flag_hint(str(exc), _flags(parser, args))}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"oft {args.command}: interrupted", file=sys.stderr)
        return 130


