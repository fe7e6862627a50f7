"""End-to-end tests of the zenoh service: real sessions on 127.0.0.1, real IPOPT, real Ruckig.

Multicast scouting is off and every session uses explicit loopback endpoints on
a free port, so the tests need no router and cannot reach another machine.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from streams import assert_in_order, consecutive_runs, has_last_setpoint, subscribe

import planner
from oracles import random_inside
from planner.kinematics import tip_position
from planner.safety import limit_violations
from planner.tangle import untangle
from service.cli.demo import demo_configs, free_port
from service.node.server import PlannerService
from service.protocol import messages
from service.protocol.client import PlannerClient
from service.protocol.transport import make_config, open_session
from service.sim.controller import ControllerSim

pytestmark = pytest.mark.integration

MODEL = "air-octor"


class Recorder:
    """Collects every message on one key."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items = []

    def __call__(self, sample):
        msg = messages.decode(sample.payload.to_bytes())
        with self.lock:
            self.items.append((time.perf_counter(), msg))

    def snapshot(self):
        with self.lock:
            return list(self.items)

    def clear(self):
        with self.lock:
            self.items.clear()


@pytest.fixture(scope="module")
def rig():
    model = planner.load_model(MODEL)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server_session = open_session(make_config(listen=[endpoint]))
    sim_session = open_session(make_config(connect=[endpoint]))
    client_session = open_session(make_config(connect=[endpoint]))
    service = PlannerService(model, server_session, rate_hz=500.0, status_period=0.2).start()
    sim = ControllerSim(model, sim_session).start()
    setpoints = Recorder()
    sub = subscribe(client_session, f"{service.prefix}/setpoints", setpoints)
    client = PlannerClient(client_session, service.prefix, timeout=10.0)
    client.wait_for_controller()
    yield {
        "model": model,
        "service": service,
        "sim": sim,
        "client": client,
        "setpoints": setpoints,
        "endpoint": endpoint,
        "client_session": client_session,
    }
    sub.undeclare()
    sim.close()
    service.close()
    for s in (client_session, sim_session, server_session):
        s.close()


def _wait_idle(client, timeout=30.0, setpoints=None):
    """Until the service is idle (and ``setpoints``, a :class:`Recorder`, has the last setpoint published: the
    status says idle as soon as the final setpoint is put, and on a starved machine it may arrive later)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        status = client.status()
        if status["state"] == "idle":
            got = [] if setpoints is None else setpoints.snapshot()
            if setpoints is None or has_last_setpoint(status, got[-1][1]["seq"] if got else None):
                return
        time.sleep(0.02)
    raise AssertionError("service did not become idle (or its last setpoint never arrived)")


def _goals(model):
    return [tip_position(model, c) for c in demo_configs(model)]


def test_request_reply_without_execution(rig):
    model, client = rig["model"], rig["client"]
    goal = _goals(model)[0]
    reply = client.reach(goal, request_id="plain")
    assert reply["id"] == "plain"
    assert reply["status"] == "solved", reply["message"]
    assert reply["solver"] == "fast"  # what answered: the compiled fast path reaches a demo goal
    assert reply["trajectory"] is None
    config = np.array(reply["config"])
    assert np.linalg.norm(tip_position(model, config) - goal) < 1e-4
    assert limit_violations(model, np.array(reply["cable_lengths"])) == []


@pytest.mark.timing
@pytest.mark.slow
def test_execute_streams_in_order_and_controller_reaches_goal(rig):
    model, client, sim, setpoints = rig["model"], rig["client"], rig["sim"], rig["setpoints"]
    _wait_idle(client)
    setpoints.clear()
    goal = _goals(model)[1]
    reply = client.reach(goal, execute=True, request_id="exec-1")
    assert reply["status"] == "solved", reply["message"]
    traj = reply["trajectory"]
    assert traj["id"] == "exec-1" and traj["samples"] > 10
    _wait_idle(client, timeout=traj["duration"] + 10)

    def reached():
        measured = untangle(model, sim.position)
        return tip_position(model, planner.configs_from_section_lengths(model, measured))

    deadline = time.monotonic() + 10.0  # the PD loop settles onto the final setpoint
    while np.linalg.norm(reached() - goal) >= 1e-3:
        assert time.monotonic() < deadline, f"the controller never settled within 1 mm: {reached()} vs {goal}"
        time.sleep(0.02)
    got = [m for _, m in setpoints.snapshot() if m["trajectory"] == "exec-1"]
    assert_in_order([m["seq"] for m in got], traj["samples"])
    assert got[-1]["final"] and not any(m["final"] for m in got[:-1])
    cables = np.array([m["cable_lengths"] for m in got])
    assert limit_violations(model, cables) == []
    np.testing.assert_allclose(cables[-1], reply["cable_lengths"], atol=1e-9)


@pytest.mark.slow
def test_preemption_keeps_the_stream_continuous(rig):
    model, client, setpoints, service = rig["model"], rig["client"], rig["setpoints"], rig["service"]
    _wait_idle(client)
    setpoints.clear()
    goals = _goals(model)
    first = client.reach(goals[2], execute=True, request_id="pre-1")
    assert first["status"] == "solved"
    time.sleep(0.3 * first["trajectory"]["duration"])
    second = client.reach(goals[3], execute=True, request_id="pre-2")
    assert second["status"] == "solved", second["message"]
    _wait_idle(client, timeout=second["trajectory"]["duration"] + 10, setpoints=setpoints)
    got = [m for _, m in setpoints.snapshot()]
    seqs = [m["seq"] for m in got]
    assert_in_order(seqs)
    ids = [m["trajectory"] for m in got]
    assert "pre-1" in ids and "pre-2" in ids
    switch = ids.index("pre-2")
    assert ids[:switch] == ["pre-1"] * switch and not got[switch - 1]["final"], "first trajectory was not preempted"
    cables = np.array([m["cable_lengths"] for m in got])
    dt = 1.0 / service.rate_hz
    vmax = max(s.velocity_max for s in model.sections)
    amax = max(s.acceleration_max for s in model.sections)
    for run in consecutive_runs(seqs):
        assert np.abs(np.diff(cables[run], axis=0) / dt).max(initial=0.0) <= vmax * 1.05
    # No jump at the switch: the acceleration across the splice stays within the limit.
    around = slice(max(switch - 4, 0), switch + 4)
    assert np.all(np.diff(seqs[around]) == 1), "a setpoint at the switch was lost: the splice cannot be checked"
    acc = np.diff(cables[around], n=2, axis=0) / dt**2
    assert np.abs(acc).max() <= amax * 1.1
    np.testing.assert_allclose(cables[-1], second["cable_lengths"], atol=1e-9)


@pytest.mark.slow
def test_stop_brakes_smoothly_within_the_limits(rig):
    model, client, setpoints, service = rig["model"], rig["client"], rig["setpoints"], rig["service"]
    _wait_idle(client)
    setpoints.clear()
    move = client.reach(_goals(model)[2], execute=True, request_id="to-stop")
    assert move["status"] == "solved"
    time.sleep(0.4 * move["trajectory"]["duration"])
    reply = client.stop(request_id="halt")
    assert reply["status"] == "stopped", reply
    assert reply["trajectory"]["duration"] < 0.5 * move["trajectory"]["duration"]
    _wait_idle(client, timeout=10, setpoints=setpoints)
    got = [m for _, m in setpoints.snapshot()]
    ids = [m["trajectory"] for m in got]
    assert set(ids) == {"to-stop", "halt"} and not any(m["final"] for m in got if m["trajectory"] == "to-stop")
    assert got[-1]["trajectory"] == "halt" and got[-1]["final"]
    seqs = [m["seq"] for m in got]
    assert_in_order(seqs)
    cables = np.array([m["cable_lengths"] for m in got])
    assert limit_violations(model, cables) == []
    dt = 1.0 / service.rate_hz
    robot = planner.Robot(model)
    for run in consecutive_runs(seqs):
        vel = np.diff(cables[run], axis=0) / dt
        acc = np.diff(vel, axis=0) / dt
        jerk = np.diff(acc, axis=0) / dt
        assert np.all(np.abs(vel) <= robot.velocity_max * (1 + 1e-6))
        assert np.all(np.abs(acc) <= robot.acceleration_max * (1 + 1e-6))
        assert np.all(np.abs(jerk[:-1]) <= robot.jerk_max * (1 + 1e-6))  # the last sample ends off the grid
    assert np.abs(np.diff(cables[-4:], axis=0) / dt).max() < 1e-3  # at rest at the end
    # it stops where braking takes it, short of the goal
    assert np.abs(cables[-1] - np.array(move["cable_lengths"])).max() > 1e-3
    assert client.stop()["message"].startswith("already at rest")


def test_malformed_requests_are_rejected_and_service_survives(rig):
    model, client = rig["model"], rig["client"]
    bad = [
        b"",
        b"not json",
        b"[1, 2, 3]",
        b"{",
        b"\xff\xfe",
        b"null",
        b'"reach"',
        b"{}",
        b'{"id": 5, "kind": "reach", "goal": {"position": [0, 0, 0.5]}}',
        b'{"id": "", "kind": "reach", "goal": {"position": [0, 0, 0.5]}}',
        b'{"id": "x", "kind": "teleport", "goal": {"position": [0, 0, 0.5]}}',
        b'{"id": "x", "kind": "grasp", "goal": {"position": [0, 0, 0.5]}}',
        b'{"id": "x", "kind": "reach"}',
        b'{"id": "x", "kind": "reach", "goal": {}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, NaN]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, Infinity]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, 1e999]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": ["a", 0, 0]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [true, 0, 0]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, 0.5], "direction": [0, 0, 0]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, 0.5]}, "execute": "yes"}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, 0.5]}, "extra": 1}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, 0.5], "speed": 1}}',
        b'{"id": "x", "kind": "reach", "goal": [0, 0, 0.5]}',
        b'{"id": "x", "kind": "stop", "goal": {"position": [0, 0, 0.5]}}',
        b'{"id": "x", "kind": "reach", "goal": {"position": [0, 0, 840.0]}}',
        json.dumps({"id": "x", "kind": "reach", "goal": {"position": list(range(100000))}}).encode(),
        b"[" * 5000 + b"]" * 5000,
        b"{" + b" " * (messages.MAX_PAYLOAD + 10) + b"}",
        json.dumps({"id": "x" * 1000, "kind": "reach", "goal": {"position": [0, 0, 0.5]}}).encode(),
    ]
    rng = np.random.default_rng(7)
    while len(bad) < 220:  # random byte strings and truncated valid requests
        valid = json.dumps({"id": "r", "kind": "reach", "goal": {"position": [0.1, 0.0, 0.6]}}).encode()
        if rng.random() < 0.5:
            bad.append(rng.integers(0, 256, size=int(rng.integers(1, 200)), dtype=np.uint8).tobytes())
        else:
            bad.append(valid[: int(rng.integers(1, len(valid) - 1))])
    for payload in bad:
        reply = client.request_raw(payload)
        assert reply["status"] == "rejected", (payload[:80], reply)
        assert reply["message"] and reply["solver"] is None
    goal = _goals(model)[0]
    reply = client.reach(goal, request_id="after-bad")
    assert reply["status"] == "solved"
    assert rig["service"].status()["counters"]["rejected"] >= 220


def test_bad_state_messages_are_counted_and_dropped(rig):
    service, session = rig["service"], rig["client_session"]
    before = service.status()["counters"]["bad_state"]
    pub = session.declare_publisher(f"{service.prefix}/state")
    for payload in (
        b"nope",
        b'{"t": 0, "cable_lengths": [[1, 2]]}',
        b'{"t": "x", "cable_lengths": []}',
        b'{"t": 0, "cable_lengths": [[NaN, 1, 1], [1, 1, 1]]}',
        b'{"t": 0, "cable_lengths": [[0.3, 0.3, 0.3], [0.1, 0.1, 0.1]]}',
    ):
        pub.put(payload)
    deadline = time.monotonic() + 5
    while service.status()["counters"]["bad_state"] < before + 5 and time.monotonic() < deadline:
        time.sleep(0.02)
    pub.undeclare()
    assert service.status()["counters"]["bad_state"] == before + 5
    assert rig["client"].status()["state"] in ("idle", "executing")


def test_concurrent_clients_are_all_answered(rig):
    model = rig["model"]
    goals = _goals(model)
    sessions = [open_session(make_config(connect=[rig["endpoint"]])) for _ in range(2)]
    results = {}

    def worker(k, session):
        client = PlannerClient(session, rig["service"].prefix, timeout=20.0)
        results[k] = [client.reach(goals[i % len(goals)], request_id=f"c{k}-{i}") for i in range(8)]

    try:
        threads = [threading.Thread(target=worker, args=(k, s)) for k, s in enumerate(sessions)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=60)
    finally:
        for s in sessions:
            s.close()
    assert sorted(results) == [0, 1]
    for k, replies in results.items():
        assert [r["id"] for r in replies] == [f"c{k}-{i}" for i in range(8)]
        assert all(r["status"] == "solved" for r in replies)


@pytest.mark.slow
def test_publisher_refuses_a_violating_setpoint_and_stops(rig):
    """The last gate: a setpoint that breaks a limit is never put on the wire."""
    import dataclasses

    model, client, service, setpoints = rig["model"], rig["client"], rig["service"], rig["setpoints"]
    _wait_idle(client)
    start = planner.start_from_measured(model, rig["sim"].position)
    # (somewhere else than where the trunk is, whatever the tests before left it at: a trajectory of many samples)
    far = max(random_inside(model, np.random.default_rng(4), 8), key=lambda q: np.abs(q - start.section_lengths).max())
    goal = planner.Waypoints.from_section_lengths(model, far)
    traj = planner.plan_trajectory(model, goal, start=start, rate_hz=service.rate_hz)
    assert len(traj.t) > 100
    bad_index = 60  # (the stream stops there: the rest of the move is never streamed)
    cables = np.array(traj.cable_lengths)
    cables[bad_index, 1, 0] = model.sections[1].actuator_max + 0.01  # beyond the winch travel
    broken = dataclasses.replace(traj, cable_lengths=cables)
    setpoints.clear()
    published = service.status()["counters"]["published"]
    assert service.streamer.install("broken", broken, None)
    _wait_idle(client, timeout=traj.duration + 5, setpoints=setpoints)  # (and the last one put has arrived)
    # the service put exactly the samples before the bad one on the wire (its own count: setpoints go out with
    # congestion control DROP, so a starved subscriber may miss a few, at most 1 %) and none after it
    assert service.status()["counters"]["published"] - published == bad_index, (
        "streaming did not stop at the bad sample"
    )
    got = [m for _, m in setpoints.snapshot() if m["trajectory"] == "broken"]
    assert bad_index - len(got) <= max(1, 0.01 * bad_index), f"{len(got)} of {bad_index} setpoints arrived"
    assert max(m["t"] for m in got) < traj.t[bad_index]
    assert limit_violations(model, np.array([m["cable_lengths"] for m in got])) == []  # every one, in a batch
    status = client.status()
    assert status["state"] == "idle"
    assert "refused" in status["last_error"] and "actuator" in status["last_error"]
    # The service still plans and executes afterwards.
    reply = client.reach(_goals(model)[0], execute=True, request_id="after-refusal")
    assert reply["status"] == "solved"
    _wait_idle(client)


def test_a_full_request_queue_answers_busy_at_once(rig):
    from service.node.plan_worker import QUEUE_LENGTH

    model, service, session = rig["model"], rig["service"], rig["client_session"]
    _wait_idle(rig["client"])
    goal = [float(v) for v in _goals(model)[0]]
    payload = messages.encode({"id": "q", "kind": "reach", "goal": {"position": goal}})
    extra = 6
    with service.worker.busy:  # the planner thread blocks on its first request; the rest queue up
        handlers = [session.get(f"{service.prefix}/plan", payload=payload, timeout=30.0)]
        deadline = time.monotonic() + 10
        while service.status()["counters"]["requests"] < 1 and time.monotonic() < deadline:
            time.sleep(0.01)  # the planner thread has taken it and waits for the lock
        handlers += [
            session.get(f"{service.prefix}/plan", payload=payload, timeout=30.0) for _ in range(QUEUE_LENGTH + extra)
        ]
        deadline = time.monotonic() + 10
        while not service.worker.queue.full() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert service.worker.queue.full()
        time.sleep(0.2)  # the overflow requests are answered meanwhile, not after the lock
    replies = []
    for handler in handlers:
        for reply in handler:
            replies.append(messages.decode(reply.ok.payload.to_bytes()))
    statuses = [r["status"] for r in replies]
    assert len(replies) == len(handlers)
    assert statuses.count("rejected") == extra
    assert all("busy" in r["message"] for r in replies if r["status"] == "rejected")
    assert statuses.count("solved") == QUEUE_LENGTH + 1
