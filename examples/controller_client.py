"""A minimal controller for `continuum serve`: follow the setpoints, publish the measured cable lengths.

    python examples/controller_client.py [--model air-octor] [--prefix continuum/air-octor]
                                         [--connect tcp/127.0.0.1:7447]

Replace move_actuators() and read_actuators() with your drives (here they are simulated, starting at
the model's straight pose). What it does with the stream:
- id: it declares the token <prefix>/controller/alive/<id> (its zenoh session id) and names that id in
  every state message; the service follows one controller and streams to it by that id. It takes only
  setpoints whose "controller" is its own id (a stream that was for a controller before it is not).
- state: from the start, at 100 Hz, whether or not it has received a setpoint.
- session: every setpoint names the service session that sent it. Follow one session; follow another
  (the service was restarted) only once the old session's token <prefix>/alive/<session> is gone, from
  its first setpoint on: its seq starts again at 0.
- seq: consecutive within a session. A gap means lost messages: take the newest setpoint (the stream is
  jerk-limited, so a few lost ticks are a small step) and count the gap.
- stale: no setpoint for STALE seconds before the trajectory's "final" one: hold the last setpoint.
"""

import argparse
import json
import threading
import time

import zenoh

import planner

STALE = 0.05  # s
STATE_PERIOD = 0.01  # s: the state at 100 Hz


def move_actuators(cable_lengths):  # your drives: command the tangled cable lengths (m)
    state["position"] = cable_lengths


def read_actuators():  # your encoders: the measured tangled cable lengths (m)
    return state["position"]


def on_service_token(sample):  # which service sessions are alive
    with lock:
        (alive.discard if sample.kind == zenoh.SampleKind.DELETE else alive.add)(str(sample.key_expr).split("/")[-1])


def on_setpoint(sample):
    msg = json.loads(sample.payload.to_bytes())
    with lock:
        if msg["controller"] != my_id:
            return  # a stream for another controller
        if msg["session"] != state["session"]:
            if state["session"] in alive:
                return  # another service while ours is alive: never follow it
            state.update(session=msg["session"], seq=msg["seq"] - 1)
            print(f"following service session {msg['session']}", flush=True)
        if msg["seq"] <= state["seq"]:
            return  # a replay or reordered message: never go back
        state["gaps"] += msg["seq"] - state["seq"] - 1
        state.update(seq=msg["seq"], last=time.monotonic(), final=msg["final"])
        move_actuators(msg["cable_lengths"])
        if msg["final"]:
            print(f"done {msg['trajectory']} at seq {msg['seq']} ({state['gaps']} lost)", flush=True)


parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--model", default="air-octor", help="the robot (simulated drives start straight)")
parser.add_argument("--prefix", help="key prefix (default: continuum/<model name>)")
parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
parser.add_argument("--seconds", type=float, default=float("inf"), help="stop after this long")
args = parser.parse_args()
robot = planner.load_robot(args.model)
prefix = args.prefix or f"continuum/{robot.name}"
conf = zenoh.Config()
conf.insert_json5("scouting/multicast/enabled", "false")
conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
session = zenoh.open(conf)
my_id = str(session.info.zid())
lock = threading.Lock()
state = {"session": None, "seq": -1, "gaps": 0, "last": 0.0, "final": True, "position": robot.straight_cables.tolist()}
alive = set()
tokens = session.liveliness().declare_subscriber(f"{prefix}/alive/*", on_service_token, history=True)
subscriber = session.declare_subscriber(f"{prefix}/setpoints", on_setpoint)
publisher = session.declare_publisher(f"{prefix}/state", encoding=zenoh.Encoding.APPLICATION_JSON)
token = session.liveliness().declare_token(f"{prefix}/controller/alive/{my_id}")
print(f"controller {my_id}: publishing the state on {prefix}/state at {1 / STATE_PERIOD:g} Hz", flush=True)
start = next_tick = time.monotonic()
try:
    while time.monotonic() - start < args.seconds:  # from the start, setpoints or not, until stopped
        with lock:
            if not state["final"] and time.monotonic() - state["last"] > STALE:
                print("stream stale: holding the last setpoint", flush=True)
                state["final"] = True  # hold until the next setpoint arrives
            measured = read_actuators()
        publisher.put(json.dumps({"controller": my_id, "t": time.monotonic() - start, "cable_lengths": measured}))
        # On a fixed schedule, so the time spent above does not slow the rate (after a stall: no burst).
        next_tick = max(next_tick + STATE_PERIOD, time.monotonic())
        time.sleep(max(0.0, next_tick - time.monotonic()))
except KeyboardInterrupt:
    pass
session.close()
