"""The transport commands as a user runs them: separate processes on loopback."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from service.cli.demo import free_port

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
    status = json.loads(_run(["request", "status", "--connect", endpoint, "--json"]).stdout)
    assert status["robot"] == "air-octor" and status["state"] == "idle" and status["session"]
    text = _run(["request", "status", "--connect", endpoint])
    assert text.returncode == 0 and "air-octor: idle" in text.stdout and "counters" in text.stdout
    out = _run(["request", "reach", "--connect", endpoint, "--x", "0.05", "--y", "0.02", "--z", "0.75", "--json"])
    reply = json.loads(out.stdout)
    assert out.returncode == 0, out.stderr
    assert reply["status"] == "solved" and reply["position_error"] < 1e-4
    far = _run(["request", "reach", "--connect", endpoint, "--x", "5", "--y", "0", "--z", "0"])
    assert far.returncode == 1 and "unreachable" in far.stdout
    stop = _run(["request", "stop", "--connect", endpoint])
    assert stop.returncode == 0 and "stopped" in stop.stdout and "already at rest" in stop.stdout
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 0
    log = proc.stderr.read()
    ready = [line for line in log.splitlines() if "ready" in line]
    assert len(ready) == 1 and " INFO " in ready[0] and endpoint in ready[0], log


def test_request_needs_every_coordinate_and_no_foreign_options():
    """A missing coordinate would default to 0 and bend the trunk down to the base plane: refused."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    for argv, words in (
        (["request", "reach", "--x", "0.2"], "the following arguments are required: --y, --z"),
        (["request", "status", "--x", "5"], "unrecognized arguments: --x 5"),
        (["request"], "ACTION"),
    ):
        out = _run([*argv, "--connect", endpoint])
        assert out.returncode == 2, out
        assert "usage: continuum request" in out.stderr and words in out.stderr, out.stderr


def test_request_without_service_says_so_and_how_long_it_waited():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    out = _run(["request", "status", "--robot", "air-octor", "--connect", endpoint, "--timeout", "0.5"])
    assert out.returncode == 1 and out.stdout == ""
    assert "no planner service on continuum/air-octor" in out.stderr and "liveliness" in out.stderr
    assert " s)" in out.stderr  # the real wait is reported
    out = _run(["request", "status", "--connect", endpoint, "--timeout", "0.5"])  # no robot named: any service
    assert out.returncode == 1 and out.stdout == ""
    assert "no planner service on continuum/* (looked for any" in out.stderr and " s)" in out.stderr
    assert time.monotonic() - t0 < 30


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


def test_output_to_a_closed_pipe_ends_quietly():
    """``continuum reach ... --json | head -5``: no BrokenPipeError traceback."""
    shell = (
        f"{sys.executable} -m service.cli reach --model octarm --x 0.1 --y 0 --z 0.9 --json | head -2; "
        f"{sys.executable} -m service.cli models --json | head -1"
    )
    out = subprocess.run(["bash", "-c", shell], capture_output=True, text=True, timeout=120)
    assert "Traceback" not in out.stderr and "BrokenPipe" not in out.stderr, out.stderr
    assert out.stdout.count("\n") == 3


def test_ctrl_c_says_what_was_stopped():
    """Ctrl-C while the demo builds its planners (CasADi calls back into Python then) stops it."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [*CLI, "demo", "--plot", ""], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    assert proc.stdout.readline().startswith("continuum demo: robot")  # it has begun to build the service
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == "continuum demo: interrupted; nothing was written"
    assert "Traceback" not in err


def test_the_example_controller_client_follows_a_plan(server):
    """examples/controller_client.py, as a user would run it against `continuum serve`."""
    from pathlib import Path

    _, endpoint = server
    example = Path(__file__).resolve().parent.parent / "examples" / "controller_client.py"
    controller = subprocess.Popen(
        [sys.executable, str(example), "--connect", endpoint, "--seconds", "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )

    def query_status():
        out = _run(["request", "status", "--connect", endpoint, "--json"])
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    try:
        first = controller.stdout.readline()  # "controller <id>: publishing the state on <prefix>/state at 100 Hz"
        assert first.endswith("/state at 100 Hz\n"), first
        # Before any setpoint: the service follows it and its measured state is fresh.
        deadline = time.monotonic() + 60
        while (before := query_status())["measured_state_age"] is None:
            assert controller.poll() is None, controller.stderr.read()
            assert time.monotonic() < deadline, "no state from the example controller reached the service"
        assert before["counters"]["published"] == 0, "a setpoint was sent: this is not the state before any"
        assert before["controller"] is not None and before["state_fault"] is None
        assert before["measured_state_age"] < 0.5, before
        out = _run(["request", "reach", "--connect", endpoint, "--x", "0.1", "--y", "0.05", "--z", "0.75", "--execute"])
        assert out.returncode == 0, out.stdout + out.stderr
        lines = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = controller.stdout.readline()
            lines.append(line)
            if line.startswith("done"):
                break
        assert any(line.startswith("following service session") for line in lines), lines
        done = lines[-1]
        # (setpoints go out with congestion control DROP: a starved subscriber may lose a few, at most 1 %)
        lost = re.search(r"at seq (\d+) \((\d+) lost\)", done)
        assert done.startswith("done ") and lost and int(lost.group(2)) <= 0.01 * int(lost.group(1)) + 1, lines
        status = status_after = query_status()
        assert status["counters"]["state"] > 0 and status["measured_state_age"] < 0.5  # it reports its state
        assert status["counters"]["bad_state"] == 0
        while status_after["counters"]["state"] <= status["counters"]["state"] + 10:  # and keeps doing so
            assert time.monotonic() < deadline + 30, "the example controller stopped publishing its state"
            status_after = query_status()
        assert status_after["measured_state_age"] < 0.5 and status_after["controller"] == before["controller"]
    finally:
        controller.send_signal(signal.SIGINT)
        try:  # (draining its pipes: a controller blocked on a full stdout pipe cannot exit)
            _, err = controller.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            controller.kill()
            controller.communicate()
            raise
    assert controller.returncode == 0, err


def test_ctrl_c_during_offline_planning_says_nothing_was_written(tmp_path):
    import numpy as np

    import planner
    from oracles import environment_clearance_oracle, sample_configs

    robot = planner.load_robot("air-octor")
    configs = sample_configs(robot, np.random.default_rng(60), 1500)
    above = [c for c in configs if environment_clearance_oracle(robot, planner.Environment(), c, 30) > 0.005]
    tips = planner.tip_position(robot, np.array(above))  # reachable over the base plane: planning goes on
    goals = tmp_path / "many.toml"
    goals.write_text("".join(f"[[goals]]\nposition = {[float(v) for v in tip]}\n" for tip in tips))
    csv, png = tmp_path / "out.csv", tmp_path / "out.png"
    proc = subprocess.Popen(
        [*CLI, "-v", "trajectory", "--model", "air-octor", "--goals", str(goals), "-o", str(csv), "--plot", str(png)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines, solving = [], threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line)
            if " solved: tip error" in line:  # (-v: a line per goal reach-planned) it is planning the goals now
                solving.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    assert solving.wait(timeout=120), "".join(lines[-20:])
    assert proc.poll() is None, "planning finished before the interrupt; give it more goals"
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    reader.join(timeout=10)
    err = "".join(lines)
    assert err.strip().splitlines()[-1] == (
        f"continuum trajectory: interrupted while reach-planning the goals; nothing was written; "
        f"not written: {csv}, {png}"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["many.toml"]
