"""``continuum serve``, ``controller-sim``, ``request`` and ``demo``."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading

import numpy as np

import planner
from planner.errors import InvalidInputError
from service.transport import DEFAULT_ENDPOINT, default_prefix, make_config, open_session

log = logging.getLogger("continuum")


def _add_zenoh_options(p: argparse.ArgumentParser, *, listen_default: list[str], connect_default: list[str]) -> None:
    p.add_argument("--prefix", help="key prefix (default: continuum/<robot name>)")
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
        help="use this zenoh configuration file as it is (router, TLS, access control)",
    )
    p.set_defaults(listen_default=listen_default, connect_default=connect_default)


def _session_from(args):
    listen = args.listen if args.listen is not None else args.listen_default
    connect = args.connect if args.connect is not None else args.connect_default
    return open_session(make_config(listen=listen, connect=connect, config_file=args.zenoh_config))


def _wait_for_interrupt() -> None:
    stop = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        while not stop.wait(0.2):
            pass
    finally:
        signal.signal(signal.SIGINT, previous)


def _cmd_serve(args) -> int:
    from service.server import PlannerService

    model = planner.load_model(args.model)
    session = _session_from(args)
    try:
        with PlannerService(model, session, prefix=args.prefix, rate_hz=args.rate) as service:
            log.warning("planner service for %s on %s/* (Ctrl-C to stop)", model.name, service.prefix)
            _wait_for_interrupt()
    finally:
        session.close()
    return 0


def _cmd_controller_sim(args) -> int:
    from service.controller_sim import ControllerSim

    model = planner.load_model(args.model)
    session = _session_from(args)
    try:
        with ControllerSim(
            model, session, prefix=args.prefix, rate_hz=args.rate, state_rate_hz=args.state_rate, kp=args.kp, kd=args.kd
        ) as sim:
            log.warning("simulated controller for %s on %s/* (Ctrl-C to stop)", model.name, sim.prefix)
            _wait_for_interrupt()
    finally:
        session.close()
    return 0


def _cmd_request(args) -> int:
    from service.client import PlannerClient

    model_name = args.robot or planner.load_model(args.model).name
    prefix = args.prefix or default_prefix(model_name)
    session = _session_from(args)
    try:
        client = PlannerClient(session, prefix, timeout=args.timeout)
        if args.what == "status":
            reply = client.status()
        else:
            direction = args.direction
            reply = client.reach([args.x, args.y, args.z], direction, execute=args.execute)
    except TimeoutError as exc:
        print(f"continuum request: {exc}")
        return 1
    finally:
        session.close()
    if args.json or args.what == "status":
        print(json.dumps(reply, indent=2))
    else:
        print(f"{reply.get('id')}: {reply.get('status')} - {reply.get('message')}")
        if reply.get("config") is not None:
            for j, (s, k, phi) in enumerate(reply["config"]):
                print(f"  section {j + 1}: s = {s:.5f} m, kappa = {k:.4f} 1/m, phi = {np.degrees(phi):8.3f} deg")
            print(f"  position error {reply['position_error'] * 1e3:.4f} mm, solve {reply['solve_time'] * 1e3:.2f} ms")
        if reply.get("trajectory"):
            t = reply["trajectory"]
            print(f"  executing trajectory {t['id']}: {t['duration']:.3f} s, {t['samples']} samples")
    return 0 if reply.get("status") in ("solved", None) or args.what == "status" else 1


def _cmd_demo(args) -> int:
    from service.demo import run_demo

    return run_demo(model_name=args.model, plot=args.plot, rate_hz=args.rate, port=args.port)


def register(sub) -> None:
    """Add the transport commands to the ``continuum`` parser."""
    model_help = f"model name ({', '.join(planner.available_models())}) or TOML file (default: air-octor)"

    p = sub.add_parser("serve", help="run the planner service over zenoh")
    p.add_argument("--model", default="air-octor", help=model_help)
    p.add_argument("--rate", type=float, default=500.0, help="setpoint rate in Hz (default: 500)")
    _add_zenoh_options(p, listen_default=[DEFAULT_ENDPOINT], connect_default=[])
    p.set_defaults(func=_cmd_serve)

    p = sub.add_parser("controller-sim", help="run a simulated PD controller that follows the setpoints")
    p.add_argument("--model", default="air-octor", help=model_help)
    p.add_argument("--rate", type=float, default=1000.0, help="servo loop rate in Hz (default: 1000)")
    p.add_argument("--state-rate", type=float, default=100.0, help="state publish rate in Hz (default: 100)")
    p.add_argument("--kp", type=float, default=3600.0, help="PD stiffness in 1/s^2 (default: 3600)")
    p.add_argument("--kd", type=float, default=120.0, help="PD damping in 1/s (default: 120)")
    _add_zenoh_options(p, listen_default=[], connect_default=[DEFAULT_ENDPOINT])
    p.set_defaults(func=_cmd_controller_sim)

    p = sub.add_parser("request", help="send a request to a running service and print the reply")
    p.add_argument("what", choices=["reach", "status"], help="reach: plan a tip position; status: query the service")
    p.add_argument("--model", default="air-octor", help=model_help + "; only its name is used, for the prefix")
    p.add_argument("--robot", help="robot name for the prefix instead of loading --model")
    p.add_argument("--x", type=float, default=0.0, help="tip x in m")
    p.add_argument("--y", type=float, default=0.0, help="tip y in m")
    p.add_argument("--z", type=float, default=0.0, help="tip z in m")
    p.add_argument("--direction", type=float, nargs=3, metavar=("DX", "DY", "DZ"), help="tip tangent goal")
    p.add_argument("--execute", action="store_true", help="stream the trajectory to the controller")
    p.add_argument("--timeout", type=float, default=10.0, help="reply timeout in s (default: 10)")
    p.add_argument("--json", action="store_true", help="print the raw JSON reply")
    _add_zenoh_options(p, listen_default=[], connect_default=[DEFAULT_ENDPOINT])
    p.set_defaults(func=_cmd_request)

    p = sub.add_parser("demo", help="service + simulated controller + goals on loopback, with a table and a plot")
    p.add_argument("--model", default="air-octor", help=model_help)
    p.add_argument("--rate", type=float, default=500.0, help="setpoint rate in Hz (default: 500)")
    p.add_argument("--port", type=int, default=0, help="loopback TCP port (default: a free one)")
    p.add_argument("--plot", default="demo.png", help="where to save the plot (default: demo.png; '' for none)")
    p.set_defaults(func=_cmd_demo)


__all__ = ["InvalidInputError", "register"]
