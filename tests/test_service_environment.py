"""The environment over zenoh: the map in force, its freshness, per-request maps and bad messages.

Real sessions on 127.0.0.1 (multicast scouting off, explicit endpoints), real IPOPT and Ruckig. Returned
shapes are judged by the independent oracle of ``tests/oracles.py``.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import planner
from oracles import environment_clearance_oracle
from planner import Capsule, Environment, Sphere
from service.cli.demo import free_port
from service.node.server import PlannerService
from service.protocol.client import EnvironmentPublisher, PlannerClient
from service.protocol.transport import make_config, open_session
from service.sim.controller import ControllerSim

pytestmark = pytest.mark.integration

MODEL = "air-octor"
BALL = Sphere((0.15, 0.0, 0.45), 0.08, name="ball")
POLE = Capsule((0.25, -0.05, 0.3), (0.25, -0.05, 0.9), 0.03, name="pole")


def _wait(predicate, what: str, timeout: float = 10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def rig():
    model = planner.load_model(MODEL)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    server_session = open_session(make_config(listen=[endpoint]))
    client_session = open_session(make_config(connect=[endpoint]))
    sim_session = open_session(make_config(connect=[endpoint]))
    service = PlannerService(model, server_session, rate_hz=200.0, status_period=0.2).start()
    sim = ControllerSim(model, sim_session, prefix=service.prefix).start()
    client = PlannerClient(client_session, service.prefix, timeout=20.0)
    _wait(client.alive, "the service")
    yield {"model": model, "service": service, "client": client, "session": client_session, "endpoint": endpoint}
    sim.close()
    service.close()
    for s in (client_session, sim_session, server_session):
        s.close()


def test_the_model_environment_is_in_force_until_a_map_arrives(rig):
    status = rig["client"].status()
    assert status["environment"]["source"] == "model"
    assert status["environment"]["mount"] is True and status["environment"]["obstacles"] == 0
    below = rig["client"].reach([0.3, 0.1, -0.026])
    assert below["status"] == "unreachable" and "below the mount plane" in below["message"], below["message"]
    config = np.array(below["config"])
    assert environment_clearance_oracle(rig["model"], Environment(), config) >= 0.0


def test_malformed_maps_are_counted_and_never_replace_the_map_in_force(rig):
    service, session = rig["service"], rig["session"]
    before = service.status()
    pub = session.declare_publisher(f"{service.prefix}/environment")
    bad = [
        b"nope",
        b"[]",
        b'{"obstacles": [{"type": "cone"}]}',
        b'{"obstacles": [{"type": "sphere", "center": [0, 0, 1], "radius": -1}]}',
        b'{"obstacles": [{"type": "sphere", "center": [0, 0, NaN], "radius": 1}]}',
        b'{"obstacles": [{"type": "sphere", "center": [0, 0, 0.02], "radius": 0.05}]}',  # covers the base
        b'{"margin": 1' + b"0" * 5000 + b"}",
        b'{"mount": {"point": [0, 0, 1], "normal": [0, 0, 1]}}',  # the base below the mount
    ]
    for payload in bad:
        pub.put(payload)
    want = before["counters"]["bad_environment"] + len(bad)
    _wait(lambda: service.status()["counters"]["bad_environment"] == want, "the bad maps to be counted")
    pub.undeclare()
    after = service.status()
    assert after["environment"] == {**before["environment"], "age": after["environment"]["age"]}
    assert after["counters"]["environment"] == before["counters"]["environment"]
    assert rig["client"].status()["state"] in ("idle", "executing")  # still serving


def test_a_published_map_is_used_while_its_publisher_lives_and_refused_when_stale(rig):
    client, session, model = rig["client"], rig["session"], rig["model"]
    with EnvironmentPublisher(session, rig["service"].prefix, Environment([BALL])):
        _wait(lambda: client.status()["environment"]["source"] == "topic", "the map")
        assert client.status()["environment"]["obstacles"] == 1
        inside = client.reach(BALL.center)
        assert inside["status"] == "unreachable", inside["message"]
        config = np.array(inside["config"])
        assert environment_clearance_oracle(model, Environment([BALL]), config) >= 0.0
        assert inside["environment_clearance"] >= 0.0
    _wait(lambda: client.status()["environment"]["source"] == "stale", "the map to go stale")
    stale = client.reach([0.3, 0.2, 0.6])
    assert stale["status"] == "unavailable" and "stale" in stale["message"], stale["message"]
    assert stale["config"] is None
    own = client.reach([0.3, 0.2, 0.6], environment=Environment())  # a request that brings its own map
    assert own["status"] == "solved", own["message"]
    # a new publisher makes the topic's map fresh again; the service fetched nothing it did not check
    with EnvironmentPublisher(session, rig["service"].prefix, Environment()):
        _wait(lambda: client.status()["environment"]["source"] == "topic", "the fresh map")
        assert client.reach([0.3, 0.2, 0.6])["status"] == "solved"


def test_a_request_with_its_own_map_goes_around_the_obstacle_and_streams(rig):
    client = rig["client"]
    with EnvironmentPublisher(rig["session"], rig["service"].prefix, Environment()):
        _wait(lambda: client.status()["environment"]["source"] == "topic", "the map")
        reply = client.reach([0.4, 0.0, 0.5], execute=True, environment=Environment([POLE]), request_id="around")
        assert reply["status"] == "solved", reply["message"]
        assert reply["via"] >= 1 and reply["trajectory"] is not None
        assert reply["environment_clearance"] >= 0.0
        # the route streams (about 10 s of motion: it is braked once it is seen under way)
        _wait(lambda: client.status()["trajectory"] == "around", "the route to stream")
        assert client.stop()["status"] == "stopped"
        _wait(lambda: client.status()["state"] == "idle", "the brake to end")
        bad = client.request_raw(
            b'{"id": "e1", "kind": "reach", "goal": {"position": [0.3, 0.2, 0.6]}, '
            b'"environment": {"obstacles": [{"type": "sphere", "center": [0, 0, 1]}]}}'
        )
        assert bad["status"] == "rejected" and "environment.obstacles[0]" in bad["message"]


def test_a_service_started_after_the_publisher_fetches_its_map():
    model = planner.load_model(MODEL)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    publisher_session = open_session(make_config(listen=[endpoint]))
    server_session = open_session(make_config(connect=[endpoint]))
    try:
        with EnvironmentPublisher(publisher_session, "continuum/late", Environment([BALL, POLE], margin=0.02)):
            with PlannerService(model, server_session, prefix="continuum/late", rate_hz=100.0) as service:
                _wait(lambda: service.status()["environment"]["source"] == "topic", "the fetched map")
                assert service.status()["environment"]["obstacles"] == 2
                assert service.status()["environment"]["margin"] == 0.02
    finally:
        server_session.close()
        publisher_session.close()
