"""``continuum demo``: the whole product on loopback in one command.

Starts the planner service and the simulated controller as two zenoh peers on
127.0.0.1, sends a few reach goals from a third peer (the operator), follows
execution, prints a table (goal, status, solve time, motion time; with the MuJoCo
controller also the simulated tip's distance from the goal) and saves a plot: the
measured shapes in 3-D with the goals numbered as in the table, every cable's
setpoint and measured length, and the tracking error between them.
"""

from __future__ import annotations

import json
import logging
import random
import socket
import threading
import time

import numpy as np

import planner
from planner import configs_from_section_lengths, limit_violations, plots, tangle, tip_position, untangle
from planner.errors import InvalidInputError
from planner.robot import as_robot
from service.cli.common import check_output_paths
from service.node.server import PlannerService
from service.protocol import messages
from service.protocol.client import PlannerClient
from service.protocol.transport import make_config, open_session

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


#: (bend level, direction in rad) of each of the demo's goal shapes (:func:`demo_configs`), and how many there are.
DEMO_SHAPES = ((0.35, 0.0), (0.6, 2.1), (0.5, 4.2), (0.2, 1.0))
DEMO_GOALS = len(DEMO_SHAPES)

#: Clearance (m) of the demo's goal shapes from the environment (the mount's is small near the base by nature).
DEMO_CLEARANCE = 0.0


def demo_configs(model: planner.Robot) -> list[np.ndarray]:
    """A few feasible target shapes clear of the model's environment (at least the base plane): each section
    bent in a different direction."""
    model = as_robot(model)
    environment = planner.reach.default_environment(model)
    out = []
    for level, turn in DEMO_SHAPES:
        config = np.array(model.straight_config)
        for j, sec in enumerate(model.sections):
            width = sec.length_max - sec.length_min
            kappa = level * width / (sec.radius * (sec.length_max + sec.length_min))
            config[j] = [sec.length_min + (0.4 + 0.2 * level) * width, kappa, np.angle(np.exp(1j * (turn + 1.3 * j)))]
        for _ in range(20):  # shrink the bend until every limit holds and the trunk keeps clear
            lengths = planner.section_lengths_from_configs(model, config)
            if not limit_violations(model, tangle(model, lengths)) and (
                planner.environment_clearance(model, environment, config) >= DEMO_CLEARANCE
            ):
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
    as_json: bool = False,
    physics: str = "pd",
    gravity: float = 0.0,
    rerun: str | None = None,
    rerun_spawn: bool = False,
    goal_count: int = DEMO_GOALS,
) -> int:
    """Run the demo; returns the process exit status (0 when every goal was solved and the controller's
    measured state came to within 1 mm of it: its tip computed from the untangled measured lengths).

    The PD simulator measures what it is commanded, so that distance says the controller followed, not
    how well a real trunk would reach: it is not shown. ``physics`` ``"mujoco"`` drives the MuJoCo model
    of the trunk instead of the PD simulator (with ``gravity`` in m/s^2); the table then shows the
    simulated tip's distance from the goal (``sim_tip_error``, m, in the JSON).
    ``rerun`` (a .rrd path) and ``rerun_spawn`` record the service in 3-D (:class:`planner.view.ServiceRecorder`).
    ``goal_count`` (1 to :data:`DEMO_GOALS`): how many of the demo's goals are visited, in order.
    """
    from service.cli.physics import controller_factory

    model = planner.load_robot(model_name)
    controller = controller_factory(physics, gravity)
    if physics == "mujoco":
        settle = max(settle, 1.5)  # the simulated trunk comes to rest within about 1.3 s
    if plot:
        check_output_paths(plot)
    port = port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    # Zenoh peers do not forward for each other: the operator connects to the
    # controller too, to see its state.
    sim_endpoint = f"tcp/127.0.0.1:{free_port()}"
    if not 1 <= goal_count <= DEMO_GOALS:
        raise InvalidInputError(f"goal_count: expected 1 to {DEMO_GOALS} goals, got {goal_count!r}")
    goals = [tip_position(model, c) for c in demo_configs(model)[:goal_count]]
    recorded, on_setpoint, on_state = _recording()
    if not as_json:
        print(f"continuum demo: robot {model.name} ({model.n_sections} sections), zenoh peers on {endpoint}")
    recorder = None
    if rerun is not None or rerun_spawn:
        from planner import view

        recorder = view.ServiceRecorder(rerun, model, spawn=rerun_spawn)
    server_session = open_session(make_config(listen=[endpoint]))
    sim_session = open_session(make_config(listen=[sim_endpoint], connect=[endpoint]))
    client_session = open_session(make_config(connect=[endpoint, sim_endpoint]))
    try:
        with (  # (the controller outlives the service: it is not reported gone while the service shuts down)
            controller(model, sim_session) as sim,
            PlannerService(model, server_session, rate_hz=rate_hz, recorder=recorder) as service,
        ):
            subs = [
                client_session.declare_subscriber(f"{service.prefix}/setpoints", on_setpoint),
                client_session.declare_subscriber(f"{service.prefix}/state", on_state),
            ]
            client = PlannerClient(client_session, service.prefix, timeout=10.0)
            _wait_until_connected(client)
            rows, followed = _run_goals(client, model, sim, goals, settle=settle, simulated=physics == "mujoco")
            for sub in subs:
                sub.undeclare()
    finally:
        for session in (client_session, sim_session, server_session):
            session.close()
        if recorder is not None:
            recorder.close()
    if plot:
        plot_demo(plot, model, goals, recorded)
    ok = all(r["status"] == "solved" for r in rows) and all(followed)
    if as_json:
        print(json.dumps({"model": model.name, "goals": rows, "plot": plot or None, "ok": ok}, indent=2))
    else:
        _print_table(rows)
        if plot:
            print(f"plot saved to {plot}")
    return 0 if ok else 1


def _recording():
    """Where the operator records what it receives, and the two subscriber callbacks that record it: every
    setpoint (its cable lengths and trajectory id) and every measured state, each with its time (s, from now)."""
    recorded = {"setpoint_t": [], "setpoints": [], "trajectory": [], "state_t": [], "state": []}
    t0 = time.perf_counter()
    lock = threading.Lock()

    def on_setpoint(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with lock:
            recorded["setpoint_t"].append(time.perf_counter() - t0)
            recorded["setpoints"].append(msg["cable_lengths"])
            recorded["trajectory"].append(msg["trajectory"])

    def on_state(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with lock:
            recorded["state_t"].append(time.perf_counter() - t0)
            recorded["state"].append(msg["cable_lengths"])

    return recorded, on_setpoint, on_state


def _run_goals(client: PlannerClient, model, sim, goals, *, settle: float, simulated: bool):
    """Reach and execute each goal in turn, waiting for the motion to end and ``settle`` s more.

    Returns the table's rows (with ``sim_tip_error`` when ``simulated``: the simulated trunk's tip) and, per
    goal, whether the controller's measured state came to within 1 mm of it.
    """
    rows, followed = [], []
    for i, goal in enumerate(goals):
        reply = client.reach(goal, execute=True, request_id=f"goal-{i + 1}")
        if reply.get("trajectory"):
            _wait_idle(client, timeout=reply["trajectory"]["duration"] + 5.0)
            time.sleep(settle)
        measured = untangle(model, sim.position)
        reached = tip_position(model, configs_from_section_lengths(model, measured))
        rows.append(
            {
                "goal": i + 1,
                "position": [float(v) for v in goal],
                "status": str(reply["status"]),
                "solve_time": reply.get("solve_time"),
                "duration": reply["trajectory"]["duration"] if reply.get("trajectory") else None,
            }
        )
        followed.append(float(np.linalg.norm(reached - goal)) < 1e-3)
        if simulated:
            rows[-1]["sim_tip_error"] = float(np.linalg.norm(sim.tip_position - goal))
    return rows, followed


def _wait_until_connected(client: PlannerClient, timeout: float = 10.0) -> None:
    """Until the service answers and follows a controller whose measured state it has."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            status = client.status()
            if status["controller"] and status["measured_state_age"] is not None and not status["state_fault"]:
                return
        except TimeoutError:
            pass
        if time.monotonic() > deadline:
            raise TimeoutError(f"the service did not follow the controller within {timeout:g} s")
        time.sleep(0.05)


def _wait_idle(client: PlannerClient, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.status()["state"] == "idle":
            return
        time.sleep(0.02)
    raise TimeoutError("trajectory did not finish in time")


def _print_table(rows) -> None:
    simulated = bool(rows) and "sim_tip_error" in rows[0]
    print()
    print(
        f"{'goal':>4}  {'x [m]':>8} {'y [m]':>8} {'z [m]':>8}  {'status':<11} {'solve [ms]':>10} {'motion [s]':>10}"
        + (f" {'sim tip error [mm]':>18}" if simulated else "")
    )
    for r in rows:
        x, y, z = r["position"]
        solve_text = f"{r['solve_time'] * 1e3:10.2f}" if r["solve_time"] is not None else f"{'-':>10}"
        dur_text = f"{r['duration']:10.2f}" if r["duration"] is not None else f"{'-':>10}"
        print(
            f"{r['goal']:>4}  {x:8.4f} {y:8.4f} {z:8.4f}  {r['status']:<11} {solve_text} {dur_text}"
            + (f" {r['sim_tip_error'] * 1e3:18.3f}" if "sim_tip_error" in r else "")
        )
    if simulated:
        print("sim tip error: distance from the goal to the simulated (MuJoCo) trunk's tip")


def plot_demo(path, model, goals, recorded) -> None:
    """Measured shapes in 3-D, setpoints against measured lengths per cable, and the tracking error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not recorded["setpoints"] or not recorded["state"]:
        raise RuntimeError("the demo recorded no setpoints or no state: nothing to plot")
    origin = recorded["setpoint_t"][0]  # the first setpoint is t = 0
    sp_t = np.subtract(recorded["setpoint_t"], origin)
    sp = np.array(recorded["setpoints"])
    st_t = np.subtract(recorded["state_t"], origin)
    st = np.array(recorded["state"])
    keep = st_t >= sp_t[0] - 0.2
    st_t, st = st_t[keep], st[keep]
    n, N = model.n_sections, model.n_cables
    colors = plots.cable_colors(n, N)
    fig = plt.figure(figsize=(15, 4 + 2.6 * (n + 1)), layout="constrained")
    grid = fig.add_gridspec(n + 1, 2, width_ratios=(1.0, 1.3))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    picks = np.linspace(0, len(st) - 1, 14).astype(int)
    configs = configs_from_section_lengths(model, untangle(model, st[picks]))
    plots.draw_backbones(fig, ax3, model, configs, st_t[picks], goals, list(range(1, len(goals) + 1)))
    ax3.set_title(f"{model.name}: measured shapes (untangled), colour: time")
    # each goal where the move to it arrives: the last setpoint of its trajectory (as the trajectory plot)
    ids = np.array(recorded["trajectory"])
    arrivals, numbers = [], []
    for i in range(len(goals)):
        mine = np.flatnonzero(ids == f"goal-{i + 1}")
        if mine.size:
            arrivals.append(sp_t[mine[-1]])
            numbers.append(i + 1)
    axes = []
    for j, sec in enumerate(model.sections):
        ax = fig.add_subplot(grid[j, 1], sharex=axes[0] if axes else None)
        axes.append(ax)
        for i in range(N):
            ax.plot(sp_t, sp[:, j, i], color=colors[j][i], lw=1.1, label=f"cable {i + 1} setpoint")
            ax.plot(st_t, st[:, j, i], color=colors[j][i], lw=0.9, ls=":", label=f"cable {i + 1} measured")
        own = j == 0 or not model.is_tendon  # the actuator length is the section length
        lo = sec.actuator_min if sec.actuator_min is not None else (sec.length_min if own else None)
        hi = sec.actuator_max if sec.actuator_max is not None else (sec.length_max if own else None)
        label = "actuator travel limits" if sec.actuator_min is not None else "section length limits"
        for k, limit in enumerate((lo, hi)):
            if limit is not None:
                ax.axhline(limit, color="red", lw=0.8, ls="--", label=label if k == 0 else None)
        ax.set_ylabel(f"{sec.name} cables [m]")
        ax.set_title(f"section {j + 1} ({sec.name}): setpoints (solid) and measured lengths (dotted)")
    ax_err = fig.add_subplot(grid[n, 1], sharex=axes[0])
    axes.append(ax_err)
    for j in range(n):
        for i in range(N):
            ref = np.interp(st_t, sp_t, sp[:, j, i])
            ax_err.plot(
                st_t,
                1e3 * (st[:, j, i] - ref),
                color=colors[j][i],
                lw=0.9,
                label=f"{model.sections[j].name} cable {i + 1}",
            )
    ax_err.set_ylabel("measured - setpoint [mm]")
    ax_err.set_xlabel("t [s] (from the first setpoint)")
    ax_err.set_title("tracking error of the controller")
    plots.mark_goals(axes, arrivals, numbers)
    for ax in axes:
        ax.grid(True, lw=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="x-small")
    plots.save_figure(fig, path)
