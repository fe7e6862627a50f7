"""The service's roles without the transport: the streamer's ticks, splices and safety gate, and that a
publisher stalled by congestion never blocks state intake or planning (the sample is published outside
the streamer's lock). Driven tick by tick with an injected clock: no sleeps."""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
import pytest
import zenoh

import planner
from oracles import random_inside
from service.node import streamer as streamer_module
from service.node.plan_worker import PlanWorker
from service.node.state_intake import StateIntake
from service.node.streamer import SetpointStreamer
from service.protocol import messages


class Wire:
    """Collects published payloads; can be made to stall like a congested transport."""

    def __init__(self):
        self.sent = []
        self.release = threading.Event()
        self.release.set()
        self.entered = threading.Event()

    def __call__(self, payload: bytes) -> None:
        self.entered.set()
        assert self.release.wait(10.0), "the test never released the stalled publisher"
        self.sent.append(messages.decode(payload))


@pytest.fixture
def robot(robots):
    return robots["air-octor"]


def _trajectory(robot, rng, rate_hz=500.0, fraction=1.0):
    """A move between two random shapes inside every limit, or the given fraction of the way (a shorter move;
    ``plan_trajectory`` refuses one that would leave a limit)."""
    a, b = random_inside(robot, rng, 2)
    b = a + fraction * (b - a)
    return planner.plan_trajectory(robot, planner.Waypoints.from_section_lengths(robot, [a, b]), rate_hz=rate_hz)


@pytest.mark.slow
def test_ticks_publish_every_sample_in_order_then_idle(robot):
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0, session="s1")
    traj = _trajectory(robot, np.random.default_rng(1))
    assert streamer.tick() is False  # idle: nothing to publish
    assert streamer.install("t1", traj, None, controller="ctl")
    assert not streamer.install("t2", traj, None)  # executing: a start from rest is refused
    while streamer.tick():
        pass
    assert [m["seq"] for m in wire.sent] == list(range(traj.n_samples))
    assert [m["t"] for m in wire.sent] == traj.t.tolist()
    assert wire.sent[-1]["final"] and not any(m["final"] for m in wire.sent[:-1])
    assert {m["session"] for m in wire.sent} == {"s1"}
    assert {m["controller"] for m in wire.sent} == {"ctl"}  # every setpoint names the controller it is for
    np.testing.assert_array_equal([m["cable_lengths"] for m in wire.sent], traj.cable_lengths)
    snap = streamer.snapshot()
    assert snap == {
        "executing": False,
        "trajectory": None,
        "streaming_to": None,
        "seq": traj.n_samples,
        "published": traj.n_samples,
        "last_error": None,
    }
    np.testing.assert_array_equal(streamer.commanded().section_lengths, traj.section_lengths[-1])


@pytest.mark.slow
def test_a_splice_switches_at_its_sample_without_a_jump(robot):
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0)
    rng = np.random.default_rng(2)
    first = _trajectory(robot, rng)
    streamer.install("first", first, None)
    for _ in range(20):
        streamer.tick()
    index, state = streamer.splice_point(0.02)
    assert index == 20 + 10  # 20 ms ahead at 500 Hz
    np.testing.assert_array_equal(state.section_lengths, first.section_lengths[index])
    goal = random_inside(robot, rng, 1)
    second = planner.plan_trajectory(robot, planner.Waypoints.from_section_lengths(robot, goal), start=state)
    assert streamer.install("second", second, index)
    while streamer.tick():
        pass
    ids = [m["trajectory"] for m in wire.sent]
    assert ids == ["first"] * index + ["second"] * second.n_samples
    np.testing.assert_array_equal(wire.sent[index]["cable_lengths"], second.cable_lengths[0])
    np.testing.assert_allclose(wire.sent[index]["cable_lengths"], first.cable_lengths[index], atol=1e-12)
    # a splice point the stream has passed is refused
    streamer.install("third", first, None)
    for _ in range(5):
        streamer.tick()
    assert not streamer.install("late", second, 2)


@pytest.mark.slow
def test_replacements_chain_through_waiting_ones_and_never_repeat_or_jump(robot):
    """Replacements arriving faster than they take effect: the splice point follows the waiting one, a
    replacement spliced at the first sample of another takes over at once, and one that does not start in
    the spliced sample's state is refused."""
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0)
    rng = np.random.default_rng(4)
    first = _trajectory(robot, rng)
    streamer.install("first", first, None)
    for _ in range(10):
        streamer.tick()
    waypoints = planner.Waypoints.from_section_lengths

    def toward(state):
        return planner.plan_trajectory(robot, waypoints(robot, random_inside(robot, rng, 1)), start=state)

    index, state = streamer.splice_point(0.02)  # sample 20 of the first
    second = toward(state)
    assert streamer.install("second", second, index)
    at, state = streamer.splice_point(0.02)  # still sample 20 of the first: the second's sample 0
    assert at == 0 and np.allclose(state.section_lengths, second.section_lengths[0])
    third = toward(state)
    assert not streamer.install("wrong", third, 5)  # the third does not start at sample 5 of anything
    assert streamer.install("third", third, 0)
    at, state = streamer.splice_point(0.1)  # 50 samples on: in the third
    fourth = toward(state)
    assert streamer.install("fourth", fourth, at)
    while streamer.tick():
        pass
    ids = [m["trajectory"] for m in wire.sent]
    assert "second" not in ids  # replaced at its first sample before it was ever published
    assert ids == ["first"] * 20 + ["third"] * at + ["fourth"] * fourth.n_samples
    cables = np.array([m["cable_lengths"] for m in wire.sent])
    steps = np.abs(np.diff(cables, axis=0)).max(axis=(1, 2))
    limit = max(s.velocity_max for s in robot.sections) / 500.0
    assert steps.max() <= limit * (1 + 1e-9)  # no jump
    moving = [k for k in range(1, len(cables) - 1) if ids[k - 1] != ids[k]]  # at each switch the motion goes on
    assert all(steps[k - 1] > 0 for k in moving)


def test_the_gate_refuses_a_violating_sample_and_stops(robot):
    wire = Wire()
    changes = []
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0, on_change=lambda: changes.append(1))
    traj = _trajectory(robot, np.random.default_rng(3))
    cables = np.array(traj.cable_lengths)
    cables[7, 1, 0] = np.nan
    streamer.install("bad", dataclasses.replace(traj, cable_lengths=cables), None)
    while streamer.tick():
        pass
    assert len(wire.sent) == 7 and all(np.isfinite(m["cable_lengths"]).all() for m in wire.sent)
    snap = streamer.snapshot()
    assert not snap["executing"] and "refused" in snap["last_error"] and "non-finite" in snap["last_error"]
    assert changes  # the service is told (status update)


@pytest.mark.slow
def test_a_stalled_publisher_blocks_neither_state_intake_nor_planning(robot):
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0)
    intake = StateIntake(robot, state_timeout=5.0)
    worker = PlanWorker(planner.MotionPlanner(robot, jit=False), streamer, intake)
    streamer.install("t", _trajectory(robot, np.random.default_rng(4)), None)
    wire.release.clear()  # congestion: the next put blocks
    ticker = threading.Thread(target=streamer.tick)
    ticker.start()
    assert wire.entered.wait(5.0)
    intake.on_token("ctl", True)
    goal = planner.tip_position(robot, robot.straight_config) - [0.0, 0.0, 0.01]
    request = messages.encode({"id": "r", "kind": "reach", "goal": {"position": goal.tolist()}})
    t0 = time.perf_counter()
    for k in range(50):
        intake.on_payload(messages.state_message("ctl", 0.01 * k, robot.straight_cables))
    reply = worker.respond(request)  # plan-only, from the stream's splice point
    elapsed = time.perf_counter() - t0
    assert ticker.is_alive(), "the publisher was released too early for the test to mean anything"
    assert intake.counters()["state"] == 50
    assert reply["status"] == "solved", reply["message"]
    assert streamer.snapshot()["executing"]
    assert elapsed < 5.0
    wire.release.set()
    ticker.join(5.0)
    assert len(wire.sent) == 1


def test_run_keeps_the_rate_on_an_injected_clock_and_does_not_burst_after_a_stall(robot):
    now = [0.0]
    sleeps = []

    def sleep(dt):
        sleeps.append(dt)
        now[0] += dt

    wire = Wire()
    stop = threading.Event()
    streamer = SetpointStreamer(
        robot,
        lambda p: (wire(p), stop.set() if len(wire.sent) >= 60 else None),
        rate_hz=100.0,
        clock=lambda: now[0],
        sleep=sleep,
    )
    traj = _trajectory(robot, np.random.default_rng(5), rate_hz=100.0)
    assert traj.n_samples > 60
    streamer.install("t", traj, None)
    original = streamer.tick

    def stalling_tick():
        published = original()
        if len(wire.sent) == 30:
            now[0] += 1.0  # the machine stalls for 100 periods
        return published

    streamer.tick = stalling_tick
    streamer.run(stop)
    assert len(wire.sent) == 60
    assert sleeps[:28] == pytest.approx([0.01] * 28)
    # after the stall the loop resumes from the current time: no burst of back-to-back ticks
    after = sleeps[29:]
    assert len(after) >= 25 and after == pytest.approx([0.01] * len(after))


@pytest.mark.slow
def test_a_stream_from_rest_starts_at_once_not_at_the_next_tick_of_the_idle_schedule(robot):
    """At 2 Hz the idle loop ticks every 0.5 s; a trajectory installed just after an idle tick is published from
    the moment it is installed (not 0.5 s later, at the idle schedule's next tick), then at the rate."""
    wire = Wire()
    stop = threading.Event()
    streamer = SetpointStreamer(robot, wire, rate_hz=2.0)
    idle_tick = threading.Event()
    original = streamer.tick

    def tick():
        published = original()
        if not published:
            idle_tick.set()
        return published

    streamer.tick = tick
    thread = threading.Thread(target=streamer.run, args=(stop,), daemon=True)
    thread.start()
    try:
        traj = _trajectory(robot, np.random.default_rng(3), rate_hz=2.0)
        assert idle_tick.wait(5.0)
        installed = time.perf_counter()
        assert streamer.install("t", traj, None)
        assert wire.entered.wait(5.0)
        first = time.perf_counter() - installed
        deadline = time.monotonic() + 10.0
        while len(wire.sent) < 3:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        third = time.perf_counter() - installed
    finally:
        stop.set()
        thread.join(5.0)
    assert first < 0.25, first  # (the idle schedule's next tick was 0.5 s away)
    assert third >= 2 * 0.5 - 0.05, third  # then at the rate, not in a burst


def test_a_stop_voids_every_point_read_before_it_and_a_halt_silences_the_stream(robot):
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0)
    rng = np.random.default_rng(8)
    first = _trajectory(robot, rng)
    idle = streamer.point(0.02)
    assert idle.index is None and idle.state is None and idle.controller is None
    streamer.cancel("a stop request (s1)")
    assert streamer.cancelled(idle) == "a stop request (s1)"
    assert not streamer.install("late", first, idle, controller="ctl")  # planned before the stop: never executes
    assert streamer.install("first", first, streamer.point(0.02), controller="ctl")
    for _ in range(10):
        streamer.tick()
    point = streamer.point(0.02)
    assert point.index == 10 + 10 and point.controller == "ctl"
    (b,) = random_inside(robot, rng, 1)
    second = planner.plan_trajectory(
        robot, planner.Waypoints.from_section_lengths(robot, [b]), start=point.state, rate_hz=500.0
    )
    streamer.cancel("the loss of controller ctl")
    assert not streamer.install("second", second, point)  # spliced from a point read before the stop: refused
    assert streamer.install("second", second, streamer.point(0.02))  # from a point read after it: taken
    streamer.halt("another owner keeps the prefix")
    sent = len(wire.sent)
    assert not streamer.tick() and len(wire.sent) == sent  # nothing is published after a halt ...
    assert not streamer.install("third", first, None, controller="ctl")  # ... nor installed
    assert streamer.cancelled(streamer.point(0.0)) == "another owner keeps the prefix"
    assert streamer.snapshot()["last_error"] == "another owner keeps the prefix"


def test_a_live_takeover_waits_for_a_tick_in_progress_and_starts_from_its_sample(robot, monkeypatch):
    """A tick kept off the core between taking its sample and publishing it (a loaded machine) does not make
    teleop's takeover fail: the takeover waits for it and goes on from the sample it published."""
    monkeypatch.setattr(streamer_module, "IN_FLIGHT_WAIT", 10.0)  # (the test's own pauses cannot outlast it)
    wire = Wire()
    streamer = SetpointStreamer(robot, wire, rate_hz=500.0)
    streamer.install("t", _trajectory(robot, np.random.default_rng(7)), None)
    for _ in range(20):
        streamer.tick()
    coords = planner.TrackingCoordinates.of(robot)
    tracker = planner.Tracker(coords, planner.MotionState.at_rest(robot.straight_lengths), rate_hz=500.0)
    target = planner.TrackTarget.from_section_lengths(coords, streamer.commanded().section_lengths)
    point = streamer.point(0.0)
    wire.release.clear()  # the 21st tick stalls in its put
    wire.entered.clear()
    ticker = threading.Thread(target=streamer.tick)
    ticker.start()
    assert wire.entered.wait(5.0)
    outcome = {}
    taker = threading.Thread(target=lambda: outcome.update(r=streamer.follow("live", tracker, target, point)))
    taker.start()
    taker.join(0.05)
    assert taker.is_alive(), "the takeover did not wait for the tick in progress"
    wire.release.set()
    ticker.join(5.0)
    taker.join(5.0)
    assert outcome["r"] == (True, "")
    published = planner.untangle(robot, np.array(wire.sent[-1]["cable_lengths"]))
    np.testing.assert_allclose(tracker.state().section_lengths, published, atol=1e-9)  # from the stalled tick's sample
    streamer.tick()
    assert wire.sent[-1]["trajectory"] == "live" and wire.sent[-1]["seq"] == 21


def test_a_put_that_fails_stops_the_stream_with_its_error_and_the_thread_streams_the_next_motion(robot):
    """A setpoint the transport refuses (zenoh raises) ends that stream with the error in the status; the
    streaming thread lives on and streams the next motion, its seq continuing from the last one sent."""
    sent, failing = [], {"at": 5}

    def publish(payload):
        if len(sent) == failing["at"]:
            failing["at"] = None
            raise zenoh.ZError("the session is closed")
        sent.append(messages.decode(payload))

    streamer = SetpointStreamer(robot, publish, rate_hz=500.0)
    stop = threading.Event()
    thread = threading.Thread(target=streamer.run, args=(stop,), daemon=True)
    thread.start()
    try:
        streamer.install("t", _trajectory(robot, np.random.default_rng(9)), None)
        deadline = time.monotonic() + 10.0
        while streamer.snapshot()["executing"] or not streamer.snapshot()["last_error"]:
            assert time.monotonic() < deadline, "the failed put never stopped the stream"
            time.sleep(0.005)
        snapshot = streamer.snapshot()
        assert len(sent) == 5 and "setpoint 5 of trajectory t not sent: the session is closed" in snapshot["last_error"]
        assert snapshot["seq"] == 5  # the failed sample was not counted as published
        assert thread.is_alive()
        second = _trajectory(robot, np.random.default_rng(10), fraction=0.1)
        assert streamer.install("u", second, streamer.point(0.0))
        while len(sent) < 5 + second.n_samples:
            assert time.monotonic() < deadline + 10.0, "the next motion never streamed"
            time.sleep(0.005)
        assert [m["seq"] for m in sent] == list(range(5 + second.n_samples)) and sent[-1]["final"]
    finally:
        stop.set()
        thread.join(5.0)
