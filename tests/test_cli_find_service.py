"""``continuum request``, ``teleop`` and ``environment publish`` without --robot, --model or --prefix: they find
the planner service from its liveliness token, refuse to guess between several, and say when there is none."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest

import planner
from service.cli.demo import free_port
from service.node.server import PlannerService
from service.protocol.client import PlannerClient
from service.protocol.transport import make_config, open_session

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "service.cli"]


def _wait(predicate, what: str, timeout: float = 20.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


class _Service:
    """A planner service for ``name`` in this process, listening on a free loopback port of its own."""

    def __init__(self, name: str):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = open_session(make_config(listen=[self.endpoint]))
        self.probe = open_session(make_config(connect=[self.endpoint]))
        self.service = PlannerService(planner.load_model(name), self.session, rate_hz=100.0, status_period=0.2)
        self.service.start()
        self.client = PlannerClient(self.probe, self.service.prefix, timeout=10.0)
        _wait(self.client.alive, f"the {name} service")

    def close(self):
        self.service.close()
        self.probe.close()
        self.session.close()


@pytest.fixture(scope="module")
def tendon():
    service = _Service("tendon-3s")
    yield service
    service.close()


def test_request_finds_the_one_service_and_says_which(tendon, capsys):
    from service.cli.main import main

    assert main(["request", "status", "--connect", tendon.endpoint]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("tendon-3s: idle")
    assert err == "continuum request: using the planner service on continuum/tendon-3s\n"
    assert main(["request", "status", "--connect", tendon.endpoint, "--robot", "tendon-3s"]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("tendon-3s: idle") and err == ""  # named: nothing to find, nothing said


def test_teleop_finds_the_one_service(tendon, tmp_path, capsys):
    from service.cli.main import main

    script = tmp_path / "stick.txt"
    script.write_text("0.0 0.0 0.0\n0.1 0.5 0.0\n0.2 0.9 0.1\n")
    before = tendon.client.status()["counters"]["teleop"]
    argv = ["teleop", "position", "--section", "2", "--script", str(script), "--connect", tendon.endpoint]
    assert main(argv) == 0
    assert capsys.readouterr().err == "continuum teleop: using the planner service on continuum/tendon-3s\n"
    _wait(lambda: tendon.client.status()["counters"]["teleop"] >= before + 3, "the commands at the tendon-3s service")


def test_environment_publish_finds_the_one_service(tendon, tmp_path):
    env = tmp_path / "env.toml"
    env.write_text('[[obstacles]]\ntype = "sphere"\ncenter = [0.3, 0.3, 0.3]\nradius = 0.05\n')
    proc = subprocess.Popen(
        [*CLI, "environment", "publish", str(env), "--connect", tendon.endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr.readline() == "continuum environment: using the planner service on continuum/tendon-3s\n"
        _wait(lambda: tendon.client.status()["environment"]["source"] == "topic", "the map at the tendon-3s service")
        assert tendon.client.status()["environment"]["obstacles"] == 1
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
    assert proc.returncode == 0
    _wait(lambda: tendon.client.status()["environment"]["source"] == "stale", "the map to go stale")


def test_several_services_are_not_guessed_between(tendon, capsys):
    from service.cli.main import main

    other = _Service("air-octor")
    try:
        both = ["--connect", tendon.endpoint, "--connect", other.endpoint]
        assert main(["request", "status", *both]) == 2
        out, err = capsys.readouterr()
        assert out == ""
        assert err == (
            "continuum request: error: 2 planner services are running (continuum/air-octor, continuum/tendon-3s); "
            "say which with --robot NAME (or --model) or --prefix PREFIX\n"
        )
        assert main(["request", "status", *both, "--robot", "air-octor"]) == 0
        assert capsys.readouterr().out.startswith("air-octor: idle")
        assert main(["request", "status", *both, "--prefix", "continuum/tendon-3s"]) == 0
        assert capsys.readouterr().out.startswith("tendon-3s: idle")
    finally:
        other.close()


def test_no_service_says_it_looked_for_any(capsys):
    from service.cli.main import main

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    expected = re.compile(
        r"continuum (request|teleop): no planner service on continuum/\* \(looked for any, as no --robot, --model or "
        r"--prefix was given: no liveliness token at continuum/\*/alive/\* after \d+\.\d s\): is `continuum serve` "
        r"running and connected to this endpoint\? A service on a prefix of its own needs --prefix\n"
    )
    assert main(["request", "status", "--connect", endpoint, "--timeout", "0.5"]) == 1
    out, err = capsys.readouterr()
    assert out == "" and expected.fullmatch(err), err
    assert main(["teleop", "tip", "--circle", "1", "--connect", endpoint]) == 1
    err = capsys.readouterr().err
    assert err.startswith("continuum teleop: no planner service on continuum/*") and expected.fullmatch(err), err
