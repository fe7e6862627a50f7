"""``continuum demo``: the whole product on loopback in one command.

Starts the planner service and the simulated controller as two zenoh peers on
127.0.0.1, sends a few reach goals from a third peer (the operator), follows
execution, prints a table (goal, status, solve time, final tip error computed
from the untangled *measured* state) and saves a plot.
"""

from __future__ import annotations

import logging
import random
import socket
import threading
import time

import numpy as np

import planner
from planner import configs_from_section_lengths, limit_violations, tangle, tip_position, untangle
from planner.robot import as_robot
from service import messages
from service.client import PlannerClient
from service.controller_sim import ControllerSim
from service.server import PlannerService
from service.transport import make_config, open_session

log = logging.getLogger(__name__)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now.

    Drawn below Linux's ephemeral range (32768-60999), so that an outgoing
    connection opened meanwhile cannot take it before zenoh listens on it.
    """
    rng = random.SystemRandom()
    for _ in range(200):
        port = rng.randrange(20000, 32000)
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise OSError("no free TCP port on 127.0.0.1 in 20000-32000")


def demo_configs(model: planner.Robot) -> list[np.ndarray]:
    """A few feasible target shapes: each section bent in a different direction."""
    model = as_robot(model)
    out = []
    for level, turn in ((0.35, 0.0), (0.6, 2.1), (0.5, 4.2), (0.2, 1.0)):
        config = np.array(model.straight_config)
        for j, sec in enumerate(model.sections):
            width = sec.length_max - sec.length_min
            kappa = level * width / (sec.radius * (sec.length_max + sec.length_min))
            config[j] = [sec.length_min + (0.4 + 0.2 * level) * width, kappa, np.angle(np.exp(1j * (turn + 1.3 * j)))]
        for _ in range(20):  # shrink the bend until every limit holds
            lengths = planner.section_lengths_from_configs(model, config)
            if not limit_violations(model, tangle(model, lengths)):
                break
            config[:, 1] *= 0.8
        out.append(config)
    return out


def run_demo(
    *,
    model_name: str = "air-octor",
    plot: str | None = "demo.png",
    rate_hz: float = 500.0,
    port: int = 0,
    settle: float = 0.4,
) -> int:
    """Run the demo; returns the process exit status (0 when every goal was reached within 1 mm)."""
    model = planner.load_robot(model_name)
    port = port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    # Zenoh peers do not forward for each other: the operator connects to the
    # controller too, to see its state.
    sim_endpoint = f"tcp/127.0.0.1:{free_port()}"
    goals = [tip_position(model, c) for c in demo_configs(model)]
    recorded = {"setpoint_t": [], "setpoints": [], "state_t": [], "state": []}
    t0 = time.perf_counter()
    rec_lock = threading.Lock()

    def on_setpoint(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with rec_lock:
            recorded["setpoint_t"].append(time.perf_counter() - t0)
            recorded["setpoints"].append(msg["cable_lengths"])

    def on_state(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with rec_lock:
            recorded["state_t"].append(time.perf_counter() - t0)
            recorded["state"].append(msg["cable_lengths"])

    print(f"continuum demo: robot {model.name} ({model.n_sections} sections), zenoh peers on {endpoint}")
    server_session = open_session(make_config(listen=[endpoint]))
    sim_session = open_session(make_config(listen=[sim_endpoint], connect=[endpoint]))
    client_session = open_session(make_config(connect=[endpoint, sim_endpoint]))
    rows = []
    try:
        with (
            PlannerService(model, server_session, rate_hz=rate_hz) as service,
            ControllerSim(model, sim_session) as sim,
        ):
            subs = [
                client_session.declare_subscriber(f"{service.prefix}/setpoints", on_setpoint),
                client_session.declare_subscriber(f"{service.prefix}/state", on_state),
            ]
            client = PlannerClient(client_session, service.prefix, timeout=10.0)
            _wait_until_connected(client)
            for i, goal in enumerate(goals):
                reply = client.reach(goal, execute=True, request_id=f"goal-{i + 1}")
                if reply.get("trajectory"):
                    _wait_idle(client, timeout=reply["trajectory"]["duration"] + 5.0)
                    time.sleep(settle)
                measured = untangle(model, sim.position)
                reached = tip_position(model, configs_from_section_lengths(model, measured))
                rows.append(
                    (
                        i + 1,
                        goal,
                        reply["status"],
                        reply.get("solve_time"),
                        float(np.linalg.norm(reached - goal)),
                        reply["trajectory"]["duration"] if reply.get("trajectory") else None,
                    )
                )
            for sub in subs:
                sub.undeclare()
    finally:
        for session in (client_session, sim_session, server_session):
            session.close()
    _print_table(rows)
    if plot:
        _plot(model, goals, recorded, rows, plot)
        print(f"plot saved to {plot}")
    ok = all(r[2] == "solved" and r[4] < 1e-3 for r in rows)
    return 0 if ok else 1


def _wait_until_connected(client: PlannerClient, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            client.status()
            return
        except TimeoutError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def _wait_idle(client: PlannerClient, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.status()["state"] == "idle":
            return
        time.sleep(0.02)
    raise TimeoutError("trajectory did not finish in time")


def _print_table(rows) -> None:
    print()
    print(
        f"{'goal':>4}  {'x [m]':>8} {'y [m]':>8} {'z [m]':>8}  {'status':<11} {'solve [ms]':>10} "
        f"{'motion [s]':>10} {'tip error [mm]':>14}"
    )
    for i, goal, status, solve, err, duration in rows:
        solve_text = f"{solve * 1e3:10.2f}" if solve is not None else f"{'-':>10}"
        dur_text = f"{duration:10.2f}" if duration is not None else f"{'-':>10}"
        print(
            f"{i:>4}  {goal[0]:8.4f} {goal[1]:8.4f} {goal[2]:8.4f}  {status:<11} {solve_text} {dur_text} "
            f"{err * 1e3:14.4f}"
        )
    print("tip error: distance from the goal to the tip computed from the controller's measured, untangled state")


def _plot(model, goals, recorded, rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with_state = np.array(recorded["state"]) if recorded["state"] else None
    fig = plt.figure(figsize=(13, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    if with_state is not None:
        picks = np.linspace(0, len(with_state) - 1, 12).astype(int)
        for k, idx in enumerate(picks):
            config = configs_from_section_lengths(model, untangle(model, with_state[idx]))
            pts = planner.backbone(model, config)
            ax3.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=plt.cm.viridis(k / len(picks)), lw=1.5)
    g = np.array(goals)
    ax3.scatter(g[:, 0], g[:, 1], g[:, 2], color="red", marker="x", s=60, label="goals")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title(f"{model.name}: measured shapes (untangled) over time")
    ax3.legend()
    n = model.n_sections
    sp = np.array(recorded["setpoints"]) if recorded["setpoints"] else None
    origin = recorded["setpoint_t"][0] if recorded["setpoint_t"] else 0.0  # first setpoint at t = 0
    recorded = {
        **recorded,
        "setpoint_t": np.subtract(recorded["setpoint_t"], origin),
        "state_t": np.subtract(recorded["state_t"], origin),
    }
    for j, sec in enumerate(model.sections):
        ax = fig.add_subplot(n, 2, 2 * (j + 1))
        if sp is not None:
            ax.plot(recorded["setpoint_t"], sp[:, j, :], lw=1.0)
        if with_state is not None:
            ax.plot(recorded["state_t"], with_state[:, j, :], "k:", lw=0.8)
        own = j == 0 or not model.is_tendon  # the actuator length is the section length
        lo = sec.actuator_min if sec.actuator_min is not None else (sec.length_min if own else None)
        hi = sec.actuator_max if sec.actuator_max is not None else (sec.length_max if own else None)
        for limit in (lo, hi):
            if limit is not None:
                ax.axhline(limit, color="red", lw=0.8, ls="--")
        ax.set_ylabel(f"{sec.name} [m]")
        if j == 0:
            ax.set_title("cable setpoints (solid), measured (dotted), travel limits (red)")
        if j == n - 1:
            ax.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
