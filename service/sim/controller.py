"""A reference controller: servos simulated actuators to the setpoint stream.

Subscribes to ``<prefix>/setpoints``, drives one simulated actuator per cable
with a PD loop (a unit-mass double integrator per actuator,
``a = kp (target - x) - kd v``, integrated at the control rate over the time that passed, its speed saturated
at the actuator's velocity limit as a real actuator's is; at rest on its target it sleeps until a setpoint) and
publishes
the measured tangled cable lengths on ``<prefix>/state``. It stands in for a
robot's real controller in the demo and the tests, and does with the stream
what a real controller must (see docs/controller.md):

* it declares ``<prefix>/controller/alive/<id>`` while it runs (its id is its zenoh
  session id), names that id in every state message, and takes only setpoints
  addressed to it (others are counted);
* it locks onto one service session and ignores (and counts) setpoints from any
  other; it accepts a new session only once the old one's liveliness token
  (``<prefix>/alive/<session>``) is gone;
* within a session it never goes back (a lower ``seq`` is a replay) and counts the
  setpoints lost in gaps of ``seq``.
"""

from __future__ import annotations

import logging
import math
import threading
import time

import numpy as np
import zenoh

from planner import InvalidInputError
from planner.robot import as_robot
from service.protocol import messages
from service.protocol.transport import JSON, controller_token, default_prefix, last_chunk

log = logging.getLogger(__name__)

#: Servo steps (of ``1 / rate_hz``) a late loop iteration integrates at most: the time of a longer stall is lost.
MAX_CATCH_UP = 10
#: At rest -- every actuator within REST_DISTANCE (m) of its target and slower than REST_SPEED (m/s) -- the
#: actuators are held on their targets and the loop sleeps until the next state message or setpoint, instead
#: of servoing at the control rate (an idle controller took a tenth of a core).
REST_DISTANCE = 1e-9
REST_SPEED = 1e-9


class ControllerSim:
    """Simulated PD-servoed actuators speaking the service's protocol.

    Parameters
    ----------
    robot : Robot or RobotModel
    session : zenoh.Session
    prefix : str, optional
        Key prefix; default ``continuum/<robot name>``.
    rate_hz : float
        Servo loop rate (Hz).
    state_rate_hz : float
        Rate of the published state (Hz).
    kp, kd : float
        PD gains (1/s^2, 1/s); the defaults are critically damped at 60 rad/s.
    initial : ndarray, shape (n_sections, N), optional
        Initial tangled cable lengths; default the straight mid-length pose.
    """

    def __init__(
        self,
        robot,
        session: zenoh.Session,
        *,
        prefix: str | None = None,
        rate_hz: float = 1000.0,
        state_rate_hz: float = 100.0,
        kp: float = 3600.0,
        kd: float = 120.0,
        initial: np.ndarray | None = None,
    ):
        for name, value in (("rate_hz", rate_hz), ("state_rate_hz", state_rate_hz), ("kp", kp), ("kd", kd)):
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise InvalidInputError(f"{name}: must be a finite number > 0, got {value!r}")
        self.robot = as_robot(robot)
        self.prefix = prefix or default_prefix(self.robot.name)
        self.rate_hz, self.state_rate_hz, self.kp, self.kd = float(rate_hz), float(state_rate_hz), kp, kd
        if initial is None:
            initial = self.robot.straight_cables
        self._x = np.array(initial, dtype=float)
        self._v = np.zeros_like(self._x)
        self._target = self._x.copy()
        self._lock = threading.Lock()
        self._session = session
        #: This controller's id: its zenoh session id, the last chunk of its liveliness token.
        self.controller_id = str(session.info.zid())
        self._stop = threading.Event()
        self._moved = threading.Event()  # set by a setpoint (and by close): wakes a loop at rest
        self._entities = []
        self._alive: set[str] = set()  # service sessions whose liveliness token is alive
        self.session: str | None = None  # the service session followed
        self.sessions_seen: list[str] = []
        self.setpoints_received = 0
        self.bad_setpoints = 0
        self.foreign_setpoints = 0  # from a session other than the one followed
        self.lost_setpoints = 0  # gaps in seq
        self.replayed_setpoints = 0  # seq not above the last one
        self.misaddressed_setpoints = 0  # addressed to another controller
        self.first_setpoint: np.ndarray | None = None  # of the stream followed now, and where the trunk was then
        self.position_at_first: np.ndarray | None = None
        self.last_seq: int | None = None

    @property
    def position(self) -> np.ndarray:
        """Current simulated tangled cable lengths (n_sections, N), m."""
        with self._lock:
            return self._x.copy()

    def start(self) -> ControllerSim:
        """Subscribe, declare the controller token, start the servo loop and the state publisher."""
        s = self._session
        self._state_pub = s.declare_publisher(f"{self.prefix}/state", encoding=JSON)
        self._entities = [
            self._state_pub,
            s.liveliness().declare_subscriber(f"{self.prefix}/alive/*", self._on_service_token, history=True),
            s.declare_subscriber(f"{self.prefix}/setpoints", self._on_setpoint),
            s.liveliness().declare_token(controller_token(self.prefix, self.controller_id)),
        ]
        self._thread = threading.Thread(target=self._loop, name="controller-sim", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the loop and undeclare (idempotent)."""
        self._stop.set()
        self._moved.set()
        if getattr(self, "_thread", None) is not None:
            self._thread.join(timeout=2.0)
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare: %s", exc)
        self._entities = []

    def __enter__(self) -> ControllerSim:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def _on_service_token(self, sample: zenoh.Sample) -> None:
        session = last_chunk(str(sample.key_expr))
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._alive.discard(session)
            else:
                self._alive.add(session)
        log.info("service session %s %s", session, "gone" if sample.kind == zenoh.SampleKind.DELETE else "alive")

    def _on_setpoint(self, sample: zenoh.Sample) -> None:
        try:
            msg = messages.decode(sample.payload.to_bytes())
            target = np.array(msg["cable_lengths"], dtype=float)
            session, seq, addressee = str(msg["session"]), int(msg["seq"]), msg["controller"]
            if target.shape != self._x.shape or not np.all(np.isfinite(target)):
                raise ValueError(f"setpoint shape {target.shape}")
        except (ValueError, KeyError, TypeError) as exc:
            self.bad_setpoints += 1
            log.warning("ignored bad setpoint: %s", exc)
            return
        if addressee != self.controller_id:
            self.misaddressed_setpoints += 1  # a stream for another controller (one that was here before)
            return
        with self._lock:
            if session != self.session:
                if self.session is not None and self.session in self._alive:
                    self.foreign_setpoints += 1  # another service while ours is alive: never follow it
                    return
                log.info("following service session %s", session)
                self.session, self.last_seq = session, None
                self.sessions_seen.append(session)
            if self.last_seq is not None:
                if seq <= self.last_seq:
                    self.replayed_setpoints += 1
                    return
                self.lost_setpoints += seq - self.last_seq - 1
            else:
                self.first_setpoint, self.position_at_first = target.copy(), self._x.copy()
            self._target = target
            self.setpoints_received += 1
            self.last_seq = seq
        self._moved.set()

    def _loop(self) -> None:
        dt = 1.0 / self.rate_hz
        period = 1.0 / self.state_rate_hz
        v_max = np.asarray(self.robot.velocity_max, dtype=float)
        t0 = last = next_tick = next_state = time.perf_counter()
        while not self._stop.is_set():
            now = time.perf_counter()
            # the actuators move for the wall time that passed, in steps of at most dt, and never faster than
            # their velocity limit: a process that was starved of the CPU does not catch up by moving them
            # faster than they can (a stall of more than MAX_CATCH_UP steps is not made up at all)
            elapsed, last = min(now - last, MAX_CATCH_UP * dt), now
            steps = max(1, math.ceil(elapsed / dt - 1e-9))
            h = elapsed / steps
            with self._lock:
                for _ in range(steps):
                    a = self.kp * (self._target - self._x) - self.kd * self._v
                    self._v = np.clip(self._v + a * h, -v_max, v_max)  # semi-implicit Euler: stable for kp h^2 << 1
                    self._x += self._v * h
                resting = bool(
                    np.abs(self._target - self._x).max() <= REST_DISTANCE and np.abs(self._v).max() <= REST_SPEED
                )
                if resting:  # (cleared under the lock: a setpoint taken after this check wakes the wait below)
                    self._x[...] = self._target
                    self._v[...] = 0.0
                    self._moved.clear()
                x = self._x.copy()
            if now >= next_state:
                try:
                    self._state_pub.put(messages.state_message(self.controller_id, now - t0, x))
                except zenoh.ZError as exc:
                    log.debug("state publish failed: %s", exc)
                next_state = max(next_state + period, now)
            if resting:  # nothing moves until a setpoint: sleep until it or the next state message
                self._moved.wait(max(0.0, next_state - time.perf_counter()))
                last = next_tick = time.perf_counter()  # (the time at rest moved nothing: not integrated)
                continue
            next_tick += dt
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -MAX_CATCH_UP * dt:
                next_tick = time.perf_counter()
