"""A brake taken by the streaming thread at its next tick: no planning between a stop and its first braking
setpoint. Driven tick by tick (the brake request waits on its own thread until a tick takes it), checked
against finite differences of the published stream and the robot's limits, not against the tracker's own
bookkeeping."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import planner
from oracles import random_inside
from service.node.brake import Brake, BrakeStatus
from service.node.stream_state import Taken
from service.node.streamer import SetpointStreamer
from service.protocol import messages

RATE = 500.0


class Wire:
    def __init__(self):
        self.sent = []

    def __call__(self, payload: bytes) -> None:
        self.sent.append(messages.decode(payload))


def _tracker(robot, limits=None):
    coords = planner.TrackingCoordinates.of(robot, limits)
    return planner.Tracker(coords, planner.MotionState.at_rest(robot.straight_lengths), rate_hz=RATE)


def _brake_while_ticking(streamer, tracker, label="halt", timeout=5.0):
    """Ask for a brake on a thread and tick until a tick has taken it; the outcome."""
    result = {}

    def ask():
        result["taken"] = streamer.brake_next_tick(label, tracker, "a stop request", timeout)

    asker = threading.Thread(target=ask)
    asker.start()
    while asker.is_alive():
        streamer.tick()
        asker.join(0.001)
    return result["taken"]


def _check_stream(robot, sent, first, label="halt"):
    """The stream switches to ``label`` at sample ``first`` and ends there at rest, with no jump: finite
    differences across the junction and through the brake within every rate limit, every sample inside."""
    ids = [m["trajectory"] for m in sent]
    assert ids.index(label) == first and set(ids[first:]) == {label}
    assert not any(m["final"] for m in sent[:first]) and sent[-1]["final"]
    assert [m["seq"] for m in sent] == list(range(len(sent)))
    assert {m["controller"] for m in sent} == {"ctl"}  # the brake is addressed to the stream's controller
    cables = np.array([m["cable_lengths"] for m in sent])
    assert planner.limit_violations(robot, cables) == []
    dt = 1.0 / RATE
    vel = np.diff(cables, axis=0) / dt
    acc = np.diff(vel, axis=0) / dt
    jerk = np.diff(acc, axis=0) / dt
    assert np.all(np.abs(vel) <= robot.velocity_max * (1 + 1e-6))
    assert np.all(np.abs(acc) <= robot.acceleration_max * (1 + 1e-6))
    assert np.all(np.abs(jerk[:-1]) <= robot.jerk_max * (1 + 1e-6))  # (the last sample ends off the grid)
    assert np.abs(vel[-3:]).max() < 1e-3  # at rest at the end (jerk-limited: the last steps are tiny)


def _installed(robot, rng):
    """A streamer with a random move between two feasible shapes installed from rest (nothing published yet),
    its wire and the move."""
    a, b = random_inside(robot, rng, 2)
    traj = planner.plan_trajectory(robot, planner.Waypoints.from_section_lengths(robot, [a, b]), rate_hz=RATE)
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=RATE)
    assert streamer.install("move", traj, None, controller="ctl")
    return streamer, wire, traj


def _moving(robot, rng):
    """A streamer part-way through a random move between two feasible shapes, its wire and the move."""
    streamer, wire, traj = _installed(robot, rng)
    for _ in range(int(rng.integers(5, traj.n_samples - 5))):
        streamer.tick()
    return streamer, wire, traj


@pytest.mark.parametrize("name", ["air-octor", "tendon-3s", "octarm", "tendon-4c"])
def test_the_brake_starts_at_the_next_tick_without_a_jump_and_comes_to_rest_inside_every_limit(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(4):
        streamer, wire, traj = _moving(robot, rng)
        before = len(wire.sent)
        taken = _brake_while_ticking(streamer, _tracker(robot))
        assert taken.status == Taken.BRAKING and taken.stream == "halt", taken
        while streamer.tick():
            pass
        first = [m["trajectory"] for m in wire.sent].index("halt")
        assert first <= before + 1  # at most one sample of the move after the request was made
        _check_stream(robot, wire.sent, first)
        # the stream ends when the brake said it would, and the brake is close to the time-optimal stop from the
        # same state (Ruckig offline, planner.plan_stop): the tracker's brakes are proved inside, not optimal
        assert abs((len(wire.sent) - first) - taken.duration * RATE) <= 1.0
        optimal = planner.plan_stop(robot, traj.state_at_sample(first - 1), rate_hz=RATE).duration
        assert optimal - 1e-6 <= taken.duration <= 1.6 * optimal + 1.0 / RATE, (taken.duration, optimal)


def test_a_brake_no_tick_takes_in_time_is_planned_and_spliced_in_without_a_jump(robots, reach_planners):
    """When the streaming thread takes no brake within TAKE_WAIT (here nothing ticks until the brake returns),
    the brake is planned (planner.plan_stop) and spliced in ahead of the stream; the stream brakes there,
    continuous and inside, and ends where the planned brake ends. (The same fallback serves a state the
    tracker refuses.)"""
    robot = robots["tendon-4c"]
    motion = planner.MotionPlanner(robot, rate_hz=RATE, reach=reach_planners["tendon-4c"])
    streamer, wire, _ = _moving(robot, np.random.default_rng(11))
    outcome = Brake(motion, streamer)("halt", "a stop request")
    assert outcome.status == BrakeStatus.BRAKING and outcome.trajectory is not None, outcome
    assert outcome.ticks >= 2
    while streamer.tick():
        pass
    _check_stream(robot, wire.sent, [m["trajectory"] for m in wire.sent].index("halt"))
    np.testing.assert_allclose(wire.sent[-1]["cable_lengths"], outcome.trajectory.cable_lengths[-1])


def test_a_brake_before_the_first_sample_drops_the_motion_and_publishes_nothing(robots):
    robot = robots["air-octor"]
    idle = SetpointStreamer(robot, Wire(), rate_hz=RATE)
    assert idle.brake_next_tick("halt", _tracker(robot), "a stop", 5.0).status == Taken.AT_REST
    streamer, wire, _ = _installed(robot, np.random.default_rng(3))
    taken = _brake_while_ticking(streamer, _tracker(robot))
    assert (taken.status, taken.stream) == (Taken.AT_REST, "move")
    assert wire.sent == [] and not streamer.snapshot()["executing"]


def test_a_brake_the_tracker_cannot_keep_inside_is_refused_and_the_stream_runs_on(robots):
    robot = robots["air-octor"]
    streamer, wire, traj = _installed(robot, np.random.default_rng(4))
    for _ in range(traj.n_samples // 2):
        streamer.tick()
    slow = planner.MotionLimits(velocity=1e-4, acceleration=robot.acceleration_max, jerk=robot.jerk_max)
    taken = _brake_while_ticking(streamer, _tracker(robot, slow))
    assert taken.status == Taken.REFUSED and "faster" in taken.why, taken
    while streamer.tick():
        pass
    assert {m["trajectory"] for m in wire.sent} == {"move"} and wire.sent[-1]["final"]
    np.testing.assert_array_equal([m["cable_lengths"] for m in wire.sent], traj.cable_lengths)


def test_a_brake_no_tick_takes_is_withdrawn_and_the_next_tick_does_not_take_it(robots):
    robot = robots["air-octor"]
    streamer, wire, _ = _installed(robot, np.random.default_rng(5))
    streamer.tick()
    assert streamer.brake_next_tick("halt", _tracker(robot), "a stop", 0.01) is None  # nobody ticked
    streamer.tick()
    assert [m["trajectory"] for m in wire.sent] == ["move", "move"]
