"""Benchmark: teleop over zenoh, per model: how soon a command moves the stream, and how much of the commanded
motion the tip delivers.

Run from the repository root::

    python bench/teleop.py [--models air-octor tendon-3s octarm] [--commands 20]

For each model, a planner service and a simulated controller on loopback (zenoh peers, multicast scouting off)
and an operator client that sends commands at 50 Hz, as a joystick does:

- **latency from rest**: with the stream at rest, one command (position mode on the distal section at a random
  deflection, then tip mode at a random velocity), timed from the put to the first setpoint that follows it;
  the stick is then let go and the dead-man brakes the trunk. ``--commands`` of each.
- **tip lines**: from the straight pose, full deflection for 1 s along +x, +y, -x and -y: the tip's distance
  against ``TIP_SPEED`` x the time the stick was held, and the angle from the stick.
- **tip circle**: half deflection round a horizontal circle in 4 s: the tip's path against the commanded one,
  and the largest z drift.

Reported per model: median and p99 latency (ms and control ticks), and the achieved / commanded ratios.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
from machine import machine_footer, start_run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner.teleop import TIP_SPEED
from service.cli.demo import free_port
from service.node.server import PlannerService
from service.protocol import messages
from service.protocol.client import PlannerClient
from service.protocol.transport import make_config, open_session
from service.sim.controller import ControllerSim

RATE = 500.0


class Stream:
    """Every setpoint received: (arrival time, cable lengths)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items: list[tuple[float, np.ndarray]] = []

    def __call__(self, sample):
        now = time.perf_counter()
        msg = messages.decode(sample.payload.to_bytes())
        with self.lock:
            self.items.append((now, np.array(msg["cable_lengths"])))

    def __len__(self):
        with self.lock:
            return len(self.items)

    def since(self, n):
        with self.lock:
            return list(self.items[n:])


def _wait(condition, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError("the service did not get there in time")
        time.sleep(0.002)


class Operator:
    def __init__(self, pub, client, stream, model):
        self.pub, self.client, self.stream, self.model = pub, client, stream, model

    def send(self, message):
        self.pub.put(json.dumps(message).encode())

    def idle(self):
        _wait(lambda: self.client.status()["state"] == "idle" and not self.client.status()["teleop"]["active"])

    def hold(self, message, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.send(message)
            time.sleep(0.02)

    def straighten(self):
        self.idle()
        for section in range(self.model.n_sections, 0, -1):
            message = {"mode": "position", "section": section, "x": 0.0, "y": 0.0}
            self.hold(message, 0.1)
            deadline = time.monotonic() + 20.0
            while (self.client.status()["teleop"]["tracking"] or {}).get("status") != "arrived":
                if time.monotonic() > deadline:
                    raise TimeoutError("the trunk did not straighten")
                self.hold(message, 0.05)
        self.idle()

    def tip(self, cables):
        lengths = planner.untangle(self.model, cables)
        return planner.tip_position(self.model, planner.configs_from_section_lengths(self.model, lengths))

    def latency(self, message) -> float:
        self.idle()
        n = len(self.stream)
        t0 = time.perf_counter()
        self.send(message)
        _wait(lambda: len(self.stream) > n, timeout=5.0)
        first = self.stream.since(n)[0][0]
        self.hold(message, 0.05)
        return first - t0

    def tip_motion(self, velocity_at, seconds):
        """Tip commands for ``seconds`` then the stick let go: (tips of every setpoint, seconds held)."""
        self.straighten()
        n = len(self.stream)
        t0 = time.monotonic()
        while (t := time.monotonic() - t0) < seconds:
            x, y, z = velocity_at(t)
            self.send({"mode": "tip", "x": x, "y": y, "z": z})
            time.sleep(0.02)
        held = time.monotonic() - t0
        for _ in range(5):
            self.send({"mode": "tip", "x": 0.0, "y": 0.0, "z": 0.0})
            time.sleep(0.02)
        self.idle()
        return np.array([self.tip(c) for _, c in self.stream.since(n)]), held


def run_model(name: str, commands: int, rng) -> dict:
    model = planner.load_model(name)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions = [open_session(make_config(listen=[endpoint]))] + [
        open_session(make_config(connect=[endpoint])) for _ in range(2)
    ]
    service = PlannerService(model, sessions[0], rate_hz=RATE, deadman=0.3).start()
    sim = ControllerSim(model, sessions[1], prefix=service.prefix).start()
    stream = Stream()
    sub = sessions[2].declare_subscriber(f"{service.prefix}/setpoints", stream)
    pub = sessions[2].declare_publisher(f"{service.prefix}/teleop")
    client = PlannerClient(sessions[2], service.prefix, timeout=20.0)
    client.wait_for_controller()
    op = Operator(pub, client, stream, model)
    out = {"model": name}
    try:
        op.straighten()
        position, tip = [], []
        for _ in range(commands):
            r, a = 0.2 + 0.6 * rng.random(), rng.uniform(-math.pi, math.pi)
            message = {"mode": "position", "section": model.n_sections, "x": r * math.cos(a), "y": r * math.sin(a)}
            position.append(op.latency(message))
        op.straighten()
        for _ in range(commands):
            v = rng.normal(size=3)
            v *= 0.5 / np.linalg.norm(v)
            tip.append(op.latency({"mode": "tip", "x": float(v[0]), "y": float(v[1]), "z": float(v[2])}))
        out["position"], out["tip"] = np.array(position), np.array(tip)
        lines = []
        for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1)):
            tips, held = op.tip_motion(lambda t, dx=dx, dy=dy: (dx, dy, 0.0), 1.0)
            moved = tips[-1] - tips[0]
            distance = float(np.linalg.norm(moved))
            angle = math.degrees(math.acos(np.clip((moved[0] * dx + moved[1] * dy) / max(distance, 1e-12), -1, 1)))
            lines.append((distance / (TIP_SPEED * held), angle))
        out["lines"] = lines
        seconds = 4.0
        tips, held = op.tip_motion(
            lambda t: (0.5 * math.cos(2 * math.pi * t / seconds), 0.5 * math.sin(2 * math.pi * t / seconds), 0.0),
            seconds,
        )
        path = float(np.linalg.norm(np.diff(tips, axis=0), axis=1).sum())
        out["circle"] = (path / (0.5 * TIP_SPEED * held), float(np.abs(tips[:, 2] - tips[0, 2]).max()))
    finally:
        sub.undeclare()
        sim.close()
        service.close()
        for s in sessions:
            s.close()
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["air-octor", "tendon-3s", "octarm"], help="models to run")
    parser.add_argument("--commands", type=int, default=20, help="commands from rest per mode and model (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)
    started = start_run(argv)
    if args.commands < 1:
        parser.error(f"--commands: at least 1, got {args.commands}")
    rng = np.random.default_rng(args.seed)
    results = [run_model(name, args.commands, rng) for name in args.models]
    print(f"teleop benchmark: {args.commands} commands from rest per mode, control rate {RATE:g} Hz\n")
    tick = 1e3 / RATE
    print("| model | from rest to the wire, position mode: median / p99 [ms] | tip mode [ms] |")
    print("|---|---:|---:|")
    for r in results:
        p, t = r["position"] * 1e3, r["tip"] * 1e3
        print(
            f"| {r['model']} | {np.median(p):.1f} / {np.percentile(p, 99):.1f} ({np.median(p) / tick:.1f} ticks) "
            f"| {np.median(t):.1f} / {np.percentile(t, 99):.1f} ({np.median(t) / tick:.1f} ticks) |"
        )
    print(
        "\n| model | 1 s full stick: distance / commanded (+x, +y, -x, -y) | worst angle [deg] "
        "| circle at half stick: path / commanded | z drift [mm] |"
    )
    print("|---|---|---:|---:|---:|")
    for r in results:
        ratios = ", ".join(f"{x:.3f}" for x, _ in r["lines"])
        worst = max(a for _, a in r["lines"])
        circle, drift = r["circle"]
        print(f"| {r['model']} | {ratios} | {worst:.2f} | {circle:.3f} | {drift * 1e3:.3f} |")
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
