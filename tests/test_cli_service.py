"""The transport commands as a user runs them: separate processes on loopback."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from service.demo import free_port

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "service.cli"]


def _run(args, timeout=60):
    return subprocess.run(CLI + args, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def server():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [*CLI, "serve", "--model", "air-octor", "--listen", endpoint],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while True:
        probe = _run(["request", "status", "--model", "air-octor", "--connect", endpoint, "--timeout", "1"])
        if probe.returncode == 0:
            break
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "service did not come up"
        time.sleep(0.2)
    yield proc, endpoint
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_serve_request_and_clean_shutdown(server):
    proc, endpoint = server
    status = json.loads(_run(["request", "status", "--connect", endpoint]).stdout)
    assert status["robot"] == "air-octor" and status["state"] == "idle"
    out = _run(["request", "reach", "--connect", endpoint, "--x", "0.05", "--y", "0.02", "--z", "0.75", "--json"])
    reply = json.loads(out.stdout)
    assert out.returncode == 0, out.stderr
    assert reply["status"] == "solved" and reply["position_error"] < 1e-4
    far = _run(["request", "reach", "--connect", endpoint, "--x", "5", "--y", "0", "--z", "0"])
    assert far.returncode == 1 and "unreachable" in far.stdout
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 0


def test_request_without_service_times_out_cleanly():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = _run(["request", "status", "--connect", endpoint, "--timeout", "0.5"])
    assert out.returncode == 1
    assert "no reply" in out.stdout


def test_serve_rejects_bad_options():
    out = _run(["serve", "--model", "no-such-robot"])
    assert out.returncode == 2
    assert "no such model file" in out.stderr
    out = _run(["serve", "--rate", "0", "--listen", f"tcp/127.0.0.1:{free_port()}"])
    assert out.returncode == 2
    assert "rate_hz" in out.stderr
    out = subprocess.run(
        [*CLI, "serve", "--zenoh-config", "/nonexistent.json5"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 2
    assert "/nonexistent.json5" in out.stderr
