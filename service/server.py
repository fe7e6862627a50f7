"""The planner service: zenoh in, planner calls, zenoh out.

Keys under the prefix (``continuum/<robot>`` by default; see the README):

``<prefix>/plan``       queryable: plan (and optionally execute) a goal
``<prefix>/setpoints``  publisher: one tangled cable setpoint per control tick
``<prefix>/state``      subscriber: measured tangled cable lengths
``<prefix>/status``     publisher and queryable: what the service is doing
``<prefix>/alive``      liveliness token while the service runs

The service translates messages and calls :mod:`planner`; it holds no
kinematics. Every setpoint passes :func:`planner.safety.limit_violations`
immediately before it is put on the wire; on a violation streaming stops and
the error is reported on ``<prefix>/status``.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np
import zenoh

from planner.errors import InvalidInputError
from planner.kinematics import configs_from_section_lengths, section_lengths_from_configs
from planner.model import RobotModel
from planner.reach import ReachPlanner, TipGoal
from planner.safety import limit_violations
from planner.tangle import tangle, untangle
from planner.trajectory import Trajectory, TrajectoryError, plan_trajectory
from service import messages
from service.transport import default_prefix

log = logging.getLogger(__name__)

#: Plan requests that may wait for the planner; more are answered "rejected" (busy) at once.
QUEUE_LENGTH = 64


@dataclass
class _Active:
    """A trajectory being streamed (mutable, guarded by the service lock)."""

    trajectory_id: str
    trajectory: Trajectory
    index: int = 0  # next sample to publish
    pending: tuple[int, _Active] | None = None  # (splice index, replacement)


class PlannerService:
    """Serve plan requests for one robot and stream setpoints to its controller.

    Parameters
    ----------
    model : RobotModel
    session : zenoh.Session
        An open session; the service declares its entities on it and undeclares
        them in :meth:`close` (the session itself stays the caller's).
    prefix : str, optional
        Key prefix; default ``continuum/<model.name>``.
    rate_hz : float
        Control rate of the setpoint stream (Hz).
    state_timeout : float
        A measured state older than this (s) is stale: plans then start from the
        last commanded setpoint.
    status_period : float
        Period of the periodic status message (s).
    """

    def __init__(
        self,
        model: RobotModel,
        session: zenoh.Session,
        *,
        prefix: str | None = None,
        rate_hz: float = 500.0,
        state_timeout: float = 0.5,
        status_period: float = 1.0,
    ):
        if not (isinstance(rate_hz, (int, float)) and 1.0 <= rate_hz <= 10_000.0):
            raise InvalidInputError(f"rate_hz: must be between 1 and 10000 Hz, got {rate_hz!r}")
        self.model = model
        self.prefix = prefix or default_prefix(model.name)
        self.rate_hz = float(rate_hz)
        self.state_timeout = float(state_timeout)
        self.status_period = float(status_period)
        self._session = session
        self._planner = ReachPlanner(model)
        self._plan_lock = threading.Lock()  # one solve at a time (the NLP solver is not thread safe)
        self._lock = threading.Lock()  # guards everything below
        self._active: _Active | None = None
        self._seq = 0
        rest = model.straight_lengths()
        self._commanded = rest
        self._commanded_velocity = np.zeros_like(rest)
        self._commanded_acceleration = np.zeros_like(rest)
        self._measured: tuple[float, np.ndarray] | None = None  # (monotonic receive time, section lengths)
        self._last_error: str | None = None
        self._counters = {"requests": 0, "rejected": 0, "bad_state": 0, "published": 0, "state": 0}
        self._last_plan_seconds = 0.01
        self._stop = threading.Event()
        self._entities = []
        self._thread: threading.Thread | None = None
        self._status_thread: threading.Thread | None = None
        self._worker: threading.Thread | None = None
        # Plan queries wait here for the planner thread, so zenoh's own threads never block on a solve.
        self._queries: queue.Queue = queue.Queue(maxsize=QUEUE_LENGTH)

    # ------------------------------------------------------------------ life cycle

    def start(self) -> PlannerService:
        """Declare the zenoh entities and start the streaming thread."""
        s = self._session
        self._pub = s.declare_publisher(
            f"{self.prefix}/setpoints",
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._status_pub = s.declare_publisher(f"{self.prefix}/status")
        self._entities = [
            self._pub,
            self._status_pub,
            s.declare_queryable(f"{self.prefix}/plan", self._enqueue_plan),
            s.declare_queryable(f"{self.prefix}/status", self._on_status_query),
            s.declare_subscriber(f"{self.prefix}/state", self._on_state),
            s.liveliness().declare_token(f"{self.prefix}/alive"),
        ]
        self._thread = threading.Thread(target=self._stream_loop, name="setpoint-stream", daemon=True)
        self._thread.start()
        self._worker = threading.Thread(target=self._plan_loop, name="planner", daemon=True)
        self._worker.start()
        self._status_thread = threading.Thread(target=self._status_loop, name="status", daemon=True)
        self._status_thread.start()
        log.info("serving %s on %s/* at %.0f Hz", self.model.name, self.prefix, self.rate_hz)
        return self

    def close(self) -> None:
        """Stop streaming and undeclare every zenoh entity (idempotent)."""
        self._stop.set()
        for thread in (self._thread, self._status_thread, self._worker):
            if thread is not None:
                thread.join(timeout=2.0)
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except zenoh.ZError as exc:  # session already closed
                log.debug("undeclare: %s", exc)
        self._entities = []

    def __enter__(self) -> PlannerService:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ status

    def status(self) -> dict:
        """The service's current status message (see the README)."""
        with self._lock:
            active = self._active
            return {
                "robot": self.model.name,
                "state": "executing" if active else "idle",
                "trajectory": active.trajectory_id if active else None,
                "seq": self._seq,
                "last_error": self._last_error,
                "counters": dict(self._counters),
                "measured_state_age": None
                if self._measured is None
                else round(time.monotonic() - self._measured[0], 4),
            }

    def _publish_status(self) -> None:
        try:
            self._status_pub.put(messages.encode(self.status()))
        except zenoh.ZError as exc:
            log.debug("status publish failed: %s", exc)

    def _status_loop(self) -> None:
        while not self._stop.wait(self.status_period):
            self._publish_status()

    def _on_status_query(self, query: zenoh.Query) -> None:
        query.reply(query.key_expr, messages.encode(self.status()))

    # ------------------------------------------------------------------ state

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            state = messages.parse_state(sample.payload.to_bytes(), self.model)
            lengths = untangle(self.model, state.cable_lengths)
        except InvalidInputError as exc:
            with self._lock:
                self._counters["bad_state"] += 1
                count = self._counters["bad_state"]
            if count <= 10 or count % 1000 == 0:
                log.warning("dropped state message #%d: %s", count, exc)
            return
        with self._lock:
            self._counters["state"] += 1
            self._measured = (time.monotonic(), lengths)

    def _start_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int | None]:
        """Where the next plan starts: (lengths, velocity, acceleration, splice index or None).

        While executing: the commanded state a little ahead of the stream, so the
        new trajectory can be spliced in without a jump. When idle: the latest
        fresh measured state (clipped into the section boxes), else the last
        commanded setpoint.
        """
        with self._lock:
            active = self._active
            if active is not None:
                traj = active.trajectory
                ahead = int(np.ceil(max(0.02, 3.0 * self._last_plan_seconds) * self.rate_hz))
                index = min(active.index + ahead, len(traj.t) - 1)
                return (
                    traj.section_lengths[index].copy(),
                    traj.section_velocity[index].copy(),
                    traj.section_acceleration[index].copy(),
                    index,
                )
            zero = np.zeros_like(self._commanded)
            if self._measured is not None and time.monotonic() - self._measured[0] <= self.state_timeout:
                measured = np.clip(self._measured[1], self.model.length_min[:, None], self.model.length_max[:, None])
                measured = _on_arcs(self.model, measured)  # N > 3 cables: the nearest arc shape
                if not limit_violations(self.model, tangle(self.model, measured)):
                    return measured, zero, zero, None
            return self._commanded.copy(), zero, zero.copy(), None

    # ------------------------------------------------------------------ planning

    def _enqueue_plan(self, query: zenoh.Query) -> None:
        try:
            self._queries.put_nowait(query)
        except queue.Full:
            with query:
                self._reply(query, _rejected(_request_id(query), f"busy: {QUEUE_LENGTH} requests are waiting"))

    def _plan_loop(self) -> None:
        while not self._stop.is_set():
            try:
                query = self._queries.get(timeout=0.1)
            except queue.Empty:
                continue
            with query:
                self._reply(query, self._answer(query))
        while True:  # shutting down: answer what is still waiting
            try:
                query = self._queries.get_nowait()
            except queue.Empty:
                return
            with query:
                self._reply(query, _rejected(_request_id(query), "the service is shutting down"))

    def _answer(self, query: zenoh.Query) -> dict:
        payload = b"" if query.payload is None else query.payload.to_bytes()
        try:
            return self.handle_plan(payload)
        except Exception as exc:  # a bug must never take the service down
            log.exception("plan request failed")
            return {
                "id": messages.request_id_of(payload),
                "status": "failed",
                "message": f"internal error: {type(exc).__name__}: {exc}",
            }

    @staticmethod
    def _reply(query: zenoh.Query, reply: dict) -> None:
        try:
            query.reply(query.key_expr, messages.encode(reply))
        except zenoh.ZError as exc:  # the caller has gone (timed out)
            log.info("could not reply to a plan request: %s", exc)

    def handle_plan(self, payload: bytes) -> dict:
        """Answer one plan request payload (bytes) with a reply message (dict)."""
        with self._lock:
            self._counters["requests"] += 1
        try:
            request = messages.parse_plan_request(payload)
        except InvalidInputError as exc:
            with self._lock:
                self._counters["rejected"] += 1
            return _rejected(messages.request_id_of(payload), str(exc))
        with self._plan_lock:
            return self._plan(request)

    def _plan(self, request: messages.PlanRequest) -> dict:
        for _attempt in range(3):
            t0 = time.perf_counter()
            start, velocity, acceleration, splice = self._start_state()
            try:
                goal = TipGoal(request.position, direction=request.direction)
            except InvalidInputError as exc:
                with self._lock:
                    self._counters["rejected"] += 1
                return _rejected(request.id, str(exc))
            result = self._planner.solve(goal, start_lengths=start)
            reply = {
                "id": request.id,
                "status": result.status,
                "message": result.message,
                "config": result.config,
                "section_lengths": result.section_lengths,
                "cable_lengths": result.cable_lengths,
                "position_error": result.position_error,
                "direction_error": result.direction_error,
                "solve_time": result.solve_time,
                "trajectory": None,
            }
            if not request.execute:
                return reply
            if result.status != "solved":
                reply["message"] = f"{result.message}; not executed (only solved plans are executed)"
                return reply
            try:
                traj = plan_trajectory(
                    self.model,
                    [start, result.section_lengths],
                    kind="lengths",
                    start_velocity=velocity,
                    start_acceleration=acceleration,
                    rate_hz=self.rate_hz,
                )
            except TrajectoryError as exc:
                reply["status"] = "failed"
                reply["message"] = f"no trajectory to the solution ({exc.status}): {exc}"
                return reply
            # plan_trajectory has run limit_violations on every sample (TrajectoryError "safety"
            # above otherwise); each sample is checked once more as it is published.
            self._last_plan_seconds = time.perf_counter() - t0
            if self._install(request.id, traj, splice):
                reply["trajectory"] = {"id": request.id, "duration": traj.duration, "samples": len(traj.t)}
                self._publish_status()
                return reply
            log.info("stream moved past the splice point while planning; replanning")
        reply["status"] = "failed"
        reply["message"] = "could not splice the new trajectory into the running stream; try again"
        return reply

    def _install(self, trajectory_id: str, traj: Trajectory, splice: int | None) -> bool:
        """Hand a checked trajectory to the streamer; False if the splice point has passed."""
        new = _Active(trajectory_id=trajectory_id, trajectory=traj)
        with self._lock:
            active = self._active
            if splice is None:
                if active is not None:
                    return False  # started executing meanwhile: replan from the stream
                self._active = new
                return True
            if active is None or active.index > splice:
                return False
            active.pending = (splice, new)
            return True

    # ------------------------------------------------------------------ streaming

    def _stream_loop(self) -> None:
        period = 1.0 / self.rate_hz
        next_tick = time.perf_counter()
        while not self._stop.is_set():
            self._tick()
            next_tick += period
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * period:  # fell far behind (machine stalled): do not burst
                next_tick = time.perf_counter()

    def _tick(self) -> None:
        with self._lock:
            active = self._active
            if active is None:
                return
            if active.pending is not None and active.index >= active.pending[0]:
                active = self._active = active.pending[1]
            traj = active.trajectory
            i = active.index
            cables = traj.cable_lengths[i]
            final = i == len(traj.t) - 1
            problems = limit_violations(self.model, cables)
            if problems:
                self._last_error = f"setpoint {i} of trajectory {active.trajectory_id} refused: {problems[0]}"
                log.error("%s; streaming stopped", self._last_error)
                self._active = None
                return
            payload = messages.setpoint_message(active.trajectory_id, self._seq, float(traj.t[i]), cables, final)
            self._pub.put(payload)
            self._seq += 1
            self._counters["published"] += 1
            self._commanded = traj.section_lengths[i]
            self._commanded_velocity = traj.section_velocity[i]
            self._commanded_acceleration = traj.section_acceleration[i]
            active.index = i + 1
            if final:
                self._active = None
        if final:
            self._publish_status()


def _on_arcs(model: RobotModel, lengths: np.ndarray) -> np.ndarray:
    """Section lengths of the arcs that fit ``lengths`` best (identity for three cables)."""
    if model.n_cables == 3:
        return lengths
    return section_lengths_from_configs(model, configs_from_section_lengths(model, lengths))


def _request_id(query: zenoh.Query) -> str | None:
    return None if query.payload is None else messages.request_id_of(query.payload.to_bytes())


def _rejected(request_id: str | None, message: str) -> dict:
    return {
        "id": request_id,
        "status": "rejected",
        "message": message,
        "config": None,
        "section_lengths": None,
        "cable_lengths": None,
        "position_error": None,
        "direction_error": None,
        "solve_time": None,
        "trajectory": None,
    }
