"""Service hardening over real zenoh sessions on 127.0.0.1: one owner per prefix, controller presence,
every bad input rejected (fuzzed), deadlines, encodings and reply keys, router and fleet topologies, and
faults survived (kill -9 of the controller or the service, a stalled subscriber)."""

from __future__ import annotations

import functools
import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import planner
from service.cli.demo import demo_configs, free_port
from service.node.plan_worker import PlanWorker
from service.node.server import PlannerService, PrefixTakenError
from service.node.state_intake import StateIntake
from service.node.streamer import SetpointStreamer
from service.protocol import messages
from service.protocol.client import PlannerClient
from service.protocol.transport import make_config, open_session
from service.sim.controller import ControllerSim

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "service.cli"]
ROBOT = planner.load_robot("air-octor")
GOALS = [planner.tip_position(ROBOT, c) for c in demo_configs(ROBOT)]


def _near_goal(config, share=0.25):
    """The tip of the shape ``share`` of the way, in section lengths, from the straight pose to ``config``: a
    move of about 1 s instead of 3 (the planner checks it like any goal)."""
    straight = ROBOT.straight_lengths
    lengths = straight + share * (planner.section_lengths_from_configs(ROBOT, config) - straight)
    return planner.tip_position(ROBOT, planner.configs_from_section_lengths(ROBOT, lengths))


def _wait(predicate, timeout=20.0, step=0.02, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(step)


def _idle(client, timeout=30.0):
    _wait(lambda: client.status()["state"] == "idle", timeout, what="the service to be idle")


@pytest.fixture(scope="module")
def motion():
    return planner.MotionPlanner(ROBOT)


@pytest.fixture
def peers(motion):
    """A service listening on a free port, and a factory of sessions connected to it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server = open_session(make_config(listen=[endpoint]))
    opened = []

    def connect(**kw):
        session = open_session(make_config(connect=[endpoint], **kw))
        opened.append(session)
        return session

    service = PlannerService(ROBOT, server, motion=motion, status_period=0.2).start()
    yield service, endpoint, connect
    service.close()
    for session in (*opened, server):
        session.close()


# ---------------------------------------------------------------------------
# one owner per prefix
# ---------------------------------------------------------------------------


def test_a_second_service_on_the_same_prefix_is_refused(peers, motion):
    service, endpoint, connect = peers
    second = PlannerService(ROBOT, connect(), motion=motion)
    with pytest.raises(PrefixTakenError, match=f"another planner service owns {service.prefix}"):
        second.start()
    other = PlannerService(ROBOT, connect(), motion=motion, prefix="continuum/air-octor-2").start()
    other.close()  # another prefix is fine
    client = PlannerClient(connect(), service.prefix)
    assert client.reach(GOALS[0])["status"] == "solved"  # the owner keeps serving
    out = subprocess.run(
        [*CLI, "serve", "--connect", endpoint, "--listen", f"tcp/127.0.0.1:{free_port()}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1
    lines = [line for line in out.stderr.splitlines() if "error" in line]
    assert lines == [
        f"continuum serve: error: another planner service owns {service.prefix} "
        f"(live session {service.session_id}); stop it first, or give this one another --prefix"
    ]


def test_two_services_starting_at_once_leave_exactly_one_owner(motion):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions = [open_session(make_config(listen=[endpoint])), None]
    sessions[1] = open_session(make_config(connect=[endpoint]))
    services = [PlannerService(ROBOT, s, motion=motion, prefix="continuum/race") for s in sessions]
    outcomes = [None, None]

    def start(i):
        try:
            services[i].start()
            outcomes[i] = "started"
        except PrefixTakenError:
            outcomes[i] = "refused"

    threads = [threading.Thread(target=start, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    try:
        assert sorted(outcomes) == ["refused", "started"], outcomes
    finally:
        for s in services:
            s.close()
        for s in sessions:
            s.close()


# ---------------------------------------------------------------------------
# controller presence
# ---------------------------------------------------------------------------


def test_execute_needs_a_controller_plan_only_does_not(peers):
    service, _, connect = peers
    client = PlannerClient(connect(), service.prefix)
    assert client.reach(GOALS[0])["status"] == "solved"
    reply = client.reach(GOALS[0], execute=True, request_id="nobody")
    assert reply["status"] == "unavailable" and "no controller" in reply["message"]
    assert reply["trajectory"] is None
    time.sleep(0.2)
    status = client.status()
    assert status["counters"]["published"] == 0 and status["counters"]["unavailable"] == 1
    assert status["controller"] is None
    with ControllerSim(ROBOT, connect(), prefix=service.prefix):
        _wait(lambda: client.status()["measured_state_age"] is not None, what="the controller's state")
        reply = client.reach(GOALS[0], execute=True, request_id="somebody")
        assert reply["status"] == "solved" and reply["trajectory"]
        _idle(client)


def test_the_simulated_controller_never_moves_an_actuator_faster_than_it_can():
    """A setpoint far from where the simulated actuators are (what a controller that was starved of the CPU
    finds when it runs again: the stream went on without it) is approached at the actuators' velocity limit,
    never faster. Between every two of its state messages each cable moves at most velocity_max times the time
    between their stamps (no allowance), so the service never judges it a fault, and it arrives."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sim_session = open_session(make_config(listen=[endpoint]))
    operator = open_session(make_config(connect=[endpoint]))
    prefix, states, lock = "continuum/sim-speed", [], threading.Lock()

    def on_state(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with lock:
            states.append((msg["t"], np.array(msg["cable_lengths"], dtype=float)))

    far = planner.tangle(ROBOT, planner.section_lengths_from_configs(ROBOT, demo_configs(ROBOT)[1]))
    distance = float(np.max(np.abs(far - ROBOT.straight_cables) / ROBOT.velocity_max))  # (s at full speed)
    try:
        sub = operator.declare_subscriber(f"{prefix}/state", on_state)
        pub = operator.declare_publisher(f"{prefix}/setpoints")
        with ControllerSim(ROBOT, sim_session, prefix=prefix) as sim:
            _wait(lambda: len(states) >= 3, what="the controller's state")
            pub.put(messages.setpoint_message("jump", 1, 0.0, far, True, session="s", controller=sim.controller_id))
            _wait(lambda: np.abs(sim.position - far).max() < 1e-6, timeout=10 * distance + 10, what="the arrival")
            arrived = len(states)
            _wait(lambda: len(states) >= arrived + 3, what="states at rest")
        sub.undeclare()
    finally:
        operator.close()
        sim_session.close()
    with lock:
        stamps = np.array([t for t, _ in states])
        cables = np.array([c for _, c in states])
    step = np.abs(np.diff(cables, axis=0))
    allowed = np.diff(stamps)[:, None, None] * np.asarray(ROBOT.velocity_max) + 1e-9
    assert np.all(step <= allowed), float(np.max(step / allowed))
    assert np.abs(cables[-1] - far).max() < 1e-6
    moving = np.nonzero(np.abs(cables - cables[0]).max(axis=(1, 2)) > 0)[0]
    assert stamps[-1] - stamps[moving[0] - 1] >= distance * (1 - 1e-6)  # no faster than full speed all the way
    for before, after, dt in zip(cables[:-1], cables[1:], np.diff(stamps)):
        assert planner.safety.step_violation(ROBOT, before, after, float(dt)) is None


# ---------------------------------------------------------------------------
# every bad input is "rejected", never "failed"
# ---------------------------------------------------------------------------


@functools.cache
def _worker():
    """One plan worker for the fuzz tests (built on first use: collecting the suite stays fast)."""
    streamer = SetpointStreamer(ROBOT, lambda payload: None, rate_hz=500.0)
    return PlanWorker(planner.MotionPlanner(ROBOT, jit=False), streamer, StateIntake(ROBOT, state_timeout=0.5))


NUMBERS = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(),
    st.just(1e300),
    st.just(-1e300),
    st.just(0),
    st.booleans(),
)
JSONISH = st.recursive(
    st.none() | NUMBERS | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4),
    max_leaves=12,
)
REQUESTS = st.fixed_dictionaries(
    {},
    optional={
        "id": st.one_of(st.text(max_size=10), NUMBERS, st.just("\ud800"), st.just("a\nb"), st.just("x" * 200)),
        "kind": st.sampled_from(["reach", "stop", "grasp", "teleport", 3, None]),
        "goal": st.one_of(
            JSONISH,
            st.fixed_dictionaries(
                {"position": st.lists(NUMBERS, min_size=0, max_size=4)},
                optional={"direction": st.lists(NUMBERS, min_size=0, max_size=4)},
            ),
        ),
        "execute": st.one_of(st.booleans(), NUMBERS, st.text(max_size=3)),
        "timeout": st.one_of(NUMBERS, st.text(max_size=3)),
        "extra": JSONISH,
    },
)


@settings(max_examples=800, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(request=REQUESTS)
def test_fuzzed_requests_are_never_failed(request):
    payload = json.dumps(request, allow_nan=False).encode("utf-8", "surrogatepass")
    reply = _worker().respond(payload)
    assert reply["status"] in ("solved", "unreachable", "rejected", "stopped"), (request, reply)
    assert reply["message"]
    messages.encode(reply)  # every reply can be sent


@settings(max_examples=1500, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(payload=st.binary(max_size=300) | st.text(max_size=200).map(lambda t: t.encode("utf-8", "surrogatepass")))
def test_fuzzed_bytes_are_rejected(payload):
    reply = _worker().respond(payload)
    assert reply["status"] == "rejected", (payload, reply)


def test_the_reported_bad_inputs_are_rejected_over_zenoh(peers):
    service, _, connect = peers
    session = connect()
    client = PlannerClient(session, service.prefix)
    huge = "9" * 5000
    cases = [
        b'{"id": "far", "kind": "reach", "goal": {"position": [1e300, 0, 0]}}',
        ('{"id": "big", "kind": "reach", "goal": {"position": [' + huge + ", 0, 0]}}").encode(),
        b'{"id": "\\ud800", "kind": "reach", "goal": {"position": [0.1, 0, 0.7]}}',
        b'{"id": "a\\u0007b", "kind": "reach", "goal": {"position": [0.1, 0, 0.7]}}',
        b'{"id": "t", "kind": "reach", "goal": {"position": [0.1, 0, 0.7]}, "timeout": -1}',
        b'{"id": "t", "kind": "stop", "timeout": "soon"}',
    ]
    for payload in cases:
        reply = client.request_raw(payload)
        assert reply["status"] == "rejected", (payload[:60], reply)
    pub = session.declare_publisher(f"{service.prefix}/state")
    before = service.status()["counters"]["bad_state"]
    pub.put('{"t": 0, "cable_lengths": [[' + huge + ", 1, 1], [1, 1, 1]]}")
    _wait(lambda: service.status()["counters"]["bad_state"] == before + 1, what="the bad state to be counted")
    assert service.status()["counters"]["failed"] == 0


# ---------------------------------------------------------------------------
# deadlines and load
# ---------------------------------------------------------------------------


def test_requests_that_outlived_their_deadline_are_dropped_and_counted(peers):
    service, _, connect = peers
    session = connect()
    goal = [float(v) for v in GOALS[0]]

    def ask(rid, timeout):
        payload = messages.encode({"id": rid, "kind": "reach", "goal": {"position": goal}, "timeout": timeout})
        return session.get(f"{service.prefix}/plan", payload=payload, timeout=10.0)

    with service.worker.busy:  # the planner is stuck on the first request; the others wait in the queue
        first = ask("first", 10.0)
        _wait(lambda: service.status()["counters"]["requests"] >= 1, what="the first request to be taken")
        late = [ask(f"late-{i}", 0.2) for i in range(5)]
        patient = ask("patient", 10.0)
        time.sleep(0.6)
    replies = {}
    for handler in (first, *late, patient):
        for reply in handler:
            msg = messages.decode(reply.ok.payload.to_bytes())
            replies[msg["id"]] = msg
    assert replies["first"]["status"] == "solved" and replies["patient"]["status"] == "solved"
    for i in range(5):
        assert replies[f"late-{i}"]["status"] == "rejected" and "dropped" in replies[f"late-{i}"]["message"]
    assert service.status()["counters"]["dropped"] == 5


# ---------------------------------------------------------------------------
# zenoh conventions
# ---------------------------------------------------------------------------


def test_json_encoding_and_replies_on_the_concrete_key(peers):
    service, _, connect = peers
    session = connect()
    keys = {}
    for reply in session.get(f"{service.prefix}/**", timeout=5.0):
        keys[str(reply.ok.key_expr)] = reply.ok
    assert set(keys) == {f"{service.prefix}/plan", f"{service.prefix}/status"}
    assert all(str(sample.encoding) == "application/json" for sample in keys.values())
    assert messages.decode(keys[f"{service.prefix}/status"].payload.to_bytes())["robot"] == "air-octor"
    got = []
    sub = session.declare_subscriber(f"{service.prefix}/status", lambda sample: got.append(str(sample.encoding)))
    _wait(lambda: got, what="a status message")
    sub.undeclare()
    assert got[0] == "application/json"


def test_connect_without_listen_does_not_take_the_default_port():
    from service.cli.main import build_parser
    from service.cli.network import endpoints_from

    parser = build_parser()
    args = parser.parse_args(["serve", "--connect", "tcp/127.0.0.1:7448"])
    assert endpoints_from(args) == ([], ["tcp/127.0.0.1:7448"])
    args = parser.parse_args(["serve"])
    assert endpoints_from(args) == (["tcp/127.0.0.1:7447"], [])
    args = parser.parse_args(["serve", "--mode", "client", "--connect", "tcp/127.0.0.1:7448"])
    assert args.mode == "client" and endpoints_from(args) == ([], ["tcp/127.0.0.1:7448"])


# ---------------------------------------------------------------------------
# topologies
# ---------------------------------------------------------------------------


@pytest.mark.timing
@pytest.mark.slow
def test_a_fleet_meets_at_a_router_in_client_mode_and_stays_isolated(motion):
    router_ep = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([*CLI, "router", "--listen", router_ep], stderr=subprocess.PIPE, text=True)
    sessions = []

    def client_session():
        session = open_session(make_config(connect=[router_ep], mode="client"))
        sessions.append(session)
        return session

    services, sims = [], []
    try:
        _wait(lambda: "ready" in router.stderr.readline(), what="the router")
        for name in ("robot-a", "robot-b"):
            prefix = f"continuum/{name}"
            services.append(PlannerService(ROBOT, client_session(), motion=motion, prefix=prefix).start())
            sims.append(ControllerSim(ROBOT, client_session(), prefix=prefix).start())
        clients = [PlannerClient(client_session(), s.prefix) for s in services]
        for client in clients:
            client.wait_for_controller(timeout=20.0)
        # (short moves: what is checked is whose setpoints reach whom, not the motion)
        reply = clients[0].reach(_near_goal(demo_configs(ROBOT)[1]), execute=True, request_id="a-only")
        assert reply["status"] == "solved", reply
        _idle(clients[0])
        samples = reply["trajectory"]["samples"]
        # (all but a few on a starved machine: the stream is published with congestion control "drop")
        _wait(lambda: sims[0].setpoints_received >= 0.99 * samples, what="the last setpoints to arrive")
        assert sims[0].setpoints_received <= samples and sims[0].lost_setpoints <= 0.01 * samples
        assert sims[1].setpoints_received == 0 and sims[1].foreign_setpoints == 0  # nothing of robot-a reached b
        assert clients[1].status()["counters"]["published"] == 0
        reply = clients[1].reach(_near_goal(demo_configs(ROBOT)[2]), execute=True, request_id="b-only")
        _idle(clients[1])
        samples = reply["trajectory"]["samples"]
        _wait(lambda: sims[1].setpoints_received >= 0.99 * samples, what="the last setpoints to arrive")
        assert sims[1].setpoints_received <= samples
        published = clients[0].status()["counters"]["published"]  # robot-a got only its own (nothing of b's)
        assert 0.99 * published <= sims[0].setpoints_received <= published
    finally:
        for sim in sims:
            sim.close()
        for service in services:
            service.close()
        for session in sessions:
            session.close()
        router.send_signal(signal.SIGINT)
        router.wait(timeout=20)


# ---------------------------------------------------------------------------
# faults
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_controller_killed_and_restarted_mid_stream(peers):
    service, endpoint, connect = peers
    client = PlannerClient(connect(), service.prefix)
    start = [*CLI, "controller-sim", "--connect", endpoint]
    controller = subprocess.Popen(start, stderr=subprocess.DEVNULL)
    try:
        client.wait_for_controller(timeout=60.0)
        reply = client.reach(GOALS[1], execute=True, request_id="long")
        assert reply["status"] == "solved", reply["message"]
        time.sleep(0.3 * reply["trajectory"]["duration"])
        controller.send_signal(signal.SIGKILL)
        controller.wait(10)
        _idle(client, timeout=5.0)  # its token went: the stream braked to rest, long before the move's end
        status = client.status()
        assert status["controller"] is None and status["trajectory"] is None
        controller = subprocess.Popen(start, stderr=subprocess.DEVNULL)  # restarts in the straight pose
        client.wait_for_controller(timeout=60.0)
        got = []
        sub = connect().declare_subscriber(
            f"{service.prefix}/setpoints", lambda s: got.append(messages.decode(s.payload.to_bytes()))
        )
        time.sleep(0.3)
        assert client.reach(GOALS[0], execute=True, request_id="after")["status"] == "solved"
        _idle(client)
        sub.undeclare()
        first = next(m for m in got if m["trajectory"] == "after")
        # the new plan starts from where the restarted controller really is, not from the last command
        np.testing.assert_allclose(first["cable_lengths"], ROBOT.straight_cables, atol=1e-6)
    finally:
        controller.kill()
        controller.wait(10)


@pytest.mark.slow
def test_service_killed_and_restarted_mid_stream():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    serve = [*CLI, "serve", "--listen", endpoint]
    service = subprocess.Popen(serve, stderr=subprocess.DEVNULL)
    sim_session = open_session(make_config(connect=[endpoint]))
    client_session = open_session(make_config(connect=[endpoint]))
    sim = ControllerSim(ROBOT, sim_session).start()
    client = PlannerClient(client_session, "continuum/air-octor", timeout=10.0)
    try:
        _wait(lambda: client.alive(0.2), timeout=60, what="the service")
        client.wait_for_controller(timeout=60.0)  # (the service sees the controller's token a little later)
        reply = client.reach(GOALS[1], execute=True, request_id="cut")
        assert reply["status"] == "solved", reply["message"]
        time.sleep(0.3 * reply["trajectory"]["duration"])
        first_session = sim.session
        service.send_signal(signal.SIGKILL)
        service.wait(10)
        time.sleep(0.5)
        held = sim.position
        time.sleep(0.5)
        np.testing.assert_allclose(sim.position, held, atol=1e-5)  # the controller holds its last setpoint
        _wait(lambda: first_session not in sim._alive, what="the old session's token to go")
        service = subprocess.Popen(serve, stderr=subprocess.DEVNULL)
        _wait(lambda: client.alive(0.2), timeout=60, what="the restarted service")
        client.wait_for_controller(timeout=60.0)
        reply = client.reach(GOALS[2], execute=True, request_id="again")
        assert reply["status"] == "solved", reply
        _idle(client)
        assert len(sim.sessions_seen) == 2 and sim.sessions_seen[1] != first_session
        assert sim.foreign_setpoints == 0 and sim.replayed_setpoints == 0
        assert sim.last_seq == reply["trajectory"]["samples"] - 1  # a new session counts from 0 again
    finally:
        sim.close()
        service.kill()
        service.wait(10)
        for session in (client_session, sim_session):
            session.close()


def test_the_controller_ignores_another_session_while_its_own_is_alive(peers):
    service, _, connect = peers
    sim_endpoint = f"tcp/127.0.0.1:{free_port()}"  # peers do not forward: the impostor talks to the controller
    with ControllerSim(ROBOT, connect(listen=[sim_endpoint]), prefix=service.prefix) as sim:
        client = PlannerClient(connect(), service.prefix)
        client.wait_for_controller()
        client.reach(GOALS[0], execute=True)
        _idle(client)
        impostor_session = open_session(make_config(connect=[sim_endpoint]))
        impostor = impostor_session.declare_publisher(f"{service.prefix}/setpoints")
        held = sim.position
        for seq in range(200):  # the first few may go out before the new session's route is known
            fake = messages.setpoint_message(
                "x", seq, 0.0, ROBOT.straight_cables * 1.01, False, session="fake", controller=sim.controller_id
            )
            impostor.put(fake)
            time.sleep(0.005)
            if sim.foreign_setpoints >= 5:
                break
        assert sim.foreign_setpoints >= 5
        assert sim.session == service.session_id and sim.sessions_seen == [service.session_id]
        time.sleep(0.2)
        # it never moved towards the impostor's setpoints (the PD loop only settles the last real one, by microns)
        np.testing.assert_allclose(sim.position, held, atol=1e-4)
        assert np.abs(sim.position - ROBOT.straight_cables * 1.01).min() > 1e-3
        impostor_session.close()


class _StallWitness:
    """A thread that naps 1 ms at a time and adds up how long this process was kept from running.

    A nap that ends more than ``grace`` late means no thread of this process ran for that long (the machine
    gave its cores to other work). The streaming thread lost that time too, through no fault of the
    transport; a blocked ``put`` releases the GIL, so the witness goes on napping and adds nothing.
    """

    def __init__(self, grace=0.004):
        self.grace, self.stalled = grace, 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        last = time.perf_counter()
        while not self._stop.is_set():
            time.sleep(0.001)
            now = time.perf_counter()
            self.stalled += max(0.0, now - last - 0.001 - self.grace)
            last = now

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5)


@pytest.mark.timing
@pytest.mark.slow
def test_a_stalled_subscriber_does_not_slow_the_stream_for_the_others(motion):
    # Small socket buffers on both ends of the stalled subscriber's link (128 kB to send, 4 kB to receive) fill
    # within about a second of setpoints; the kernel's own would take a minute. The service's link to the
    # controller has the same small buffer and is read all the time.
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = make_config(listen=[endpoint])
    config.insert_json5("transport/link/tcp/so_sndbuf", "131072")
    server = open_session(config)
    service = PlannerService(ROBOT, server, motion=motion, status_period=0.2).start()
    sessions = [server]
    stalled = subprocess.Popen(
        [sys.executable, "-c", _STALLED, endpoint, f"{service.prefix}/setpoints", "4096"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert stalled.stdout.readline().strip() == "ready"
        stalled.send_signal(signal.SIGSTOP)  # it stops reading its socket
        sessions += [open_session(make_config(connect=[endpoint])) for _ in range(2)]
        with ControllerSim(ROBOT, sessions[1], prefix=service.prefix) as sim, _StallWitness() as witness:
            client = PlannerClient(sessions[2], service.prefix)
            client.wait_for_controller()
            before = sim.setpoints_received
            for k in range(3):
                reply = client.reach(GOALS[(k + 1) % 4], execute=True)
                assert reply["status"] == "solved", reply["message"]
                if k == 0:  # the rate is counted from the stream's first setpoint (not from the first plan)
                    _wait(lambda b=before: sim.setpoints_received > b, what="the first setpoint")
                    t0, before, stalled_before = time.perf_counter(), sim.setpoints_received, witness.stalled
                # (the next goal preempts well before the end: planning it on a loaded machine must not leave the
                # stream idle, which would count as a slower stream)
                time.sleep(0.5 * reply["trajectory"]["duration"])
            span = time.perf_counter() - t0
            received = sim.setpoints_received - before
            kept_off = witness.stalled - stalled_before
            # the rate over the time this process could run: a machine that gives its cores to other work for a
            # while slows every thread (the stream resumes at its rate, it does not burst), a blocked put only
            # the streaming thread
            assert kept_off < 0.5 * span, (kept_off, span)
            rate = received / (span - kept_off)
            assert rate > 0.97 * service.rate_hz, (rate, received, span, kept_off)
            # (a starved machine may drop a few at this in-process subscriber too: congestion control "drop")
            assert sim.lost_setpoints <= 0.01 * sim.setpoints_received, sim.lost_setpoints
    finally:
        stalled.kill()
        stalled.wait(10)
        service.close()
        for session in sessions:
            session.close()


_STALLED = """
import json, sys, time, zenoh
conf = zenoh.Config()
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
if len(sys.argv) > 3:
    conf.insert_json5("transport/link/tcp/so_rcvbuf", sys.argv[3])
session = zenoh.open(conf)
subscriber = session.declare_subscriber(sys.argv[2], lambda sample: None)
print("ready", flush=True)
while True:
    time.sleep(1)
"""
