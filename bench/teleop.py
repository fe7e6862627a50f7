"""Benchmark: how fast an operator command reaches the setpoint stream, against a goal request.

Run from the repository root::

    python bench/teleop.py [--commands 300] [--model air-octor] [--rate 50]

A planner service and a simulated controller on loopback (zenoh peers, multicast scouting off). An
operator client sends position-mode commands at ``--rate`` Hz, the stick moving to a new random point
of the unit disc each time (a worst case: every command is a new target), and records when the first
setpoint of the trajectory that follows it arrives; then as many tip-mode commands (a random tip
velocity in the unit ball each time: one warm reach solve of the whole trunk per command). Side by
side, in the same run: the same number of
reach goal requests with ``execute`` (the tip of a random feasible shape above the base plane), timed
from the request to the first setpoint of its trajectory. Reported: median and p99 latency, and the
largest setpoint step (it must stay within the velocity limit times the tick).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner.sampling import random_feasible_configs
from service import messages
from service.client import PlannerClient
from service.controller_sim import ControllerSim
from service.demo import free_port
from service.server import PlannerService
from service.transport import make_config, open_session


class FirstSetpoints:
    """Arrival time of the first setpoint of every trajectory id."""

    def __init__(self):
        self.lock = threading.Lock()
        self.first: dict[str, float] = {}
        self.last = None
        self.largest_step = 0.0

    def __call__(self, sample):
        now = time.perf_counter()
        msg = messages.decode(sample.payload.to_bytes())
        cables = np.array(msg["cable_lengths"])
        with self.lock:
            self.first.setdefault(msg["trajectory"], now)
            if self.last is not None and msg["seq"] == self.last[0] + 1:
                self.largest_step = max(self.largest_step, float(np.abs(cables - self.last[1]).max()))
            self.last = (msg["seq"], cables)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commands", type=int, default=300, help="operator commands and goal requests (default 300)")
    parser.add_argument("--model", default="air-octor", help="model (default air-octor)")
    parser.add_argument("--rate", type=float, default=50.0, help="operator commands per second (default 50)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)
    model = planner.load_model(args.model)
    robot = planner.Robot(model)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions = [open_session(make_config(listen=[endpoint]))] + [
        open_session(make_config(connect=[endpoint])) for _ in range(2)
    ]
    service = PlannerService(model, sessions[0], rate_hz=500.0).start()
    sim = ControllerSim(model, sessions[1], prefix=service.prefix).start()
    seen = FirstSetpoints()
    sub = sessions[2].declare_subscriber(f"{service.prefix}/setpoints", seen)
    pub = sessions[2].declare_publisher(f"{service.prefix}/teleop")
    client = PlannerClient(sessions[2], service.prefix, timeout=20.0)
    client.wait_for_controller()
    rng = np.random.default_rng(args.seed)
    try:

        def timed(message) -> float | None:
            """Send one command; seconds to the first setpoint of the trajectory that follows it."""
            before = set(seen.first)
            t0 = time.perf_counter()
            pub.put(json.dumps(message).encode())
            deadline = t0 + 1.0 / args.rate
            new = None
            while time.perf_counter() < deadline + 0.5 and new is None:
                with seen.lock:
                    fresh = [k for k in seen.first if k not in before and k.startswith("teleop")]
                    new = seen.first[fresh[0]] if fresh else None
                time.sleep(0.0005)
            time.sleep(max(0.0, deadline - time.perf_counter()))
            return None if new is None else new - t0

        teleop, tip = [], []
        for _ in range(args.commands):
            r, a = math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
            latency = timed({"mode": "position", "section": 2, "x": r * math.cos(a), "y": r * math.sin(a)})
            if latency is not None:
                teleop.append(latency)
        time.sleep(1.0)  # the dead-man brakes the last one
        for _ in range(args.commands):
            v = rng.normal(size=3)
            v *= rng.random() ** (1 / 3) / np.linalg.norm(v)
            latency = timed({"mode": "tip", "x": float(v[0]), "y": float(v[1]), "z": float(v[2])})
            if latency is not None:
                tip.append(latency)
        time.sleep(1.0)  # the dead-man brakes the last one
        env = planner.Environment()
        configs = random_feasible_configs(robot, 20 * args.commands, rng)
        configs = configs[planner.environment.least_clearances(robot, env, configs) >= 0][: args.commands]
        goals = []
        for config in configs:
            target = planner.tip_position(robot, config)
            t0 = time.perf_counter()
            reply = client.reach(target, execute=True)
            if reply["trajectory"] is None:
                continue
            while reply["id"] not in seen.first and time.perf_counter() < t0 + 5.0:
                time.sleep(0.0005)
            if reply["id"] in seen.first:
                goals.append(seen.first[reply["id"]] - t0)
    finally:
        sub.undeclare()
        sim.close()
        service.close()
        for s in sessions:
            s.close()
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(
        f"teleop benchmark: {args.model}, {args.commands} commands at {args.rate:g} Hz and as many goal requests; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n"
    )
    print("| input | answered | to the first setpoint: median [ms] | p99 [ms] |")
    print("|---|---:|---:|---:|")
    rows = (
        ("operator command (teleop, position mode)", teleop),
        ("operator command (teleop, tip mode)", tip),
        ("goal request (reach, execute)", goals),
    )
    for label, values in rows:
        v = np.array(values) * 1e3
        print(f"| {label} | {len(v)} | {np.median(v):.1f} | {np.percentile(v, 99):.1f} |")
    limit = max(s.velocity_max for s in model.sections) / 500.0
    print(f"\nlargest setpoint step: {seen.largest_step * 1e3:.4f} mm (the velocity limit allows {limit * 1e3:.4f} mm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
