"""Benchmark of the zenoh service: request latency and the setpoint stream.

Run: ``python bench/serve.py [--model air-octor] [--requests 300] [--rate 1000] [--duration 60]``

The service (``continuum serve``) and the simulated controller
(``continuum controller-sim``) run as their own processes, as in a deployment;
this process is the operator and the measuring subscriber. All three are zenoh
peers on 127.0.0.1.

1. Request-to-reply latency of plan-only reach requests over zenoh, side by side with the same goals solved by an
   in-process ``ReachPlanner`` (the baseline without transport).
2. The setpoint stream at ``--rate`` Hz for ``--duration`` s, kept busy by
   preempting the running trajectory with a new goal before it ends: achieved
   rate, inter-message jitter (|interval - period|) median/p99/max as seen by
   a subscriber in another process, and lost messages (gaps in ``seq``), side
   by side with a bare zenoh publisher in a Python sleep loop (same rate,
   same message size): the floor this machine and transport give.
3. Load: plan-only requests at ``--load-rate`` per second for ``--load-duration`` s, each with a
   ``--load-timeout`` s deadline (the client's own timeout, sent as the request's ``timeout``), a
   ``--load-below`` share of them under the mount plane (proved unreachable): how many are solved,
   unreachable, answered busy, dropped unsolved because they outlived their deadline, or never
   answered; the service's resident memory before and after.
4. Stops while the planner is busy: a motion executes, two plan-only grasps are sent, and a stop follows
   while they are planned (``--stops`` times): the stop's request-to-reply time and the control ticks
   from the last setpoint seen before it to the first braking setpoint.
5. Faults: the controller is killed (SIGKILL) in the middle of a trajectory and restarted: what the
   stream and the status do meanwhile, and where the restarted controller is served from.
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from machine import machine_footer, start_run
from tqdm import tqdm

import planner
from planner.clearance import least_clearances
from planner.kinematics import tip_position
from planner.reach import ReachPlanner, TipGoal, default_environment
from planner.sampling import random_feasible_configs
from service.cli.demo import demo_configs, free_port
from service.protocol import messages
from service.protocol.client import PlannerClient
from service.protocol.transport import default_prefix, make_config, open_session


def random_goals(model, count, rng):
    """Tip positions of random feasible shapes (lengths uniform in each box) that keep clear of the mount plane
    (a shape that dips below it cannot be driven, so its tip may be out of reach)."""
    mount = default_environment(model)
    goals = []
    while len(goals) < count:
        configs = random_feasible_configs(model, count, rng)
        goals += list(tip_position(model, configs[least_clearances(model, mount, configs) >= 0.0]))
    return goals[:count]


def pct(values, q):
    return float(np.percentile(values, q))


def stream_stats(arrivals, seqs, period) -> dict:
    """Rate, loss and jitter (|interval - period|) of one received stream."""
    a, s = np.array(arrivals), np.array(seqs)
    gaps = np.diff(s)
    jitter = np.abs(np.diff(a) - period) * 1e3
    elapsed = a[-1] - a[0]
    return {
        "elapsed": f"{elapsed:.1f}",
        "received": len(a),
        "rate": f"{(len(a) - 1) / elapsed:.1f}",
        "lost": int(np.sum(gaps[gaps > 1] - 1)),
        "reordered": int(np.sum(gaps < 1)),
        "jitter": f"{np.median(jitter):.3f} / {pct(jitter, 99):.3f} / {jitter.max():.3f}",
    }


def bare_publisher(endpoint: str, key: str, rate: float, duration: float, size: int) -> int:
    """The baseline stream: publish ``size``-byte messages with a seq at ``rate`` Hz."""
    session = open_session(make_config(listen=[endpoint]))
    pub = session.declare_publisher(key)
    time.sleep(2.0)  # let the subscriber connect
    period = 1.0 / rate
    next_tick = time.perf_counter()
    for seq in range(int(rate * duration)):
        body = messages.encode({"seq": seq, "pad": ""})
        pub.put(messages.encode({"seq": seq, "pad": "x" * max(0, size - len(body))}))
        next_tick += period
        delay = next_tick - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.2)
    session.close()
    return 0


def rss_mib(pid: int) -> float:
    """Resident memory of a process (MiB), from /proc."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def below_mount_goals(model, count, rng) -> list:
    """Goals under the base plane (the default mount): 2-30 cm below it, within the reach sideways."""
    xy = rng.uniform(-0.5, 0.5, (count, 2)) * model.reach
    return [np.array([x, y, -z]) for (x, y), z in zip(xy, rng.uniform(0.02, 0.3, count))]


def load_run(session, prefix, goals, rate, duration, timeout, pid) -> dict:
    """Open-loop plan-only requests at ``rate`` per second; counts every outcome."""
    outcomes, lock = {}, threading.Lock()

    def make_handler(rid):
        def handler(reply):
            if reply.ok is None:
                return
            msg = messages.decode(reply.ok.payload.to_bytes())
            text = msg.get("message") or ""
            kind = msg["status"]
            if kind == "rejected":
                kind = "busy" if text.startswith("busy") else "dropped" if text.startswith("dropped") else "rejected"
            with lock:
                outcomes[rid] = kind

        return handler

    before = rss_mib(pid)
    period = 1.0 / rate
    count = int(rate * duration)
    t0 = next_tick = time.perf_counter()
    for k in range(count):
        goal = [float(v) for v in goals[k % len(goals)]]
        rid = f"load-{k}"
        payload = messages.encode({"id": rid, "kind": "reach", "goal": {"position": goal}, "timeout": timeout})
        session.get(f"{prefix}/plan", make_handler(rid), payload=payload, timeout=timeout)
        next_tick += period
        delay = next_tick - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    sent_for = time.perf_counter() - t0
    time.sleep(timeout + 12.0)  # everything queued is answered or dropped by now
    after = rss_mib(pid)
    with lock:
        kinds = list(outcomes.values())
    answered_in_time = {k: kinds.count(k) for k in ("solved", "unreachable", "timeout", "busy", "dropped", "rejected")}
    return {
        "sent": count,
        "rate": count / sent_for,
        **answered_in_time,
        "no reply in time": count - len(kinds),
        "rss": (before, after),
    }


def stop_run(client, session, prefix, targets, count, rate) -> dict:
    """Stops sent while two plan-only grasps are planned: reply time (s) and ticks to the first braking setpoint."""
    seqs, lock = {}, threading.Lock()
    last = [-1]

    def on_setpoint(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with lock:
            last[0] = msg["seq"]
            seqs.setdefault(msg["trajectory"], msg["seq"])

    sub = session.declare_subscriber(f"{prefix}/setpoints", on_setpoint)
    grasper = PlannerClient(session, prefix, timeout=60.0)
    replies, ticks = [], []
    for k in tqdm(range(count), desc="stops", file=sys.stderr):
        client.reach(targets[k % 2], execute=True, request_id=f"stop-move-{k}")
        threads = [
            threading.Thread(target=grasper.grasp, args=([0.15, 0.0, 0.35], [0.0, 1.0, 0.0], 0.08)) for _ in range(2)
        ]
        for thread in threads:
            thread.start()
        time.sleep(0.15)  # the first grasp is being planned, the second waits
        with lock:
            before = last[0]
        t0 = time.perf_counter()
        reply = client.stop(request_id=f"halt-{k}")
        replies.append(time.perf_counter() - t0)
        while client.status()["state"] != "idle":
            time.sleep(0.02)
        with lock:
            if reply["status"] == "stopped" and f"halt-{k}" in seqs:
                ticks.append(seqs[f"halt-{k}"] - before)
        for thread in threads:
            thread.join()
    sub.undeclare()
    return {"reply": np.array(replies), "ticks": np.array(ticks), "count": count, "rate": rate}


def fault_run(client, session, prefix, procs, controller_cmd, targets, rate) -> dict:
    """Kill the controller (SIGKILL) mid-trajectory and restart it; returns what the stream and status did."""
    got, lock = [], threading.Lock()

    def on_setpoint(sample):
        msg = messages.decode(sample.payload.to_bytes())
        with lock:
            got.append((time.perf_counter(), msg))

    def wait_idle():
        while client.status()["state"] != "idle":
            time.sleep(0.02)

    client.reach(targets[0], execute=True, request_id="fault-setup")  # from a known place to a far one
    wait_idle()
    sub = session.declare_subscriber(f"{prefix}/setpoints", on_setpoint)
    time.sleep(0.3)
    reply = client.reach(targets[2], execute=True, request_id="fault-long")
    time.sleep(0.3 * reply["trajectory"]["duration"])
    procs[1].kill()
    procs[1].wait(10)
    killed = time.perf_counter()
    while client.status()["controller"] is not None:
        time.sleep(0.005)
    gone = time.perf_counter()
    refused = client.reach(targets[3], execute=True, request_id="fault-refused")
    wait_idle()
    with lock:
        after_kill = [m for t, m in got if t > killed]
    braked = [m for m in after_kill if m["trajectory"].endswith("-gone")]
    t_restart = time.perf_counter()
    procs[1] = subprocess.Popen(controller_cmd)  # restarts in the straight pose
    client.wait_for_controller(timeout=60.0)
    ready_after = time.perf_counter() - t_restart
    after = client.reach(targets[3], execute=True, request_id="fault-after")
    wait_idle()
    sub.undeclare()
    with lock:
        first = next(m for _, m in got if m["trajectory"] == "fault-after")
    straight = planner.load_robot(client.status()["robot"]).straight_cables
    start_error = float(np.abs(np.array(first["cable_lengths"]) - straight).max())
    return {
        "controller's token gone after (as a client saw it)": f"{(gone - killed) * 1e3:.0f} ms",
        "setpoints after the kill (at the control rate) / of them braking": f"{len(after_kill)} / {len(braked)}",
        "braking to rest took": f"{len(braked) / rate:.3f} s",
        "the interrupted trajectory's final setpoint sent": any(
            m["final"] for m in after_kill if m["trajectory"] == "fault-long"
        ),
        "execute right after the death": refused["status"],
        "restarted controller followed, with a fresh state, after": f"{ready_after:.2f} s",
        "first setpoint to the restarted controller vs its measured state": f"{start_error * 1e3:.3f} mm"
        + ("" if after["status"] == "solved" else f" ({after['status']})"),
    }


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--bare-publisher"]:
        endpoint, key, rate, duration, size = argv[1:6]
        return bare_publisher(endpoint, key, float(rate), float(duration), int(size))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="air-octor")
    parser.add_argument("--requests", type=int, default=300)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--load-rate", type=float, nargs="+", default=[200.0, 500.0], help="plan requests per second, one load run each"
    )
    parser.add_argument("--load-duration", type=float, default=20.0, help="length of the load run (s)")
    parser.add_argument("--load-timeout", type=float, default=0.3, help="each load request's deadline (s)")
    parser.add_argument("--load-below", type=float, default=0.4, help="share of load goals under the mount")
    parser.add_argument("--stops", type=int, default=20, help="stops sent while grasps are planned")
    args = parser.parse_args(argv)
    started = start_run(argv)

    model = planner.load_robot(args.model)
    rng = np.random.default_rng(args.seed)
    goals = random_goals(model, args.requests, rng)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cli = [sys.executable, "-m", "service.cli"]
    controller_cmd = [*cli, "-q", "controller-sim", "--model", args.model, "--connect", endpoint]
    procs = [
        subprocess.Popen([*cli, "-q", "serve", "--model", args.model, "--rate", str(args.rate), "--listen", endpoint]),
        subprocess.Popen(controller_cmd),
    ]
    client_session = open_session(make_config(connect=[endpoint]))
    prefix = default_prefix(model.name)
    print(f"service benchmark: model {model.name}, control rate {args.rate:g} Hz")
    try:
        client = PlannerClient(client_session, prefix, timeout=10.0)
        client.wait_for_controller(timeout=120.0)
        # 1. latency ----------------------------------------------------------
        local = ReachPlanner(model)
        start = model.straight_config
        rtt, solve, direct = [], [], []
        for goal in tqdm(goals, desc="requests", file=sys.stderr):
            t0 = time.perf_counter()
            reply = client.reach(goal)
            rtt.append(time.perf_counter() - t0)
            solve.append(reply["solve_time"])
            t0 = time.perf_counter()
            local.solve(TipGoal(goal), start=start)
            direct.append(time.perf_counter() - t0)
        print()
        print(f"| plan-only reach request ({len(goals)} goals) | median [ms] | p99 [ms] | max [ms] |")
        print("|---|---|---|---|")
        for name, values in (
            ("zenoh request -> reply", rtt),
            ("solve time inside the service", solve),
            ("baseline: in-process ReachPlanner.solve", direct),
        ):
            v = np.array(values) * 1e3
            print(f"| {name} | {np.median(v):.2f} | {pct(v, 99):.2f} | {v.max():.2f} |")

        # 2. stream -------------------------------------------------------------
        arrivals, seqs = [], []
        lock = threading.Lock()

        def on_setpoint(sample):
            now = time.perf_counter()
            msg = messages.decode(sample.payload.to_bytes())
            with lock:
                arrivals.append(now)
                seqs.append(msg["seq"])

        sub = client_session.declare_subscriber(f"{prefix}/setpoints", on_setpoint)
        targets = [tip_position(model, c) for c in demo_configs(model)]
        t_end = time.perf_counter() + args.duration
        k = 0
        bar = tqdm(total=int(args.duration), desc="stream [s]", file=sys.stderr)
        last = time.perf_counter()
        while time.perf_counter() < t_end:
            reply = client.reach(targets[k % len(targets)], execute=True, request_id=f"stream-{k}")
            k += 1
            wait = 0.6 * reply["trajectory"]["duration"] if reply.get("trajectory") else 0.1
            time.sleep(max(0.05, min(wait, t_end - time.perf_counter())))
            bar.update(int(time.perf_counter() - last))
            last += int(time.perf_counter() - last)
        bar.close()
        sub.undeclare()
        with lock:
            ours = stream_stats(arrivals, seqs, 1.0 / args.rate)
        status = client.status()["last_error"] or "no error"
        # Baseline: a bare zenoh publisher in a Python sleep loop, same rate, same message size.
        arrivals, seqs = [], []
        sample = messages.setpoint_message("bare", 0, 0.0, np.full((model.n_sections, model.n_cables), 0.5), False)
        bare_endpoint = f"tcp/127.0.0.1:{free_port()}"
        bare = subprocess.Popen(
            [
                sys.executable,
                __file__,
                "--bare-publisher",
                bare_endpoint,
                f"{prefix}/bare",
                str(args.rate),
                str(args.duration),
                str(len(sample)),
            ]
        )
        time.sleep(0.5)
        bare_session = open_session(make_config(connect=[bare_endpoint]))
        bare_session.declare_subscriber(f"{prefix}/bare", on_setpoint)
        bare.wait(timeout=args.duration + 60)
        bare_session.close()
        with lock:
            base = stream_stats(arrivals, seqs, 1.0 / args.rate)
        print()
        print(
            f"| setpoint stream at {args.rate:.0f} Hz | service ({k} goals, each preempting the last) "
            "| baseline: bare zenoh publisher loop |"
        )
        print("|---|---|---|")
        for key, label in (
            ("elapsed", "duration [s]"),
            ("received", "messages received"),
            ("rate", "achieved rate [Hz]"),
            ("lost", "lost (gaps in seq)"),
            ("reordered", "reordered"),
            ("jitter", "jitter median / p99 / max [ms]"),
        ):
            print(f"| {label} | {ours[key]} | {base[key]} |")
        print(f"| service status after the run | {status} | |")

        # 3. load ---------------------------------------------------------------
        below = below_mount_goals(model, len(goals), rng)
        mixed = [below[k] if rng.random() < args.load_below else goals[k] for k in range(len(goals))]
        for rate in args.load_rate:
            before = client.status()["counters"]
            load = load_run(client_session, prefix, mixed, rate, args.load_duration, args.load_timeout, procs[0].pid)
            counters = client.status()["counters"]
            print()
            deadline = f"{args.load_timeout:g} s deadline, {args.load_below:.0%} under the mount"
            print(f"| plan-only requests at {rate:.0f}/s for {args.load_duration:.0f} s, {deadline} | count |")
            print("|---|---:|")
            print(f"| sent (achieved {load['rate']:.0f}/s) | {load['sent']} |")
            for key in ("solved", "unreachable", "timeout", "busy", "dropped", "rejected", "no reply in time"):
                print(f"| {key} | {load[key]} |")
            print(
                f"| service counters: busy / dropped | {counters['busy'] - before['busy']} / "
                f"{counters['dropped'] - before['dropped']} |"
            )
            print(f"| service resident memory before / after | {load['rss'][0]:.0f} / {load['rss'][1]:.0f} MiB |")

        # 4. stops while grasps are planned ------------------------------------------
        stops = stop_run(client, client_session, prefix, targets, args.stops, args.rate)
        print()
        print(f"| stop while two grasps are planned ({stops['count']} stops) | median | p99 | max |")
        print("|---|---|---|---|")
        r, t = stops["reply"] * 1e3, stops["ticks"]
        print(f"| stop request -> reply [ms] | {np.median(r):.2f} | {pct(r, 99):.2f} | {r.max():.2f} |")
        if t.size:
            print(
                f"| ticks from the last setpoint seen to the first braking one (of {t.size}) | {np.median(t):.0f} | "
                f"{pct(t, 99):.0f} | {t.max():.0f} |"
            )

        # 5. faults -------------------------------------------------------------
        fault = fault_run(client, client_session, prefix, procs, controller_cmd, targets, args.rate)
        print()
        print("| controller killed (SIGKILL) mid-trajectory, then restarted | |")
        print("|---|---|")
        for key, value in fault.items():
            print(f"| {key} | {value} |")
    finally:
        client_session.close()
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            proc.wait(timeout=20)
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
