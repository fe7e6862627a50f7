"""The environment command: check an environment file against a robot, or publish it to a service."""

from __future__ import annotations

import logging

import planner
from planner.clearance import check_base_clear
from service.cli.common import add_json_option, add_model_option, emit, load_robot_arg
from service.node.environment_intake import describe

log = logging.getLogger("continuum")


def cmd_environment_check(args) -> int:
    """Load an environment file, refuse what no plan could use, say what it holds."""
    robot = load_robot_arg(args)
    environment = planner.load_environment(args.file)
    check_base_clear(robot, environment)
    payload = {"model": robot.name, "file": args.file, **environment.to_dict()}
    emit(args, payload, f"{args.file}: {describe(environment)}; usable with {robot.name}")
    return 0


def cmd_environment_publish(args) -> int:
    """Publish an environment file on ``<prefix>/environment`` and keep it in force until Ctrl-C.

    With ``--model`` the file is checked against that model first; the service checks it against its own
    on arrival either way (a map it refuses is counted as ``bad_environment`` in its status).
    """
    from service.cli import network as commands
    from service.protocol.client import EnvironmentPublisher

    environment = planner.load_environment(args.file)
    if args.model is not None:
        check_base_clear(load_robot_arg(args), environment)
    prefix = commands.request_prefix(args)
    session = commands.session_from(args)
    try:
        prefix = commands.service_prefix(session, args, prefix)
        if prefix is None:
            return 1
        with EnvironmentPublisher(session, prefix, environment):
            log.info(
                "ready: publishing %s on %s/environment (%s; Ctrl-C withdraws it: the map goes stale)",
                describe(environment),
                prefix,
                commands.where(args),
            )
            commands.wait_for_interrupt()
    finally:
        session.close()
    return 0


def register(sub) -> None:
    """Add the ``environment`` command to the ``continuum`` parser."""
    from service.cli import network as commands

    p = sub.add_parser("environment", help="check an environment file, or publish it to a running service")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    q = actions.add_parser("check", help="load an environment file and say what it holds")
    q.add_argument("file", metavar="FILE", help="TOML or JSON environment file")
    add_model_option(q)
    add_json_option(q)
    q.set_defaults(func=cmd_environment_check)
    q = actions.add_parser(
        "publish", help="publish an environment file on <prefix>/environment and keep it in force until Ctrl-C"
    )
    q.add_argument("file", metavar="FILE", help="TOML or JSON environment file")
    commands.add_service_options(
        q, default_help="checked against it first; default: the one planner service running, which checks it"
    )
    commands.add_zenoh_options(
        q, listen_default=[], connect_default=[commands.DEFAULT_ENDPOINT], prefix_help=commands.FOUND_PREFIX_HELP
    )
    q.set_defaults(func=cmd_environment_publish, long_running=True)
