"""Operator modes: the joystick mapping against the paper's printed formulas, and teleop over zenoh.

The mapping is checked against the paper's eqs. (3), (5), (10), (11) and the corrected (14) written out
here in cm, and every shape against the independent limit oracle of ``tests/oracles.py``. The streamed
setpoints are judged by finite differences against the actuator limits (real sessions on 127.0.0.1).
"""

from __future__ import annotations

import itertools
import json
import math
import threading
import time

import numpy as np
import pytest
from streams import assert_in_order, consecutive_runs, has_last_setpoint, subscribe

import planner
from oracles import feasible_mask
from planner import Teleop, TeleopCommand
from planner.errors import InvalidInputError
from planner.teleop import KAPPA_RATE, MAX_STEP, PHI_RATE, TIP_SPEED
from service.cli.demo import free_port
from service.node.server import PlannerService
from service.protocol import messages
from service.protocol.client import PlannerClient
from service.protocol.transport import make_config, open_session
from service.sim.controller import ControllerSim

CM = 0.01
LMIN, LMAX, D = 25.0, 35.0, 1.0  # the paper's section, cm
PAPER = planner.load_robot("paper-section")


def _f(phi):
    """The paper's f(phi) of eq. (5)."""
    return np.array([-np.sin(phi), np.sin(np.pi / 3 + phi), -np.cos(np.pi / 6 + phi)])


def _kappa_eq11(phi):  # 1/cm
    f = _f(phi)
    return (LMAX - LMIN) / (D * (f.max() * LMIN - f.min() * LMAX))


def _s_range_eq14(kappa_cm, phi):  # cm, the corrected inequality
    f = _f(phi)
    return LMIN / (1 + kappa_cm * D * f.min()), LMAX / (1 + kappa_cm * D * f.max())


# ---------------------------------------------------------------------------
# the mapping
# ---------------------------------------------------------------------------


def test_position_mode_is_eq_11_times_the_deflection_and_s_is_clamped_to_eq_14():
    teleop = Teleop(PAPER)
    rng = np.random.default_rng(5)
    for _ in range(200):
        r, phi = math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        x, y = r * math.cos(phi), r * math.sin(phi)
        s_wanted = rng.uniform(0.2, 0.4)
        shape, limited = teleop.shape(TeleopCommand("position", 0, x, y, s=s_wanted), PAPER.straight_config)
        s, kappa, phi_out = shape[0]
        assert kappa * CM == pytest.approx(r * _kappa_eq11(phi), rel=2e-9)  # (kept 1e-9 inside)
        assert math.remainder(phi_out - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        lo, hi = _s_range_eq14(kappa * CM, phi)
        assert s / CM == pytest.approx(min(max(s_wanted / CM, lo), hi), rel=1e-6, abs=1e-6)
        assert not limited and feasible_mask(PAPER.model, shape[None])[0]
        uniform, _ = teleop.shape(TeleopCommand("position", 0, x, y, scale="uniform"), PAPER.straight_config)
        kappa_3 = 0.2353 / CM  # eq. (3) as printed
        assert uniform[0, 1] == pytest.approx(min(r * kappa_3, _kappa_eq11(phi) / CM), rel=2e-4)


def test_grasp_mode_snaps_to_30_150_270_deg_with_the_length_of_eq_10():
    teleop = Teleop(PAPER)
    assert sorted(np.round(np.degrees(teleop.grasp_directions[0])) % 360) == [30, 150, 270]
    for stick_deg, snapped in ((10, 30), (80, 30), (100, 150), (200, 150), (220, 270), (-20, 30)):
        a = math.radians(stick_deg)
        shape, _ = teleop.shape(TeleopCommand("grasp", 0, 0.9 * math.cos(a), 0.9 * math.sin(a)), PAPER.straight_config)
        s, kappa, phi = shape[0]
        assert round(math.degrees(phi)) % 360 == snapped
        f = _f(phi)
        assert s / CM == pytest.approx((f.max() * LMIN - f.min() * LMAX) / (f.max() - f.min()), rel=1e-6)  # eq. 10
        assert kappa * CM == pytest.approx(0.9 * _kappa_eq11(phi), rel=2e-9)
    shape, _ = teleop.shape(TeleopCommand("grasp", 0, math.cos(math.radians(30)), 0.5), PAPER.straight_config)
    assert shape[0, 0] / CM == pytest.approx(28.3, abs=0.05) and shape[0, 1] * CM == pytest.approx(0.2353, abs=1e-4)


def test_velocity_mode_integrates_the_rates_and_clamps_at_eq_11():
    teleop = Teleop(PAPER)
    shape = np.array(PAPER.straight_config)
    shape[0, 2] = 0.3
    kappas = []
    for _ in range(40):
        shape, _ = teleop.shape(TeleopCommand("velocity", 0, 0.95, 0.2), shape, dt=0.05)
        kappas.append(shape[0, 1])
    phi = 0.3 + 40 * 0.2 * PHI_RATE * 0.05
    assert shape[0, 2] == pytest.approx(math.remainder(phi, 2 * math.pi), abs=1e-9)
    assert kappas[0] * CM == pytest.approx(
        KAPPA_RATE * 0.95 * 0.05 * _kappa_eq11(0.3 + 0.2 * PHI_RATE * 0.05), rel=2e-9
    )
    assert shape[0, 1] * CM == pytest.approx(_kappa_eq11(shape[0, 2]), rel=1e-8)  # clamped at full bend
    back, _ = teleop.shape(TeleopCommand("velocity", 0, -1.0, 0.0), shape, dt=5.0)  # a late command: one step
    assert back[0, 1] == pytest.approx(shape[0, 1] - KAPPA_RATE * MAX_STEP * _kappa_eq11(shape[0, 2]) / CM, rel=1e-8)


def test_crossing_the_centre_gives_no_length_step():
    """The stick swept through the centre: s changes smoothly here, where following eq. (10) jumps."""
    teleop = Teleop(PAPER)
    shape = np.array(PAPER.straight_config)
    ours, papers = [], []
    for x in np.linspace(-0.999, 0.999, 401):
        shape, _ = teleop.shape(TeleopCommand("position", 0, float(x), 1e-3), shape)
        ours.append(shape[0, 0])
        papers.append(planner.s_at_kappa_max(PAPER.sections[0], math.atan2(1e-3, x)))
    assert np.max(np.abs(np.diff(ours))) < 2e-3  # m per 0.5 % of stick travel
    assert np.max(np.abs(np.diff(papers))) > 0.02  # eq. (10)'s step across the centre, as the paper reports


@pytest.mark.slow
@pytest.mark.parametrize("name", planner.available_models())
def test_every_commanded_shape_keeps_every_limit_of_the_robot(name):
    robot = planner.load_robot(name)
    teleop = Teleop(robot)
    rng = np.random.default_rng(len(name))
    shape = np.array(robot.straight_config)
    for _ in range(150):
        r, a = math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        mode = ("position", "velocity", "grasp")[rng.integers(3)]
        s = float(rng.uniform(0.0, 1.5)) if mode == "position" and rng.random() < 0.5 else None
        command = TeleopCommand(mode, int(rng.integers(robot.n_sections)), r * math.cos(a), r * math.sin(a), s=s)
        shape, _ = teleop.shape(command, shape, dt=float(rng.uniform(0, 0.2)))
        assert feasible_mask(robot.model, shape[None])[0], (mode, shape)


def test_bad_commands_are_refused_with_the_field_named():
    for kwargs, match in (
        ({"mode": "joystick"}, "mode"),
        ({"x": 0.9, "y": 0.9}, "unit disc"),
        ({"x": float("nan")}, "x"),
        ({"section": -1}, "section"),
        ({"mode": "grasp", "s": 0.3}, "only position mode"),
        ({"scale": "log"}, "scale"),
    ):
        args = {"mode": "position", "section": 0, "x": 0.1, "y": 0.1, **kwargs}
        with pytest.raises(InvalidInputError, match=match):
            TeleopCommand(**args)
    with pytest.raises(InvalidInputError, match=r"sections 0\.\.1"):
        Teleop(planner.load_robot("air-octor")).shape(TeleopCommand("position", 2, 0.1, 0.1), np.zeros((2, 3)))
    for payload, match in (
        (b'{"mode": "position", "section": 0, "x": 0, "y": 0}', "1..2"),
        (b'{"mode": "position", "section": 1, "x": 0}', "teleop.y: missing"),
        (b'{"mode": "position", "section": 1, "x": 0, "y": 0, "z": 1}', "only tip mode"),
        (b'{"mode": "position", "section": 1, "x": 0, "y": 0, "w": 1}', "unknown field"),
        (b'{"mode": "tip", "section": 1, "x": 0, "y": 0, "z": 0}', "give no section"),
        (b'{"mode": "tip", "x": 0, "y": 0}', "teleop.z: missing"),
        (b'{"mode": "tip", "x": 0.8, "y": 0, "z": 0.8}', "unit ball"),
        (b'{"mode": 3, "section": 1, "x": 0, "y": 0}', "mode"),
        (b'{"mode": "position", "section": 1, "x": "1", "y": 0}', "teleop.x"),
    ):
        with pytest.raises(InvalidInputError, match=match):
            messages.parse_teleop(payload, 2)
    assert messages.parse_teleop(b'{"mode": "grasp", "section": 2, "x": 0.5, "y": 0}', 2).section == 1
    tip = messages.parse_teleop(b'{"mode": "tip", "x": 0.5, "y": 0, "z": -0.5}', 2)
    assert (tip.section, tip.x, tip.y, tip.z) == (None, 0.5, 0.0, -0.5)
    with pytest.raises(InvalidInputError, match="needs a reach planner"):
        Teleop(planner.load_robot("air-octor")).shape(tip, np.zeros((2, 3)))


def test_a_deflection_a_hair_outside_is_clipped_onto_the_edge_and_farther_is_refused_with_its_value():
    for mode, section, x, y, z in (("position", 0, 1.0000005, 0.0, None), ("tip", None, 0.6, 0.8, 9e-7)):
        command = TeleopCommand(mode, section, x, y, z=z)
        size = math.hypot(command.x, command.y, command.z or 0.0)
        assert size <= 1.0 + 1e-15 and size == pytest.approx(1.0, abs=1e-15)
        assert command.x / command.y == pytest.approx(x / y) if y else command.y == 0.0
    on_edge = TeleopCommand("velocity", 1, math.cos(0.3), math.sin(0.3))
    assert (on_edge.x, on_edge.y) == (math.cos(0.3), math.sin(0.3))  # inside (to rounding): untouched
    for mode, section, x, y, z, where, size in (
        ("position", 0, 1.00006, 0.0, None, "disc", "1.00006"),
        ("grasp", 1, 0.6, 0.8000021, None, "disc", repr(math.hypot(0.6, 0.8000021))),
        ("tip", None, 0.0, 0.0, -1.0000011, "ball", "1.0000011"),
    ):
        with pytest.raises(InvalidInputError) as info:
            TeleopCommand(mode, section, x, y, z=z)
        message = str(info.value)
        assert message.startswith(f"deflection: must lie in the unit {where}")
        assert message.endswith(f"|deflection| = {size}"), message
    with pytest.raises(InvalidInputError, match="unit disc"):
        messages.parse_teleop(b'{"mode": "position", "section": 1, "x": 1.00006, "y": 0}', 2)
    assert messages.parse_teleop(b'{"mode": "position", "section": 1, "x": 1.0000001, "y": 0}', 2).x == 1.0


@pytest.mark.slow
def test_tip_mode_moves_the_tip_by_the_commanded_velocity_times_dt(reach_planners):
    """Tip mode: the new shape's tip is the old tip plus TIP_SPEED (x, y, z) dt (closed form), within limits."""
    robot = planner.load_robot("tendon-3s")
    teleop = Teleop(robot, reach=reach_planners["tendon-3s"])
    rng = np.random.default_rng(12)
    current = robot.straight_config.copy()
    for _ in range(50):
        direction = rng.normal(size=3)
        x, y, z = 0.9 * direction / np.linalg.norm(direction)
        dt = float(rng.uniform(0.005, 0.02))
        before = planner.tip_position(robot, current)
        shape, limited = teleop.shape(TeleopCommand("tip", None, x, y, z=z), current, dt)
        assert feasible_mask(robot.model, shape[None])[0]
        if not limited:
            moved = planner.tip_position(robot, shape) - before
            np.testing.assert_allclose(moved, TIP_SPEED * dt * np.array([x, y, z]), atol=1e-6)
        current = shape
    # a long push outwards ends at the edge of the workspace, inside the limits, and says so
    for _ in range(100):
        current, limited = teleop.shape(TeleopCommand("tip", None, 0.0, 0.0, z=1.0), current, MAX_STEP)
    assert limited
    assert feasible_mask(robot.model, current[None])[0]
    with pytest.raises(InvalidInputError, match="give no section"):
        TeleopCommand("tip", 0, 0.1, 0.1, z=0.0)
    with pytest.raises(InvalidInputError, match="tip mode needs the vertical"):
        TeleopCommand("tip", None, 0.1, 0.1)
    with pytest.raises(InvalidInputError, match="another robot"):
        Teleop(planner.load_robot("octarm"), reach=reach_planners["tendon-3s"])


@pytest.mark.parametrize("worker", ["keeping up", "falling behind"])
def test_the_follower_moves_a_rate_target_by_the_commands_integrated_over_the_times_they_were_held(
    reach_planners, worker
):
    """Tip mode, commands arriving at irregular times: the target's tip moves by TIP_SPEED x sum(deflection x time
    held), each command held from its arrival until the next one's, whatever the updates' times -- a worker that
    takes every command up to 4 ms after it arrives and at random times between, or one that falls behind by up to
    0.25 s (more than MAX_STEP) and sees only the newest command and those that came before it since its last
    update; the release (a zero command) stops the target there."""
    from planner import MotionPlanner, TeleopFollower, TrackingCoordinates

    robot = planner.load_robot(MODEL)
    motion = MotionPlanner(robot, reach=reach_planners[MODEL])
    follower = TeleopFollower(motion, TrackingCoordinates.of(robot, motion.limits))
    rng = np.random.default_rng(23)
    env = planner.Environment.none()
    start = robot.straight_config.copy()
    start[0, 0] = start[1, 0] = 0.5 * (robot.sections[0].length_min + robot.sections[0].length_max)
    arrivals = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.04, size=30))])  # s
    deflections = [np.array([0.6, 0.3 * math.sin(k), 0.0]) for k in range(len(arrivals) - 1)] + [np.zeros(3)]
    if worker == "keeping up":
        late = arrivals + rng.uniform(0.0, 0.004, size=len(arrivals))
        updates = np.concatenate([late, rng.uniform(0.0, arrivals[-1] + 0.05, size=40)])
    else:
        updates = np.concatenate([arrivals[:1] + 0.001, np.cumsum(rng.uniform(0.01, 0.25, size=10)), arrivals[-1:]])
    follower.engage(start, 0.0)
    before = planner.tip_position(robot, start)
    taken = 0  # commands the updates have seen
    for now in np.sort(updates):
        new = int(np.searchsorted(arrivals, now, side="right"))  # arrived by now
        if new == 0:
            continue
        commands = [(arrivals[k], TeleopCommand("tip", None, *deflections[k][:2], z=0.0)) for k in range(taken, new)]
        taken = max(taken, new)
        if commands:
            received_at, command = commands[-1]
            between = commands[:-1]
        else:
            received_at, command, between = (
                arrivals[new - 1],
                TeleopCommand("tip", None, *deflections[new - 1][:2], z=0.0),
                [],
            )
        target = follower.update(command, received_at, now, env, between)
        assert target.refused is None and target.limited_by is None
    holds = np.minimum(np.diff(arrivals), MAX_STEP)
    expected = TIP_SPEED * sum(d * h for d, h in zip(deflections[:-1], holds))
    np.testing.assert_allclose(follower.tip() - before, expected, atol=2e-5)  # (the tip solves' tolerance)
    assert not target.target.moving  # released: at rest where the commands took it


# ---------------------------------------------------------------------------
# over zenoh
# ---------------------------------------------------------------------------

MODEL = "air-octor"
RATE = 500.0


class Setpoints:
    def __init__(self):
        self.lock = threading.Lock()
        self.items = []

    def __call__(self, sample):
        message = messages.decode(sample.payload.to_bytes())
        message["_received"] = time.monotonic()
        with self.lock:
            self.items.append(message)

    def since(self, n):
        with self.lock:
            return list(self.items[n:])

    def __len__(self):
        with self.lock:
            return len(self.items)


@pytest.fixture(scope="module")
def rig():
    model = planner.load_model(MODEL)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions = [open_session(make_config(listen=[endpoint]))] + [
        open_session(make_config(connect=[endpoint])) for _ in range(2)
    ]
    service = PlannerService(model, sessions[0], rate_hz=RATE, status_period=0.2, deadman=0.3).start()
    sim = ControllerSim(model, sessions[1], prefix=service.prefix).start()
    setpoints = Setpoints()
    sub = subscribe(sessions[2], f"{service.prefix}/setpoints", setpoints)
    pub = sessions[2].declare_publisher(f"{service.prefix}/teleop")
    client = PlannerClient(sessions[2], service.prefix, timeout=20.0)
    client.wait_for_controller()
    yield {
        "model": model,
        "service": service,
        "pub": pub,
        "client": client,
        "setpoints": setpoints,
        "endpoint": endpoint,
    }
    sub.undeclare()
    sim.close()
    service.close()
    for s in sessions:
        s.close()


def _send(pub, mode, section, x, y, **extra):
    pub.put(json.dumps({"mode": mode, "section": section, "x": x, "y": y, **extra}).encode())


def _stick(pub, mode, section, x, y, seconds):
    """Hold the stick at (x, y) for ``seconds``, sending at 50 Hz as a joystick does (the dead-man is 0.3 s)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        _send(pub, mode, section, x, y)
        time.sleep(0.02)


def _tracker(client):
    tracking = client.status()["teleop"]["tracking"]
    return None if tracking is None else tracking["status"]


def _stick_until_there(pub, client, mode, section, x, y, timeout=20.0):
    """Hold the stick at (x, y) until the trunk has arrived at the shape it commands (the tracker says so)."""
    _stick(pub, mode, section, x, y, 0.1)
    deadline = time.monotonic() + timeout
    while _tracker(client) != "arrived":
        assert time.monotonic() < deadline, f"the trunk never arrived: {client.status()['teleop']}"
        _stick(pub, mode, section, x, y, 0.1)


def _idle(rig, timeout=20.0):
    """Until the stream is at rest and the test's subscriber has the last setpoint published (the status says
    idle as soon as the final setpoint is put; on a starved machine its delivery may come later)."""
    client, setpoints = rig["client"], rig["setpoints"]
    deadline = time.monotonic() + timeout
    while True:
        status = client.status()
        if status["state"] == "idle":
            last = setpoints.since(len(setpoints) - 1)
            if has_last_setpoint(status, last[0]["seq"] if last else None):
                return
        assert time.monotonic() < deadline, "the stream never came to rest (or its last setpoint never arrived)"
        time.sleep(0.02)


def _assert_smooth_and_inside(model, items):
    """Setpoints in order, inside every limit, and within the velocity, acceleration and jerk limits
    (finite differences at the stream's rate, over every run of consecutive seq: the stream is published
    with congestion control "drop", so a starved machine may lose a few, which the seq shows)."""
    robot = planner.Robot(model)
    seq = np.array([m["seq"] for m in items])
    assert_in_order(seq)
    cables = np.array([m["cable_lengths"] for m in items])
    assert np.all(np.isfinite(cables))
    assert not planner.limit_violations(robot, cables)  # every setpoint, in one batch
    dt = 1.0 / RATE
    sec = model.sections[0]
    for run in consecutive_runs(seq):
        part = cables[run]
        v = np.diff(part, axis=0) / dt
        a = np.diff(v, axis=0) / dt
        j = np.diff(a, axis=0) / dt
        if len(v):
            worst = int(np.argmax(np.abs(v).max(axis=(1, 2))))
            context = [(m["trajectory"], m["seq"], m["t"]) for m in items[run[0] + max(0, worst - 2) :][:5]]
            assert np.abs(v).max() <= sec.velocity_max * (1 + 1e-6), context
        # (third differences of a sampled jerk-limited profile overshoot its jerk by a fraction of a percent
        # where a splice starts a new profile between the old one's switching times)
        if len(a):
            assert np.abs(a).max() <= sec.acceleration_max * (1 + 1e-3)
        if len(j):
            worst = int(np.argmax(np.abs(j).max(axis=(1, 2))))
            context = [(m["trajectory"], m["seq"], m["t"]) for m in items[run[0] + worst : run[0] + worst + 4]]
            assert np.abs(j).max() <= sec.jerk_max * 1.01, context


@pytest.mark.timing
@pytest.mark.integration
def test_adversarial_command_streams_give_smooth_setpoints_inside_the_limits(rig):
    pub, setpoints = rig["pub"], rig["setpoints"]
    _idle(rig)
    start = len(setpoints)
    rng = np.random.default_rng(9)
    for k in range(300):  # each kind of command 100 times, a command every 5 ms and more
        if k < 100:  # full-deflection jumps between opposite edges
            a = 0.0 if (k // 5) % 2 else math.pi
            _send(pub, "position", 2, math.cos(a), math.sin(a))
        elif k < 200:  # through the centre
            _send(pub, "position", 1, 0.999 * float(np.cos(k / 20.0)), 1e-3)
        else:  # random modes, sections and values
            r, a = math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
            mode = ("position", "velocity", "grasp")[rng.integers(3)]
            _send(pub, mode, int(rng.integers(1, 3)), r * math.cos(a), r * math.sin(a))
        time.sleep(0.005)
    client = rig["client"]  # both sections straight (clear of the mount on the way) ...
    _stick_until_there(pub, client, "position", 2, 0.0, 0.0)
    _stick_until_there(pub, client, "position", 1, 0.0, 0.0)
    for _ in range(1000):  # ... then a 1 kHz-and-more burst: only the newest command matters
        _send(pub, "position", 2, 0.0, -0.3)
    _stick_until_there(pub, client, "position", 2, 0.0, -0.3)  # held until there (let go, the dead-man brakes)
    _idle(rig)
    items = setpoints.since(start)
    assert len(items) > 500 and {m["trajectory"].split("-")[0] for m in items} == {"teleop"}
    _assert_smooth_and_inside(rig["model"], items)
    counters = rig["client"].status()["counters"]
    assert counters["teleop"] >= 1000 and counters["bad_teleop"] == 0
    # the burst's last command was followed: the distal section bent towards -y (clear of the mount plane)
    final = planner.untangle(rig["model"], np.array(items[-1]["cable_lengths"]))
    shape = planner.configs_from_section_lengths(rig["model"], final)
    assert rig["client"].status()["teleop"]["last_refusal"] is None
    assert shape[0, 1] == pytest.approx(0.0, abs=1e-6) and shape[1, 2] == pytest.approx(-math.pi / 2, abs=0.02)


@pytest.mark.timing
@pytest.mark.integration
def test_the_dead_man_brakes_a_moving_trunk_and_it_holds(rig):
    pub, setpoints, client = rig["pub"], rig["setpoints"], rig["client"]
    _idle(rig)
    _idle(rig)
    holds = client.status()["counters"]["teleop_holds"]
    start = len(setpoints)
    for _ in range(40):  # velocity mode: the trunk keeps moving while the stick is held
        _send(pub, "velocity", 2, 0.6, 0.3)
        time.sleep(0.02)
    stopped_sending = time.monotonic()
    _idle(rig)
    assert time.monotonic() - stopped_sending < 0.3 + 2.0  # the dead-man plus the braking
    assert client.status()["counters"]["teleop_holds"] == holds + 1
    items = setpoints.since(start)
    assert items[-1]["trajectory"].startswith("teleop-") and items[-1]["final"]  # the live stream braked and ended
    assert {m["trajectory"] for m in items} == {items[-1]["trajectory"]}  # one stream from the first command on
    _assert_smooth_and_inside(rig["model"], items)
    time.sleep(0.3)
    assert len(setpoints) == start + len(items)  # holding: nothing more is streamed


@pytest.mark.timing
@pytest.mark.integration
def test_goals_and_teleop_preempt_each_other_smoothly(rig):
    pub, setpoints, client, model = rig["pub"], rig["setpoints"], rig["client"], rig["model"]
    _idle(rig)
    start = len(setpoints)
    _stick(pub, "position", 2, 0.5, 0.0, 0.2)
    reply = client.reach([0.3, 0.2, 0.6], execute=True)
    assert reply["status"] == "solved" and reply["trajectory"] is not None
    deadline = time.monotonic() + 5.0  # the goal takes the stream at its splice point, a few plan times ahead
    while setpoints.since(len(setpoints) - 1)[0]["trajectory"] != reply["id"]:
        assert time.monotonic() < deadline, "the goal never took the stream"
        time.sleep(0.01)
    _stick(pub, "position", 2, 0.0, 0.3, 0.3)  # teleop takes it back
    _idle(rig)
    items = setpoints.since(start)
    owners = [m["trajectory"] for m in items]
    runs = [owner for owner, _ in itertools.groupby(owners)]  # who streamed, in turn
    assert client.status()["teleop"]["last_refusal"] is None
    # a teleop stream, the goal (for as little as one tick: the takeover waits for no more), another teleop
    assert len(runs) == 3 and runs[1] == reply["id"], runs
    assert runs[0].startswith("teleop-") and runs[2].startswith("teleop-") and runs[0] != runs[2], runs
    _assert_smooth_and_inside(model, items)


@pytest.mark.timing
@pytest.mark.integration
def test_bad_teleop_messages_are_counted_and_the_stream_survives(rig):
    pub, client = rig["pub"], rig["client"]
    before = client.status()["counters"]["bad_teleop"]
    for payload in (
        b"nope",
        b'{"mode": "position"}',
        b'{"mode": "position", "section": 9, "x": 0, "y": 0}',
        b'{"mode": "position", "section": 1, "x": 1, "y": 1}',
    ):
        pub.put(payload)
    deadline = time.monotonic() + 5
    while client.status()["counters"]["bad_teleop"] < before + 4:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert client.status()["state"] in ("idle", "executing")


@pytest.mark.timing
@pytest.mark.integration
def test_tip_mode_over_zenoh_moves_the_tip_and_streams_inside_the_limits(rig):
    """Tip commands at 50 Hz for 1.5 s: the tip rises by about what was commanded, and every setpoint is
    smooth and inside the limits."""
    pub, setpoints, client, model = rig["pub"], rig["setpoints"], rig["client"], rig["model"]
    _idle(rig)
    before_items = setpoints.since(len(setpoints) - 1)
    before = planner.tip_position(
        model,
        planner.configs_from_section_lengths(
            model, planner.untangle(model, np.array(before_items[-1]["cable_lengths"]))
        ),
    )
    start = len(setpoints)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        pub.put(json.dumps({"mode": "tip", "x": 0.0, "y": 0.0, "z": -0.5}).encode())
        time.sleep(0.02)
    _idle(rig)
    items = setpoints.since(start)
    assert items, "no setpoints streamed for tip commands"
    _assert_smooth_and_inside(model, items)
    last = np.array(items[-1]["cable_lengths"])
    after = planner.tip_position(model, planner.configs_from_section_lengths(model, planner.untangle(model, last)))
    drop = before[2] - after[2]
    assert 0.5 * 0.5 * TIP_SPEED * 1.5 <= drop <= 1.5 * 0.5 * TIP_SPEED * 1.5 + 0.01, drop
    assert client.status()["teleop"]["mode"] == "tip"


@pytest.mark.timing
@pytest.mark.integration
def test_the_teleop_command_sends_a_script(rig, tmp_path):
    from service.cli.main import main

    _idle(rig)
    script = tmp_path / "stick.txt"
    script.write_text("# t x y\n0.0 0.0 0.0\n0.1 0.5 0.0\n0.2 0.9 0.1\n0.3 0.9, 0.2\n")
    before = rig["client"].status()["counters"]["teleop"]
    code = main(
        [
            "teleop",
            "position",
            "--section",
            "2",
            "--script",
            str(script),
            "--model",
            MODEL,
            "--connect",
            rig["endpoint"],
        ]
    )
    assert code == 0
    deadline = time.monotonic() + 5
    while rig["client"].status()["counters"]["teleop"] < before + 4:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    bad = tmp_path / "bad.txt"
    bad.write_text("0.0 0.9 0.9\n")
    assert main(["teleop", "position", "--section", "2", "--script", str(bad), "--connect", rig["endpoint"]]) == 2


# ---------------------------------------------------------------------------
# per-tick tracking: the commanded motion is delivered
# ---------------------------------------------------------------------------


def _straighten(rig):
    """Both sections straight (inside every box, clear of the mount), and the stream at rest."""
    pub, client = rig["pub"], rig["client"]
    _idle(rig)
    for section in (2, 1):
        _stick_until_there(pub, client, "position", section, 0.0, 0.0)
    _idle(rig)


def _last_shape(rig):
    """The shape of the last setpoint streamed (the rest pose before any)."""
    model, items = rig["model"], rig["setpoints"].since(len(rig["setpoints"]) - 1)
    if not items:
        return planner.Robot(model).straight_config
    return planner.configs_from_section_lengths(model, planner.untangle(model, np.array(items[-1]["cable_lengths"])))


def _tips(model, messages):
    """The tip positions (M, 3) of setpoint messages."""
    cables = np.array([m["cable_lengths"] for m in messages])
    return planner.tip_position(model, planner.configs_from_section_lengths(model, planner.untangle(model, cables)))


def _tip_commands(pub, velocity_at, seconds, rate=50.0):
    """Tip commands at ``rate`` Hz for ``seconds`` (``velocity_at(t)`` gives the deflection), then the stick
    let go; the send times of the first command and of the release."""
    t0 = time.monotonic()
    while (t := time.monotonic() - t0) < seconds:
        x, y, z = velocity_at(t)
        pub.put(json.dumps({"mode": "tip", "x": x, "y": y, "z": z}).encode())
        time.sleep(1.0 / rate)
    released = time.monotonic()
    for _ in range(5):
        pub.put(json.dumps({"mode": "tip", "x": 0.0, "y": 0.0, "z": 0.0}).encode())
        time.sleep(1.0 / rate)
    return t0, released


def _busy_core():
    """Another process keeping one core busy (killed by the caller)."""
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


@pytest.fixture(params=["quiet", "one core busy"])
def load(request):
    hog = _busy_core() if request.param != "quiet" else None
    yield request.param
    if hog is not None:
        hog.kill()
        hog.wait()


@pytest.mark.timing
@pytest.mark.integration
@pytest.mark.slow
def test_a_tip_circle_at_half_deflection_covers_the_commanded_path_without_drift(rig, load):
    """The tip round a horizontal circle at half deflection for 3 s: the tip's path is TIP_SPEED / 2 x 3 s within
    5 %, z stays within 1 mm, the trunk never stops while the stick is held, and every setpoint is smooth and
    inside the limits."""
    pub, setpoints, model = rig["pub"], rig["setpoints"], rig["model"]
    _straighten(rig)
    start = len(setpoints)
    seconds = 3.0
    first, released = _tip_commands(
        pub,
        lambda t: (0.5 * math.cos(2 * math.pi * t / seconds), 0.5 * math.sin(2 * math.pi * t / seconds), 0.0),
        seconds,
    )
    _idle(rig)
    items = setpoints.since(start)
    _assert_smooth_and_inside(model, items)
    assert len({m["trajectory"] for m in items}) == 1 and items[-1]["final"]  # one live stream, braked at the end
    tips = _tips(model, items)
    path = float(np.linalg.norm(np.diff(tips, axis=0), axis=1).sum())
    commanded = 0.5 * TIP_SPEED * (released - first)
    assert abs(path / commanded - 1.0) <= 0.05, (path, commanded)
    assert np.abs(tips[:, 2] - tips[0, 2]).max() < 1e-3
    # never stopping while the stick is held: from 0.3 s after the first command to the release, every 25
    # setpoints move the tip (at the commanded speed, 25 ticks of it are 2.5 mm)
    received = np.array([m["_received"] for m in items])
    inside = np.flatnonzero((received > first + 0.3) & (received < released))
    moved = np.linalg.norm(tips[inside[25:]] - tips[inside[:-25]], axis=1)
    assert moved.min() > 0.25 * 0.5 * TIP_SPEED * 25 / RATE, moved.min()


@pytest.mark.timing
@pytest.mark.integration
@pytest.mark.slow
def test_a_second_of_full_deflection_moves_the_tip_tip_speed_times_the_time_held(rig, load):
    """Full deflection along +y for 1 s: the tip moves TIP_SPEED x the time the stick was held within 2 %, within
    2 deg of the stick, and stops when the stick is let go (the live stream brakes and ends)."""
    pub, setpoints, model = rig["pub"], rig["setpoints"], rig["model"]
    _straighten(rig)
    before = planner.tip_position(model, _last_shape(rig))
    start = len(setpoints)
    first, released = _tip_commands(pub, lambda t: (0.0, 1.0, 0.0), 1.0)
    _idle(rig)
    items = setpoints.since(start)
    moved = _tips(model, items[-1:])[0] - before
    distance = float(np.linalg.norm(moved))
    assert abs(distance / (TIP_SPEED * (released - first)) - 1.0) <= 0.02, (distance, released - first)
    assert abs(distance / TIP_SPEED - 1.0) <= 0.15
    assert math.degrees(math.acos(moved[1] / distance)) <= 2.0
    assert items[-1]["final"]
    _assert_smooth_and_inside(model, items)


@pytest.mark.timing
@pytest.mark.integration
def test_full_stick_in_position_mode_bends_as_far_as_eq_11_allows_and_phi_follows_the_stick(rig):
    """Position mode, full deflection at 60 deg on the distal section: at arrival its curvature is eq. (11)'s at
    that direction (or the status names the limit that reduced it) and phi is the stick's."""
    pub, client, model = rig["pub"], rig["client"], rig["model"]
    _idle(rig)
    angle = math.radians(60.0)
    _stick_until_there(pub, client, "position", 2, math.cos(angle), math.sin(angle))
    status = client.status()["teleop"]
    shape = _last_shape(rig)
    section = planner.Robot(model).sections[1]
    promised = float(planner.kappa_max_at(section, angle))
    assert shape[1, 2] == pytest.approx(angle, abs=1e-6)
    if status["tracking"]["limited_by"] is None:
        assert shape[1, 1] == pytest.approx(promised, rel=1e-6)
    else:
        assert "limit" in status["tracking"]["limited_by"] and shape[1, 1] < promised


@pytest.mark.timing
@pytest.mark.integration
def test_a_command_from_rest_reaches_the_wire_within_a_few_ticks(rig):
    """From rest, the first setpoint that answers a command arrives a few control ticks after it was sent (median
    of 8; the tracking itself answers on the next tick, the rest is mapping the command to a checked target)."""
    pub, setpoints = rig["pub"], rig["setpoints"]
    latencies = []
    for k in range(8):
        _idle(rig)
        n = len(setpoints)
        sent = time.perf_counter()
        _send(pub, "position", 2, 0.3, 0.05 * k)
        deadline = time.monotonic() + 5
        while len(setpoints) == n:
            assert time.monotonic() < deadline
            time.sleep(0.0002)
        latencies.append(time.perf_counter() - sent)
        _stick(pub, "position", 2, 0.3, 0.0, 0.05)
    assert float(np.median(latencies)) < 15 / RATE, latencies  # (3-4 ticks on a quiet two-core machine)
