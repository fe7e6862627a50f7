"""The shipped secure deployment (examples/secure) over real zenoh sessions on 127.0.0.1.

Mutual TLS and the service's access control (deny by default), with certificates made here: one CA signs the
service's, the controller's, an operator's, the map publisher's and an intruder's (valid, but its common name
is in none of the service's lists). Each shipped file is loaded as ``continuum`` loads it; only its
certificate paths and its port are replaced. A status query is the barrier of every negative check: its reply
comes back on the same link after everything the peer sent before it, so what the service's counters show
then is all that reached it.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import time
from pathlib import Path

import numpy as np
import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

import planner
from planner.errors import InvalidInputError
from service.cli.demo import demo_configs, free_port
from service.node.server import PlannerService
from service.protocol import messages
from service.protocol.client import EnvironmentPublisher, PlannerClient
from service.protocol.transport import live_tokens, make_config, open_session, service_token
from service.sim.controller import ControllerSim

pytestmark = pytest.mark.integration

SECURE = Path(__file__).resolve().parent.parent / "examples" / "secure"
ROBOT = planner.load_robot("air-octor")
GOAL = [float(v) for v in planner.tip_position(ROBOT, demo_configs(ROBOT)[0])]
NAMES = ("service", "controller", "operator", "mapper", "intruder")


def _wait(predicate, timeout=20.0, step=0.02, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(step)


def _name(common_name: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])


def make_certificates(folder: Path, names, *, ca_name: str = "continuum test CA") -> Path:
    """Write ``ca.pem`` and, for each name, ``<name>.pem`` and ``<name>.key`` (its CN, for 127.0.0.1 and localhost)."""
    folder.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.UTC)
    valid = {
        "not_valid_before": now - datetime.timedelta(minutes=5),
        "not_valid_after": now + datetime.timedelta(days=1),
    }
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder(subject_name=_name(ca_name), issuer_name=_name(ca_name), **valid)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                key_cert_sign=True,
                crl_sign=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    (folder / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    hosts = x509.SubjectAlternativeName([x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))])
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder(subject_name=_name(name), issuer_name=ca.subject, **valid)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .add_extension(hosts, critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256())
        )
        (folder / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        (folder / f"{name}.key").write_bytes(
            key.private_bytes(
                serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
            )
        )
    return folder


def secure_config(file: str, certs: Path, name: str, endpoint: str, ca: Path | None = None):
    """A shipped configuration with ``name``'s certificate from ``certs`` and ``endpoint`` instead of port 7447."""
    conf = make_config(config_file=str(SECURE / file))
    side = "listen" if file == "service.json5" else "connect"
    for key, value in (
        ("transport/link/tls/root_ca_certificate", ca or certs / "ca.pem"),
        (f"transport/link/tls/{side}_certificate", certs / f"{name}.pem"),
        (f"transport/link/tls/{side}_private_key", certs / f"{name}.key"),
    ):
        conf.insert_json5(key, json.dumps(str(value)))
    conf.insert_json5(f"{side}/endpoints", json.dumps([endpoint]))
    return conf


def _status(session, prefix: str) -> dict:
    """Query the status through ``session``: the reply comes after everything ``session`` sent before."""
    replies = []

    def answered():
        replies.extend(r for r in session.get(f"{prefix}/status", timeout=5.0) if r.ok is not None)
        return replies

    _wait(answered, what="a status reply")
    assert len(replies) == 1
    return messages.decode(replies[0].ok.payload.to_bytes())


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    return make_certificates(tmp_path_factory.mktemp("certs"), NAMES)


@pytest.fixture(scope="module")
def motion():
    return planner.MotionPlanner(ROBOT)


@pytest.fixture
def rig(certs, motion):
    """The service with the shipped service.json5 on a free port, and a factory of peers connected to it."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    server = open_session(secure_config("service.json5", certs, "service", endpoint))
    opened = []

    def connect(file: str, name: str):
        session = open_session(secure_config(file, certs, name, endpoint))
        opened.append(session)
        return session

    service = PlannerService(ROBOT, server, motion=motion, status_period=0.2).start()
    services = [service]
    yield {"service": service, "server": server, "connect": connect, "services": services}
    for s in services:
        s.close()
    for session in (*opened, server):
        session.close()


def test_an_unlisted_peer_reads_the_status_and_commands_nothing_the_operator_does(rig):
    service, connect = rig["service"], rig["connect"]
    prefix = service.prefix
    # A valid certificate whose common name is in no list of the service's, with an operator's file.
    intruder = connect("operator.json5", "intruder")
    heard, streamed = [], []
    intruder.declare_subscriber(f"{prefix}/status", heard.append)
    intruder.declare_subscriber(f"{prefix}/setpoints", streamed.append)

    # What everyone authenticated may do: read the status, see the service's token.
    assert _status(intruder, prefix)["robot"] == ROBOT.name
    _wait(lambda: heard, what="a status message on the intruder's subscription")
    assert live_tokens(intruder, f"{prefix}/alive/*") == [service_token(prefix, service.session_id)]

    # No controller yet: a state, a teleop command or a map that got in would show (the token: at the end).
    for t in range(5):
        intruder.put(f"{prefix}/state", messages.state_message("intruder", 0.01 * t, ROBOT.straight_cables))
    intruder.put(f"{prefix}/teleop", messages.encode({"mode": "tip", "x": 1.0, "y": 0.0, "z": 0.0}))
    sphere = {"obstacles": [{"type": "sphere", "center": [0.2, 0.0, 0.5], "radius": 0.05}]}
    intruder.put(f"{prefix}/environment", messages.encode(sphere))
    token = intruder.liveliness().declare_token(f"{prefix}/controller/alive/intruder")
    status = _status(intruder, prefix)
    counters = status["counters"]
    assert (counters["state"], counters["bad_state"], counters["foreign_state"]) == (0, 0, 0)
    assert status["measured_state_age"] is None
    assert (status["counters"]["teleop"], status["counters"]["bad_teleop"]) == (0, 0)
    assert (status["counters"]["environment"], status["environment"]["source"]) == (0, "model")

    # The controller's state and token get in.
    sim = ControllerSim(ROBOT, connect("controller.json5", "controller")).start()
    try:
        _wait(lambda: service.intake.counters()["state"] > 0, what="the controller's state at the service")
        _wait(lambda: service.status()["controller"], what="the controller's token at the service")
        rest = sim.position

        # The intruder's execute request: no plan; its teleop: the trunk does not move; nothing is streamed.
        request = {"id": "intruder-1", "kind": "reach", "goal": {"position": GOAL}, "execute": True}
        assert [r for r in intruder.get(f"{prefix}/plan", payload=messages.encode(request), timeout=5.0)] == []
        for _ in range(5):
            intruder.put(f"{prefix}/teleop", messages.encode({"mode": "tip", "x": 1.0, "y": 0.0, "z": 0.0}))
        status = _status(intruder, prefix)
        counted = {key: status["counters"][key] for key in ("requests", "teleop", "published")}
        assert counted == {"requests": 0, "teleop": 0, "published": 0}
        assert service.worker.queue.empty() and status["state"] == "idle" and status["trajectory"] is None
        assert sim.setpoints_received == 0 and np.array_equal(sim.position, rest)

        # The listed operator's execute request is solved and streamed to the controller.
        operator = PlannerClient(connect("operator.json5", "operator"), prefix, timeout=20.0)
        reply = operator.reach(GOAL, execute=True, request_id="operator-1")
        assert reply["status"] == "solved" and reply["trajectory"]["id"] == "operator-1", reply
        _wait(lambda: sim.setpoints_received >= 20, what="the operator's trajectory at the controller")
        _wait(lambda: not np.array_equal(sim.position, rest), what="the trunk to move")
        assert sim.sessions_seen == [service.session_id]
        status = _status(intruder, prefix)
        assert status["counters"]["requests"] == 1 and status["counters"]["published"] > 0
        assert status["trajectory"] == "operator-1"
        assert streamed == []  # the intruder's subscription to the setpoints got none of the stream
        controllers = live_tokens(rig["server"], f"{prefix}/controller/alive/**")  # the tokens the service knows
        assert controllers and not any(key.endswith("/intruder") for key in controllers), controllers
    finally:
        sim.close()
        token.undeclare()


def test_a_peer_without_a_certificate_the_ca_signed_cannot_connect(certs, tmp_path):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    server = open_session(secure_config("service.json5", certs, "service", endpoint))
    foreign = make_certificates(tmp_path / "foreign", ["operator"], ca_name="another CA")

    def attempt(certificate_from: Path, **tls):
        conf = secure_config("viewer.json5", certificate_from, "operator", endpoint, ca=certs / "ca.pem")
        conf.insert_json5("connect/exit_on_failure", "true")  # fail at once instead of retrying in the background
        conf.insert_json5("connect/timeout_ms", "0")
        for key, value in tls.items():
            conf.insert_json5(f"transport/link/tls/{key}", json.dumps(value))
        return open_session(conf)

    try:
        with pytest.raises(InvalidInputError, match="CertificateRequired"):
            attempt(certs, connect_certificate=None, connect_private_key=None, enable_mtls=False)
        with pytest.raises(InvalidInputError, match="cannot open zenoh session"):
            attempt(foreign)  # a certificate another CA signed
        plain = make_config(connect=[endpoint.replace("tls/", "tcp/")])
        plain.insert_json5("connect/exit_on_failure", "true")
        plain.insert_json5("connect/timeout_ms", "0")
        with pytest.raises(InvalidInputError, match="cannot open zenoh session"):
            open_session(plain)  # no TLS at all
        assert list(server.info.peers_zid()) == []
        peer = attempt(certs)  # the same peer with its certificate connects
        try:
            assert list(peer.info.peers_zid()) == [server.info.zid()]
        finally:
            peer.close()
    finally:
        server.close()


def test_the_map_publisher_sets_the_map_and_a_restarted_service_fetches_it(rig, motion):
    service, connect = rig["service"], rig["connect"]
    prefix = service.prefix
    sphere = planner.Environment.from_dict(
        {"obstacles": [{"type": "sphere", "center": [0.2, 0.0, 0.5], "radius": 0.05}]}
    )
    with EnvironmentPublisher(connect("mapper.json5", "mapper"), prefix, sphere):
        _wait(lambda: service.status()["environment"]["source"] == "topic", what="the mapper's map in force")
        assert service.status()["environment"]["obstacles"] == 1
        service.close()
        restarted = PlannerService(ROBOT, rig["server"], motion=motion, status_period=0.2).start()
        rig["services"].append(restarted)
        # At its start the service asked for the map in force, and the publisher answered (and again when it
        # saw the publisher's token).
        assert restarted.environment.counters()["environment"] >= 1
        assert restarted.status()["environment"]["source"] == "topic"
