"""The ``continuum`` command's parser and entry point; each command lives in its own module of this package.

Commands that use a robot take ``--model`` (a shipped model name or a TOML path;
``--force`` loads a file with implausible SI values); commands that print a
result take ``--json``; commands that take angles take ``--deg`` (radians
otherwise). Bad input prints one line saying what was wrong and exits with
status 2, before anything is written. A closed pipe (``| head``) ends the
command quietly, as for any Unix tool; Ctrl-C prints one line saying what was
stopped and what was or was not written.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

import planner
from planner.errors import InvalidInputError
from service.cli import cache, environment, figures, grasp, network, physics, plan, shapes, teleop
from service.cli.common import InterruptedWorkError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``continuum`` command."""
    parser = argparse.ArgumentParser(
        prog="continuum",
        description="Shape planner for multi-section continuum robots (SI units: m, rad, 1/m, s).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {planner.__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-v info, -vv debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors in the log")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = (shapes, plan, grasp, figures, environment, teleop, physics, network, cache)
    for module in modules:
        module.register(sub)
    for command in sub.choices.values():
        command.set_defaults(command_parser=command)  # the nested request actions set their own
    return parser


def main(argv=None) -> int:
    """Entry point of the ``continuum`` console script."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # refused by the command they were given to, with its usage
        getattr(args, "command_parser", parser).error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    # Long-running commands say when they are ready (INFO); one-shot commands only warn.
    base = logging.INFO if getattr(args, "long_running", False) and not args.quiet else logging.WARNING
    level = base - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except InvalidInputError as exc:
        print(f"continuum {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except InterruptedWorkError as exc:
        print(f"continuum {args.command}: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"continuum {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (| head): stop quietly, like any Unix tool.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
