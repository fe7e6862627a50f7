"""``continuum serve``, ``controller-sim``, ``request`` and ``demo``: the zenoh side of the command line."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time

import numpy as np

from planner.errors import InvalidInputError
from planner.modelfile import load_model
from service.cli import physics as cli_physics
from service.cli.common import (
    DEFAULT_MODEL,
    add_environment_option,
    add_json_option,
    add_model_option,
    add_rerun_options,
    check_rerun_args,
    environment_arg,
    load_robot_arg,
)
from service.cli.demo import DEMO_GOALS, run_demo
from service.node.plan_worker import GRASP_BUDGET, REACH_BUDGET
from service.protocol.transport import (
    DEFAULT_ENDPOINT,
    MODES,
    default_prefix,
    live_tokens,
    make_config,
    open_session,
    service_token,
)

log = logging.getLogger("continuum")


#: The liveliness tokens of every planner service on a default prefix, ``continuum/<robot>/alive/<session>``:
#: where ``request``, ``teleop`` and ``environment publish`` look when given no --robot, --model or --prefix.
SERVICE_SEARCH = service_token(default_prefix("*"), "*")
#: How long they wait for those tokens (s).
SERVICE_SEARCH_WAIT = 1.0
#: What --prefix defaults to for the commands that find the service.
FOUND_PREFIX_HELP = "key prefix (default: continuum/<robot name> of --robot or --model, else the one service running)"


def add_zenoh_options(
    p: argparse.ArgumentParser,
    *,
    listen_default: list[str],
    connect_default: list[str],
    prefix_help: str = "key prefix (default: continuum/<robot name>)",
) -> None:
    p.add_argument("--prefix", help=prefix_help)
    p.add_argument(
        "--mode",
        choices=MODES,
        help="zenoh session mode (default: peer; client: through the peer or router given with --connect)",
    )
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to listen on, repeatable (default: {listen_default or 'none'})",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"zenoh endpoint to connect to, repeatable (default: {connect_default or 'none'})",
    )
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help=(
            "this JSON5 zenoh configuration file instead of --mode, --listen and --connect (TLS, access control); "
            f"one that sets no listen endpoints listens {'on ' + listen_default[0] if listen_default else 'nowhere'}, "
            "one that does not set multicast scouting has it off"
        ),
    )
    p.set_defaults(listen_default=listen_default, connect_default=connect_default)


def check_zenoh_args(args) -> None:
    """Refuse --mode, --listen or --connect given with --zenoh-config: the file is the zenoh configuration.

    Raises
    ------
    InvalidInputError
        One of them was given with a configuration file.
    """
    if not getattr(args, "zenoh_config", None):
        return
    for name in ("mode", "listen", "connect"):
        if getattr(args, name, None) is not None:
            raise InvalidInputError(
                f"--{name}: not with --zenoh-config; set it in the file {args.zenoh_config} (the file is the "
                "whole zenoh configuration)"
            )


def endpoints_from(args) -> tuple[list[str], list[str]]:
    """The endpoints asked for; the default ones only when neither --listen nor --connect is given."""
    if args.listen is None and args.connect is None:
        listen = [] if args.mode == "client" else args.listen_default
        return listen, args.connect_default
    return args.listen or [], args.connect or []


def session_from(args):
    """The zenoh session the command's options ask for.

    With ``--zenoh-config`` the file is the configuration; a file that sets no listen endpoints listens
    where the command does by default (``serve``: ``tcp/127.0.0.1:7447``; the others: nowhere).
    """
    check_zenoh_args(args)
    if args.zenoh_config:
        return open_session(make_config(listen=args.listen_default, config_file=args.zenoh_config))
    listen, connect = endpoints_from(args)
    return open_session(make_config(listen=listen, connect=connect, mode=args.mode or "peer"))


def wait_for_interrupt(also: threading.Event | None = None) -> None:
    """Until Ctrl-C, SIGTERM or (when given) ``also`` is set."""
    stop = also or threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        while not stop.wait(0.2):
            pass
    finally:
        signal.signal(signal.SIGINT, previous)


def where(args) -> str:
    if args.zenoh_config:
        return f"zenoh configuration {args.zenoh_config}"
    listen, connect = endpoints_from(args)
    parts = [
        f"listening on {', '.join(listen)}" if listen else "",
        f"connected to {', '.join(connect)}" if connect else "",
    ]
    return "; ".join(p for p in parts if p) or "no endpoints"


def cmd_serve(args) -> int:
    from planner import MotionPlanner
    from service.node.server import PlannerService, PrefixTakenError

    check_zenoh_args(args)
    robot = load_robot_arg(args)
    environment = environment_arg(args)
    recorder = None
    if check_rerun_args(args):
        from planner import view

        recorder = view.ServiceRecorder(args.rerun, robot, spawn=args.rerun_spawn)
    session = session_from(args)
    try:
        motion = MotionPlanner(robot, rate_hz=args.rate, environment=environment)
        service = PlannerService(
            robot,
            session,
            prefix=args.prefix,
            rate_hz=args.rate,
            recorder=recorder,
            motion=motion,
            deadman=args.deadman,
            reach_budget=args.reach_budget,
            grasp_budget=args.grasp_budget,
        )
        try:
            service.start()
        except PrefixTakenError as exc:
            print(f"continuum serve: error: {exc}", file=sys.stderr)
            return 1
        try:
            log.info(
                "ready: planner service for %s on %s/* (%s; Ctrl-C to stop)", robot.name, service.prefix, where(args)
            )
            wait_for_interrupt(service.lost_event)
            if service.lost is not None:
                print(f"continuum serve: error: {service.lost}", file=sys.stderr)
                return 1
            log.info("stopped the planner service for %s", robot.name)
        finally:
            service.close()
    finally:
        session.close()
        if recorder is not None:
            recorder.close()
    return 0


def cmd_controller_sim(args) -> int:
    robot = load_robot_arg(args)
    controller = cli_physics.controller_factory(args.physics, args.gravity)  # bad input exits before zenoh opens
    session = session_from(args)
    try:
        with controller(
            robot, session, prefix=args.prefix, rate_hz=args.rate, state_rate_hz=args.state_rate, kp=args.kp, kd=args.kd
        ) as sim:
            log.info(
                "ready: simulated %s controller for %s on %s/* (%s; Ctrl-C to stop)",
                "MuJoCo" if args.physics == "mujoco" else "PD",
                robot.name,
                sim.prefix,
                where(args),
            )
            wait_for_interrupt()
    finally:
        session.close()
    return 0


def add_service_options(
    p: argparse.ArgumentParser, default_help: str = "default: the one planner service running"
) -> None:
    """``--model``, ``--force`` and ``--robot`` of a command that talks to a running service (found when none
    of them nor ``--prefix`` is given, see :func:`find_service`)."""
    add_model_option(p, default=None, default_help=default_help)
    p.add_argument("--robot", help="robot name for the prefix instead of loading --model")


def request_prefix(args) -> str | None:
    """The service prefix ``--prefix``, ``--robot`` or ``--model`` names, in that order; None when none is
    given: then :func:`find_service` finds it.

    Raises
    ------
    InvalidInputError
        ``--model`` names no model file, or an invalid one.
    """
    if args.prefix:
        return args.prefix
    if args.robot:
        return default_prefix(args.robot)
    if args.model is not None:
        return default_prefix(load_model(args.model, allow_implausible=args.force).name)
    return None


def find_service(session, command: str, wait: float = SERVICE_SEARCH_WAIT) -> str:
    """The prefix of the one planner service alive on a default prefix (a liveliness token on
    :data:`SERVICE_SEARCH`), said on stderr.

    Parameters
    ----------
    session : zenoh.Session
    command : str
        The command name, for the line on stderr.
    wait : float
        How long to wait for the tokens (s).

    Raises
    ------
    NoServiceError
        No service's token is alive.
    InvalidInputError
        Several services are alive: the user must say which.
    """
    from service.protocol.client import NoServiceError

    t0 = time.monotonic()
    deadline = t0 + wait
    while True:  # asked again until ``wait`` is up: a connection still being made answers nothing at once
        keys = live_tokens(session, SERVICE_SEARCH, timeout=max(0.05, deadline - time.monotonic()))
        prefixes = sorted({key.rsplit("/alive/", 1)[0] for key in keys})
        if prefixes or time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    if not prefixes:
        raise NoServiceError(
            f"no planner service on {default_prefix('*')} (looked for any, as no --robot, --model or --prefix was "
            f"given: no liveliness token at {SERVICE_SEARCH} after {time.monotonic() - t0:.1f} s): is `continuum "
            "serve` running and connected to this endpoint? A service on a prefix of its own needs --prefix"
        )
    if len(prefixes) > 1:
        raise InvalidInputError(
            f"{len(prefixes)} planner services are running ({', '.join(prefixes)}); say which with --robot NAME "
            "(or --model) or --prefix PREFIX"
        )
    print(f"continuum {command}: using the planner service on {prefixes[0]}", file=sys.stderr)
    return prefixes[0]


def cmd_router(args) -> int:
    check_zenoh_args(args)
    listen = args.listen or [DEFAULT_ENDPOINT]
    if args.zenoh_config:  # a file that sets no mode is a router's; one with no listen endpoints listens on loopback
        conf = make_config(listen=listen, mode="router", config_file=args.zenoh_config)
        place = f"as zenoh configuration {args.zenoh_config} says"
    else:
        conf = make_config(listen=listen, connect=args.connect or [], mode="router")
        place = f"listening on {', '.join(listen)}"
    session = open_session(conf)
    try:
        log.info("ready: zenoh router %s %s (Ctrl-C to stop)", session.info.zid(), place)
        wait_for_interrupt()
    finally:
        session.close()
    return 0


def service_prefix(session, args, prefix: str | None) -> str | None:
    """``prefix``, or that of the one planner service found (:func:`find_service`); None when none is found, said
    on stderr (the command then exits 1)."""
    from service.protocol.client import NoServiceError

    if prefix is not None:
        return prefix
    try:
        return find_service(session, args.command)
    except NoServiceError as exc:
        print(f"continuum {args.command}: {exc}", file=sys.stderr)
        return None


def cmd_request(args) -> int:
    from service.protocol.client import NoServiceError, PlannerClient

    prefix = request_prefix(args)
    environment = environment_arg(args) if args.action in ("reach", "grasp") else None
    session = session_from(args)
    try:
        if prefix is None:
            prefix = find_service(session, args.command)
        client = PlannerClient(session, prefix, timeout=args.timeout)
        if args.action == "status":
            reply = client.status()
        elif args.action == "stop":
            reply = client.stop()
        elif args.action == "grasp":
            options = {key: getattr(args, key) for key in ("height", "clearance") if getattr(args, key) is not None}
            reply = client.grasp(
                args.center, args.axis, args.radius, execute=args.execute, environment=environment, **options
            )
        else:
            reply = client.reach(
                [args.x, args.y, args.z], args.direction, execute=args.execute, environment=environment
            )
    except NoServiceError as exc:
        print(f"continuum request: {exc}", file=sys.stderr)
        return 1
    finally:
        session.close()
    if args.json:
        print(json.dumps(reply, indent=2))
    elif args.action == "status":
        print(_status_text(reply))
    else:
        print(f"{reply.get('id')}: {reply.get('status')} - {reply.get('message')}")
        if reply.get("config") is not None:
            for j, (s, k, phi) in enumerate(reply["config"]):
                print(f"  section {j + 1}: s = {s:.5f} m, kappa = {k:.4f} 1/m, phi = {np.degrees(phi):8.3f} deg")
            if reply.get("wrap_angle") is not None:
                print(
                    f"  wrap {np.degrees(reply['wrap_angle']):.1f} deg, clearance {reply['clearance'] * 1e3:.2f} mm, "
                    f"solve {reply['solve_time']:.2f} s"
                )
            else:
                solver = {"fast": "the fast path", "ipopt": "IPOPT", "start": "the start kept"}.get(
                    reply.get("solver"), reply.get("solver")
                )
                print(
                    f"  position error {reply['position_error'] * 1e3:.4f} mm, solve {reply['solve_time'] * 1e3:.2f} ms"
                    + ("" if solver is None else f" ({solver})")
                )
        if reply.get("trajectory"):
            t = reply["trajectory"]
            print(f"  executing trajectory {t['id']}: {t['duration']:.3f} s, {t['samples']} samples")
    if args.action == "status":
        return 0
    return 0 if reply.get("status") in ("solved", "stopped") else 1


def _status_text(status: dict) -> str:
    counters = ", ".join(f"{k} {v}" for k, v in status.get("counters", {}).items())
    age = status.get("measured_state_age")
    lines = [
        f"{status.get('robot')}: {status.get('state')}"
        + (f" (trajectory {status['trajectory']})" if status.get("trajectory") else ""),
        f"  session {status.get('session')}, next seq {status.get('seq')}",
        f"  controller: {status.get('controller') or 'none followed'} ({status.get('controllers')} alive)",
        f"  measured state: {'none yet' if age is None else f'{age:.3f} s old'}"
        + (f"; fault: {status['state_fault']}" if status.get("state_fault") else ""),
        f"  last error: {status.get('last_error') or 'none'}",
        f"  counters: {counters}",
    ]
    return "\n".join(lines)


def cmd_demo(args) -> int:
    check_rerun_args(args)
    return run_demo(
        model_name=args.model,
        plot=args.plot,
        rate_hz=args.rate,
        port=args.port,
        as_json=args.json,
        physics=args.physics,
        gravity=args.gravity,
        rerun=args.rerun,
        rerun_spawn=args.rerun_spawn,
        goal_count=args.goals,
    )


def register(sub) -> None:
    """Add the transport commands to the ``continuum`` parser."""
    _register_serve(sub)
    _register_controller_sim(sub)
    _register_router(sub)
    _register_request(sub)
    _register_demo(sub)


def _register_serve(sub) -> None:
    """``continuum serve``: the planner service."""
    p = sub.add_parser("serve", help="run the planner service over zenoh")
    add_model_option(p)
    p.add_argument("--rate", type=float, default=500.0, help="setpoint rate in Hz (default: 500)")
    p.add_argument(
        "--deadman",
        type=float,
        default=0.5,
        help="teleop: seconds without an operator command before a moving trunk brakes to rest (default: 0.5)",
    )
    p.add_argument(
        "--reach-budget",
        type=float,
        default=REACH_BUDGET,
        help=f"longest a reach request may plan, in s, before it is abandoned (default: {REACH_BUDGET:g})",
    )
    p.add_argument(
        "--grasp-budget",
        type=float,
        default=GRASP_BUDGET,
        help=f"longest a grasp request may plan, in s, before it is abandoned (default: {GRASP_BUDGET:g})",
    )
    add_environment_option(p)
    add_rerun_options(p)
    add_zenoh_options(p, listen_default=[DEFAULT_ENDPOINT], connect_default=[])
    p.set_defaults(func=cmd_serve, long_running=True)


def _register_controller_sim(sub) -> None:
    """``continuum controller-sim``: the simulated controller."""
    p = sub.add_parser("controller-sim", help="run a simulated PD controller that follows the setpoints")
    add_model_option(p)
    p.add_argument("--rate", type=float, default=1000.0, help="servo loop rate in Hz (default: 1000)")
    p.add_argument("--state-rate", type=float, default=100.0, help="state publish rate in Hz (default: 100)")
    p.add_argument("--kp", type=float, default=3600.0, help="PD stiffness in 1/s^2 (default: 3600)")
    p.add_argument("--kd", type=float, default=120.0, help="PD damping in 1/s (default: 120)")
    cli_physics.add_physics_options(p)
    add_zenoh_options(p, listen_default=[], connect_default=[DEFAULT_ENDPOINT])
    p.set_defaults(func=cmd_controller_sim, long_running=True)


def _register_router(sub) -> None:
    """``continuum router``: a zenoh router."""
    p = sub.add_parser("router", help="run a zenoh router where services, controllers and operators meet")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default: {DEFAULT_ENDPOINT})",
    )
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="another router to connect to, repeatable")
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help=(
            "this JSON5 zenoh configuration file instead of --listen and --connect; one that sets no mode is a "
            f"router, no listen endpoints listens on {DEFAULT_ENDPOINT}, no multicast scouting has it off"
        ),
    )
    p.set_defaults(func=cmd_router, long_running=True)


def _register_request(sub) -> None:
    """``continuum request ACTION``: one request to a running service."""
    p = sub.add_parser("request", help="send a request to a running service and print the reply")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, text in (
        ("reach", "plan a tip goal (and with --execute stream it to the controller)"),
        ("grasp", "plan a whole-arm wrap around a cylinder (and with --execute stream the approach)"),
        ("status", "query what the service is doing"),
        ("stop", "brake the running motion to rest within the limits"),
    ):
        q = actions.add_parser(name, help=text)
        add_service_options(q)
        q.set_defaults(func=cmd_request, command="request", command_parser=q)
        if name == "reach":
            q.add_argument("--x", type=float, required=True, help="goal tip position x (m, base frame)")
            q.add_argument("--y", type=float, required=True, help="goal tip position y (m)")
            q.add_argument("--z", type=float, required=True, help="goal tip position z (m)")
            q.add_argument("--direction", type=float, nargs=3, metavar=("DX", "DY", "DZ"), help="tip tangent goal")
            q.add_argument("--execute", action="store_true", help="stream the trajectory to the controller")
        if name == "grasp":
            q.add_argument(
                "--center", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"), help="axis point (m)"
            )
            q.add_argument(
                "--axis", type=float, nargs=3, required=True, metavar=("AX", "AY", "AZ"), help="axis direction"
            )
            q.add_argument("--radius", type=float, required=True, help="cylinder radius (m)")
            q.add_argument("--height", type=float, help="cylinder length along the axis (m; default: unbounded)")
            q.add_argument("--clearance", type=float, help="gap kept between trunk and object (m; default 0.002)")
            q.add_argument("--execute", action="store_true", help="stream the approach to the controller when grasped")
        if name in ("reach", "grasp"):
            q.add_argument(
                "--environment",
                metavar="FILE",
                help="TOML or JSON environment file sent with the request (this request only; 'none' for nothing)",
            )
        q.add_argument("--timeout", type=float, default=10.0, help="reply timeout in s (default: 10)")
        add_json_option(q)
        add_zenoh_options(q, listen_default=[], connect_default=[DEFAULT_ENDPOINT], prefix_help=FOUND_PREFIX_HELP)


def _register_demo(sub) -> None:
    """``continuum demo``: the whole product on loopback."""
    p = sub.add_parser("demo", help="service + simulated controller + goals on loopback, with a table and a plot")
    p.add_argument("--model", default=DEFAULT_MODEL, help="model name or TOML file (default: air-octor)")
    p.add_argument("--rate", type=float, default=500.0, help="setpoint rate in Hz (default: 500)")
    p.add_argument("--port", type=int, default=0, help="loopback TCP port (default: a free one)")
    p.add_argument("--plot", default="demo.png", help="where to save the plot (default: demo.png; '' for none)")
    p.add_argument(
        "--goals",
        type=int,
        choices=range(1, DEMO_GOALS + 1),
        default=DEMO_GOALS,
        metavar=f"1..{DEMO_GOALS}",
        help=f"how many of the demo's {DEMO_GOALS} goals to visit, in order (default: {DEMO_GOALS})",
    )
    cli_physics.add_physics_options(p)
    add_rerun_options(p)
    add_json_option(p)
    p.set_defaults(func=cmd_demo)
