"""Safety on a real robot, over real zenoh sessions on 127.0.0.1 and real processes: a stop that never waits
behind planning, a stream that follows its controller (and brakes when it dies), states only from the
followed controller, one owner for the life of the service, execute only on the robot's own key, maps only
from announced publishers, and answers in proportion to the question. Every test measures the effect on
the stream itself (the setpoints a subscriber receives)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from streams import subscribe

import planner
from service.cli.demo import demo_configs, free_port
from service.node.server import PlannerService
from service.node.state_intake import START_TOLERANCE
from service.protocol import messages
from service.protocol.client import EnvironmentPublisher, PlannerClient
from service.protocol.transport import live_tokens, make_config, open_session
from service.sim.controller import ControllerSim

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "service.cli"]
ROBOT = planner.load_robot("air-octor")
GOALS = [planner.tip_position(ROBOT, c) for c in demo_configs(ROBOT)]
#: A cylinder beside the straight trunk (the grasp of docs/grasp.md): planning it keeps the planner busy for a while.
CYLINDER = {"center": [0.15, 0.0, 0.35], "axis": [0.0, 1.0, 0.0], "radius": 0.08}


def _wait(predicate, timeout=20.0, step=0.01, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(step)


class Setpoints:
    """Every setpoint a subscriber receives, with its arrival time."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items: list[tuple[float, dict]] = []

    def __call__(self, sample):
        msg = messages.decode(sample.payload.to_bytes())
        with self.lock:
            self.items.append((time.monotonic(), msg))

    def messages(self, trajectory=None, after=-np.inf) -> list[dict]:
        with self.lock:
            return [m for t, m in self.items if t > after and (trajectory is None or m["trajectory"] == trajectory)]

    def last_seq(self) -> int:
        with self.lock:
            return self.items[-1][1]["seq"] if self.items else -1


@pytest.fixture(scope="module")
def motion():
    return planner.MotionPlanner(ROBOT)


@pytest.fixture
def rig(motion):
    """A service on a free port, a factory of sessions connected to it, and a recorder of its stream."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = open_session(make_config(listen=[endpoint]))
    opened = []

    def connect(**kw):
        session = open_session(make_config(connect=[endpoint], **kw))
        opened.append(session)
        return session

    service = PlannerService(ROBOT, server, motion=motion, status_period=0.2).start()
    stream = Setpoints()
    watcher = connect()
    subscription = subscribe(watcher, f"{service.prefix}/setpoints", stream)
    yield {"service": service, "endpoint": endpoint, "connect": connect, "stream": stream}
    subscription.undeclare()
    service.close()
    for session in (*opened, server):
        session.close()


# ---------------------------------------------------------------------------
# a stop never waits behind planning
# ---------------------------------------------------------------------------


@pytest.mark.timing
def test_a_stop_brakes_within_ticks_while_grasps_are_being_planned(rig):
    service, connect, stream = rig["service"], rig["connect"], rig["stream"]
    with ControllerSim(ROBOT, connect(), prefix=service.prefix):
        client = PlannerClient(connect(), service.prefix, timeout=30.0)
        client.wait_for_controller()
        move = client.reach(GOALS[1], execute=True, request_id="move")
        assert move["status"] == "solved" and move["trajectory"]["duration"] > 1.0, move
        grasper = PlannerClient(connect(), service.prefix, timeout=30.0)
        replies = []
        threads = [
            threading.Thread(target=lambda i=i: replies.append(grasper.grasp(**CYLINDER, request_id=f"wrap-{i}")))
            for i in range(2)
        ]
        for thread in threads:
            thread.start()
        _wait(service.worker.busy.locked, what="the planner to take the grasp")
        time.sleep(0.05)
        seq_at_stop = stream.last_seq()
        t0 = time.perf_counter()
        stop = client.stop(request_id="halt")
        answered = time.perf_counter() - t0
        planning = service.worker.busy.locked()
        assert stop["status"] == "stopped" and stop["message"].startswith("braking to rest"), stop
        _wait(lambda: client.status()["state"] == "idle", what="the brake to end")
        for thread in threads:
            thread.join(60)
    assert planning, "the grasps were planned before the stop arrived: the test measured nothing"
    braking = stream.messages("halt")
    assert braking and braking[-1]["final"]
    ticks = braking[0]["seq"] - seq_at_stop
    # The streaming thread takes the brake at its next tick (no planning between the stop and the brake): what
    # is left is the stop's way over zenoh and one tick. Here the controller, the recorders and the clients
    # share the service's process (and its GIL) with the two grasps being planned; 1-4 ticks were measured,
    # against 40-120 when the brake was planned first and spliced in.
    assert ticks <= 15, f"the brake started {ticks} ticks after the stop (answered after {answered:.3f} s)"
    assert answered < 0.1, f"the stop was answered after {answered:.3f} s"
    assert not any(m["final"] for m in stream.messages("move")), "the move ran to its end"
    assert sorted(r["id"] for r in replies) == ["wrap-0", "wrap-1"]  # the grasps were answered too


def test_a_stop_voids_an_execute_request_received_before_it(rig):
    service, connect, stream = rig["service"], rig["connect"], rig["stream"]
    with ControllerSim(ROBOT, connect(), prefix=service.prefix):
        client = PlannerClient(connect(), service.prefix, timeout=30.0)
        client.wait_for_controller()
        session = connect()
        with service.worker.busy:  # the planner is busy: the request waits in the queue
            payload = messages.encode(
                {"id": "early", "kind": "reach", "goal": {"position": list(GOALS[0])}, "execute": True}
            )
            pending = session.get(f"{service.prefix}/plan", payload=payload, timeout=30.0)
            _wait(lambda: service.worker.counters()["requests"] >= 1, what="the request to arrive")
            stop = client.stop(request_id="halt")
            assert stop["status"] == "stopped" and "already at rest" in stop["message"]
        reply = messages.decode(next(iter(pending)).ok.payload.to_bytes())
        assert reply["status"] == "stopped" and "not executed" in reply["message"], reply
        assert reply["config"] is not None and reply["trajectory"] is None  # planned, not executed
        time.sleep(0.2)
        assert stream.messages() == [] and client.status()["counters"]["published"] == 0
        later = client.reach(GOALS[0], execute=True, request_id="later")  # a request after the stop executes
        assert later["status"] == "solved" and later["trajectory"]


# ---------------------------------------------------------------------------
# the stream follows its controller
# ---------------------------------------------------------------------------


@pytest.mark.timing
def test_the_stream_brakes_when_its_controller_dies_and_a_new_one_is_served_from_its_own_state(rig):
    service, connect, stream, endpoint = rig["service"], rig["connect"], rig["stream"], rig["endpoint"]
    client = PlannerClient(connect(), service.prefix, timeout=30.0)
    controller = subprocess.Popen([*CLI, "controller-sim", "--connect", endpoint], stderr=subprocess.DEVNULL)
    try:
        dead = client.wait_for_controller(timeout=60.0)["controller"]
        move = client.reach(GOALS[1], execute=True, request_id="move")
        assert move["status"] == "solved", move["message"]
        _wait(lambda: len(stream.messages("move")) > 500, what="the move to be under way")
        controller.send_signal(signal.SIGKILL)
        controller.wait(10)
        killed = time.monotonic()
        _wait(lambda: client.status()["controller"] is None, what="the controller's token to go", timeout=10.0)
        gone = time.monotonic()
        refused = client.reach(GOALS[0], execute=True, request_id="after-death")
        _wait(lambda: client.status()["state"] == "idle", what="the brake to end", timeout=10.0)
    finally:
        controller.kill()
        controller.wait(10)
    assert refused["status"] == "unavailable" and "no controller" in refused["message"], refused
    braking = stream.messages(f"controller-{dead}-gone")
    assert braking and braking[-1]["final"] and all(m["controller"] == dead for m in braking)
    assert not any(m["final"] for m in stream.messages("move")), "the move ran to its end"
    after = [m["trajectory"] for m in stream.messages(after=gone)]
    # the brake is spliced a few ticks after the service learns of the loss: twice its planning time, which
    # the recorders and clients sharing this process slow down (the bound is 0.2 s of ticks, as for a stop)
    assert all(t == f"controller-{dead}-gone" for t in after[100:]), f"streaming went on: {after}"
    assert len(stream.messages(after=killed)) <= len(braking) + (gone - killed) * 500 + 0.2 * 500
    # a new controller, somewhere else (the straight pose: tens of millimetres from where the trunk stopped)
    with ControllerSim(ROBOT, connect(), prefix=service.prefix, initial=ROBOT.straight_cables) as sim:
        status = client.wait_for_controller()
        assert status["controller"] == sim.controller_id
        assert np.abs(sim.position - np.array(braking[-1]["cable_lengths"])).max() > 3e-3
        reply = client.reach(GOALS[2], execute=True, request_id="fresh")
        assert reply["status"] == "solved", reply["message"]
        _wait(lambda: sim.first_setpoint is not None, what="the first setpoint")
        first_step = np.abs(sim.first_setpoint - sim.position_at_first).max()
        assert first_step <= START_TOLERANCE, f"the first setpoint was {first_step * 1e3:.2f} mm from the trunk"
        _wait(lambda: len(stream.messages("fresh")) > 100, what="the move to be under way")
        assert client.stop(request_id="enough")["status"] == "stopped"  # (the rest of the move shows nothing more)
        _wait(lambda: client.status()["state"] == "idle", what="the brake to end")
        assert all(m["controller"] == sim.controller_id for m in stream.messages("fresh"))


def test_states_from_anyone_but_the_followed_controller_move_nothing(rig):
    service, connect = rig["service"], rig["connect"]
    with ControllerSim(ROBOT, connect(), prefix=service.prefix) as sim:
        client = PlannerClient(connect(), service.prefix)
        client.wait_for_controller()
        spoofer = connect().declare_publisher(f"{service.prefix}/state")
        far = np.array(planner.tangle(ROBOT, planner.section_lengths_from_configs(ROBOT, demo_configs(ROBOT)[1])))
        assert np.abs(far - sim.position).max() > 0.05  # the fake pose is centimetres away
        before = client.status()["counters"]
        for k in range(20):
            spoofer.put(messages.state_message("intruder", 1000.0 + k, far))  # another source
            spoofer.put(messages.state_message(sim.controller_id, 1e6 + k, far))  # the followed one's name
            time.sleep(0.005)
        _wait(lambda: client.status()["counters"]["foreign_state"] >= before["foreign_state"] + 20, what="counting")
        _wait(lambda: client.status()["counters"]["state_faults"] >= before["state_faults"] + 20, what="faults")
        client.wait_for_controller()  # the real controller's next state clears the fault
        reply = client.reach(GOALS[0], execute=True, request_id="after-spoof")
        assert reply["status"] == "solved", reply["message"]
        _wait(lambda: sim.first_setpoint is not None, what="the first setpoint")
        # the trajectory started where the real controller is, not at the fake pose
        assert np.abs(sim.first_setpoint - sim.position_at_first).max() <= START_TOLERANCE
        _wait(lambda: client.status()["state"] == "idle", what="the motion to end")
        status = client.status()
        assert status["counters"]["failed"] == 0


def test_a_state_outside_the_limits_is_never_a_start(rig):
    service, connect = rig["service"], rig["connect"]
    lengths = ROBOT.straight_lengths.copy()
    lengths[0] = ROBOT.length_max[0] + 0.005  # the base section 5 mm longer than its length box allows
    outside = planner.tangle(ROBOT, lengths)
    with ControllerSim(ROBOT, connect(), prefix=service.prefix, initial=outside, kp=1e-6, kd=1e-3) as sim:
        client = PlannerClient(connect(), service.prefix)
        _wait(lambda: (client.status()["measured_state_age"] or 9) < 0.2, what="its state")
        reply = client.reach(GOALS[0], execute=True, request_id="from-outside")
        assert reply["status"] == "unavailable" and "outside the limits" in reply["message"], reply
        assert sim.setpoints_received == 0
        assert client.reach(GOALS[0])["status"] == "solved"  # plan-only still works


# ---------------------------------------------------------------------------
# one owner, always; execute only on the robot's own key
# ---------------------------------------------------------------------------


def test_two_services_joined_later_leave_exactly_one_owner(motion):
    endpoints = [f"tcp/127.0.0.1:{free_port()}" for _ in range(2)]
    sessions = [open_session(make_config(listen=[e])) for e in endpoints]
    services = [PlannerService(ROBOT, s, motion=motion, prefix="continuum/join").start() for s in sessions]
    joiner = open_session(make_config(connect=endpoints))  # gossip links the two through it
    try:
        _wait(lambda: any(s.lost_event.is_set() for s in services), what="one to give way", timeout=30.0)
        keeper, loser = sorted(services, key=lambda s: s.session_id)
        assert loser.lost is not None and keeper.lost is None and "keeps it" in loser.lost
        _wait(
            lambda: live_tokens(joiner, "continuum/join/alive/*", 0.5) == [f"continuum/join/alive/{keeper.session_id}"],
            what="the loser's token to go",
        )
        assert loser.streamer.cancelled(0) is not None and not loser.streamer.install("x", None, None)
        assert loser.status()["state"] == "lost"
        replies = list(joiner.get("continuum/join/plan", payload=b'{"id": "one", "kind": "stop"}', timeout=5.0))
        assert len(replies) == 1  # only the keeper answers
        assert keeper.lost is None and not keeper.lost_event.is_set()
    finally:
        for s in services:
            s.close()
        for s in (joiner, *sessions):
            s.close()


def test_continuum_serve_that_loses_its_prefix_exits_with_one_line(motion, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = make_config(listen=[endpoint])
    conf.insert_json5("id", json.dumps("1"))  # the smallest session id there is: this service keeps the prefix
    keeper_session = open_session(conf)
    other = free_port()
    proc = subprocess.Popen(
        [*CLI, "serve", "--listen", f"tcp/127.0.0.1:{other}", "--reach-budget", "0.5"],
        stderr=subprocess.PIPE,
        text=True,
    )
    keeper = PlannerService(ROBOT, keeper_session, motion=motion)
    try:
        _wait(lambda: "ready" in proc.stderr.readline(), what="the second service", timeout=120.0)
        keeper.start()  # started apart from the running one ...
        link = open_session(make_config(connect=[f"tcp/127.0.0.1:{other}", endpoint]))  # ... then linked
        _, err = proc.communicate(timeout=60)
        link.close()
        assert keeper.lost is None
    finally:
        proc.kill()
        keeper.close()
        keeper_session.close()
    assert proc.returncode == 1
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and lines[0].startswith("continuum serve: error: another planner service (session 1)")


def test_a_query_for_several_robots_plans_but_never_executes(rig):
    service, connect, stream = rig["service"], rig["connect"], rig["stream"]
    with ControllerSim(ROBOT, connect(), prefix=service.prefix):
        client = PlannerClient(connect(), service.prefix)
        client.wait_for_controller()
        session = connect()
        goal = {"position": [float(v) for v in GOALS[0]]}

        def ask(key, **extra):
            payload = messages.encode({"id": "fleet", "kind": "reach", "goal": goal, **extra})
            replies = session.get(key, payload=payload, timeout=10)
            return [messages.decode(r.ok.payload.to_bytes()) for r in replies if str(r.ok.key_expr).endswith("/plan")]

        for key in ("continuum/*/plan", "continuum/**", f"{service.prefix}/*"):
            (reply,) = ask(key, execute=True)
            assert reply["status"] == "rejected" and "not the robot's own key" in reply["message"], (key, reply)
        (planned,) = ask("continuum/*/plan")
        assert planned["status"] == "solved"
        (stop,) = [
            messages.decode(r.ok.payload.to_bytes())
            for r in session.get("continuum/*/plan", payload=b'{"id": "s", "kind": "stop"}', timeout=10)
        ]
        assert stop["status"] == "rejected" and "own key" in stop["message"]
        time.sleep(0.2)
        assert stream.messages() == [] and client.status()["counters"]["published"] == 0


# ---------------------------------------------------------------------------
# maps only from announced publishers; answers in proportion to the question
# ---------------------------------------------------------------------------


def test_a_map_without_a_live_publisher_is_refused_and_planning_goes_on(rig):
    service, connect = rig["service"], rig["connect"]
    client = PlannerClient(connect(), service.prefix)
    session = connect()
    pub = session.declare_publisher(f"{service.prefix}/environment")
    wall = planner.Environment([planner.Sphere((0.0, 0.0, 0.5), 0.1, name="wall")])
    pub.put(messages.encode(wall.to_dict()))
    _wait(lambda: client.status()["counters"]["unannounced_environment"] == 1, what="the refusal")
    status = client.status()
    assert status["environment"]["source"] == "model" and status["counters"]["environment"] == 0
    assert client.reach(GOALS[0])["status"] == "solved"  # not "unavailable": the map in force stays
    # announced, the same map is taken; when its publisher goes it is stale
    with EnvironmentPublisher(session, service.prefix, wall):
        _wait(lambda: client.status()["environment"]["source"] == "topic", what="the announced map")
        assert client.status()["environment"]["obstacles"] == 1
    _wait(lambda: client.status()["environment"]["source"] == "stale", what="the map to go stale")
    assert client.reach(GOALS[0])["status"] == "unavailable"


@pytest.mark.timing
def test_goals_proved_unreachable_are_answered_at_once(rig):
    service, connect = rig["service"], rig["connect"]
    client = PlannerClient(connect(), service.prefix)
    rng = np.random.default_rng(22)
    t0 = time.perf_counter()
    for k in range(40):
        below = [*rng.uniform(-0.3, 0.3, 2), -rng.uniform(0.02, 0.3)]
        reply = client.reach(below, request_id=f"below-{k}")
        assert reply["status"] == "unreachable" and "proved" in reply["message"], reply
        assert reply["solve_time"] < 0.02, reply["solve_time"]
    elapsed = time.perf_counter() - t0
    assert elapsed < 4.0, f"40 goals under the mount took {elapsed:.2f} s"
    assert service.status()["counters"]["timeout"] == 0


@pytest.mark.timing
def test_no_request_holds_the_planner_longer_than_its_budget(motion):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = open_session(make_config(listen=[endpoint]))
    session = open_session(make_config(connect=[endpoint]))
    try:
        with PlannerService(ROBOT, server, motion=motion, grasp_budget=0.05) as service:
            client = PlannerClient(session, service.prefix, timeout=30.0)
            t0 = time.perf_counter()
            reply = client.grasp(**CYLINDER, request_id="long")
            elapsed = time.perf_counter() - t0
            assert reply["status"] == "timeout" and "budget" in reply["message"], reply
            # the budget plus at most one NLP build (about 0.5 s on its own; a build that has begun is finished)
            assert elapsed < 2.0, f"answered after {elapsed:.2f} s"
            t0 = time.perf_counter()
            short = client.request_raw(
                messages.encode({"id": "short", "kind": "grasp", "object": CYLINDER, "timeout": 0.02})
            )
            assert short["status"] in ("timeout", "rejected"), short  # its own deadline caps it, or it was dropped
            assert time.perf_counter() - t0 < 1.0
            assert service.status()["counters"]["timeout"] >= 1
    finally:
        session.close()
        server.close()


def test_duplicate_keys_and_crossed_wraps_are_rejected_over_zenoh(rig):
    client = PlannerClient(rig["connect"](), rig["service"].prefix)
    twice = client.request_raw(
        b'{"id": "d", "kind": "reach", "goal": {"position": [0, 0, 0.7], "position": [0, 0, 0.6]}}'
    )
    assert twice["status"] == "rejected" and "'position' is given twice" in twice["message"], twice
    crossed = client.grasp(**CYLINDER, min_wrap=3.0, max_wrap=2.0, request_id="crossed")
    assert crossed["status"] == "rejected" and "min_wrap" in crossed["message"], crossed
