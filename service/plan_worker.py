"""The plan worker: plan requests from a bounded queue, one at a time, through the motion API.

Zenoh's own threads only enqueue (or answer "busy" at once when the queue is
full), so they never block on a solve. The worker parses the request, picks the
start (the stream's commanded state a little ahead when executing, else the
fresh measured state, else the last commanded one), calls
:meth:`planner.MotionPlanner.plan`, and hands an executed trajectory to the
streamer, replanning if the stream moved past the splice point meanwhile.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable

from planner import (
    GraspPlanner,
    GraspStatus,
    InvalidInputError,
    MotionPlanner,
    ReachStatus,
    TrajectoryError,
    plan_stop,
)
from service import messages
from service.environment_intake import EnvironmentIntake, StaleEnvironmentError
from service.messages import ReplyStatus
from service.state_intake import StateIntake
from service.streamer import SetpointStreamer

log = logging.getLogger(__name__)

#: Plan requests that may wait for the planner; more are answered "rejected" (busy) at once.
QUEUE_LENGTH = 64
#: Attempts to splice a new trajectory into a running stream before giving up.
SPLICE_ATTEMPTS = 4
#: Reply status of each grasp outcome.
_GRASP_REPLY = {
    GraspStatus.GRASPED: ReplyStatus.SOLVED,
    GraspStatus.PARTIAL: ReplyStatus.PARTIAL,
    GraspStatus.INFEASIBLE: ReplyStatus.UNREACHABLE,
    GraspStatus.FAILED: ReplyStatus.FAILED,
}
#: How far ahead of the stream (s) a stop is spliced in: a braking profile takes about a millisecond to plan.
STOP_LEAD = 0.01


class PlanWorker:
    """Answers plan requests; see the module docstring.

    Parameters
    ----------
    motion : MotionPlanner
    streamer : SetpointStreamer
    intake : StateIntake
    on_change : callable, optional
        Called after a trajectory was handed to the streamer (status update).
    controller_present : callable, optional
        Whether a controller is there to execute (default: always); an execute request
        without one is answered "unavailable" and nothing is streamed.
    deadline : float
        Requests that waited longer than this (s), or than their own ``timeout``, before the
        planner took them are dropped unsolved: their caller has given up.
    clock : callable
        ``time.monotonic`` by default.
    recorder : optional
        An observer with ``on_plan(request_id, trajectory, goal_position, goal_direction=None)`` (a
        :class:`planner.view.ServiceRecorder`), told of every trajectory handed to the stream.
    environment : EnvironmentIntake, optional
        The map in force (default: the motion planner's environment, fixed); a request's own
        ``environment`` replaces it for that request.
    """

    def __init__(
        self,
        motion: MotionPlanner,
        streamer: SetpointStreamer,
        intake: StateIntake,
        *,
        on_change: Callable[[], None] | None = None,
        controller_present: Callable[[], bool] | None = None,
        deadline: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
        recorder=None,
        environment: EnvironmentIntake | None = None,
    ):
        self.motion = motion
        self.environment = environment or EnvironmentIntake(motion.robot, motion.reach.environment, clock=clock)
        self._recorder = recorder
        self.streamer = streamer
        self.intake = intake
        self.deadline = float(deadline)
        self._on_change = on_change
        self._controller_present = controller_present or (lambda: True)
        self._clock = clock
        self.queue: queue.Queue = queue.Queue(maxsize=QUEUE_LENGTH)
        self.busy = threading.Lock()  # held while a request is being planned
        self._lock = threading.Lock()
        self._counters = {"requests": 0, "rejected": 0, "busy": 0, "dropped": 0, "unavailable": 0, "failed": 0}
        self._last_plan_seconds = 0.01
        self._last_grasp_seconds = 1.0
        self._grasp_planner: GraspPlanner | None = None  # built at the first grasp request
        #: Called after a request's trajectory was handed to the stream (the service points it at teleop).
        self.on_execute: Callable[[], None] | None = None

    def counters(self) -> dict:
        """``requests``, ``rejected``, ``busy``, ``dropped``, ``unavailable`` and ``failed`` so far."""
        with self._lock:
            return dict(self._counters)

    def _count(self, key: str) -> None:
        with self._lock:
            self._counters[key] += 1

    # ------------------------------------------------------------------ queue

    def submit(self, query, reply: Callable[[object, dict], None]) -> None:
        """Queue a zenoh query (called on zenoh's thread); a full queue is answered busy at once."""
        try:
            self.queue.put_nowait((query, self._clock()))
        except queue.Full:
            self._count("requests")
            self._count("busy")
            with query:
                reply(query, rejected(_request_id(query), f"busy: {QUEUE_LENGTH} requests are waiting"))

    def run(self, stop: threading.Event, reply: Callable[[object, dict], None]) -> None:
        """Answer queued queries until ``stop`` is set, then refuse what is still waiting."""
        while not stop.is_set():
            try:
                query, queued = self.queue.get(timeout=0.1)
            except queue.Empty:
                continue
            with query:
                reply(query, self.answer(query, self._clock() - queued))
        while True:
            try:
                query, _ = self.queue.get_nowait()
            except queue.Empty:
                return
            with query:
                reply(query, rejected(_request_id(query), "the service is shutting down"))

    def answer(self, query, waited: float = 0.0) -> dict:
        """The reply to one query that waited ``waited`` s in the queue; a bug never takes the service down."""
        payload = b"" if query.payload is None else query.payload.to_bytes()
        try:
            return self.handle(payload, waited)
        except Exception as exc:
            log.exception("plan request failed")
            self._count("failed")
            return {
                **rejected(messages.request_id_of(payload), f"internal error: {type(exc).__name__}: {exc}"),
                "status": ReplyStatus.FAILED,
            }

    # ------------------------------------------------------------------ planning

    def handle(self, payload: bytes, waited: float = 0.0) -> dict:
        """Answer one plan request payload (bytes) that waited ``waited`` s with a reply message (dict)."""
        self._count("requests")
        try:
            request = messages.parse_plan_request(payload)
        except InvalidInputError as exc:
            self._count("rejected")
            return rejected(messages.request_id_of(payload), str(exc))
        deadline = self.deadline if request.timeout is None else min(self.deadline, request.timeout)
        if waited > deadline:
            self._count("dropped")
            return rejected(request.id, f"dropped: it waited {waited:.3f} s, longer than its deadline {deadline:g} s")
        if request.execute and request.kind != "stop" and not self._controller_present():
            self._count("unavailable")
            return {
                **rejected(
                    request.id,
                    "unavailable: no controller (no live token at <prefix>/controller/alive and "
                    "no fresh measured state); nothing was executed; plan-only requests still work",
                ),
                "status": ReplyStatus.UNAVAILABLE,
            }
        environment = None
        if request.kind != "stop":
            try:
                environment = request.environment or self.environment.current()
            except StaleEnvironmentError as exc:
                self._count("unavailable")
                return {
                    **rejected(
                        request.id,
                        f"unavailable: {exc}; nothing was planned; publish the map again or send an "
                        "'environment' with the request",
                    ),
                    "status": ReplyStatus.UNAVAILABLE,
                }
        with self.busy:
            try:
                if request.kind == "stop":
                    return self._stop(request)
                if request.kind == "grasp":
                    return self._grasp(request, environment)
                return self._plan(request, environment)
            except InvalidInputError as exc:
                self._count("rejected")
                return rejected(request.id, str(exc))

    def _plan(self, request: messages.PlanRequest, environment) -> dict:
        for attempt in range(SPLICE_ATTEMPTS):
            t0 = time.perf_counter()
            # each attempt the stream outran splices twice as far ahead as the one before
            lead = max(0.02, 3.0 * self._last_plan_seconds) * 2.0**attempt
            splice = self.streamer.splice_point(lead)
            if splice is not None:
                index, start = splice
            else:
                index, start = None, self.intake.fresh() or self.streamer.commanded()
            plan = self.motion.plan(start, [request.goal], reach_only=not request.execute, environment=environment)
            reach = plan.reaches[0]
            reply = {
                "id": request.id,
                "status": ReplyStatus(plan.status),
                "message": plan.message,
                "config": reach.config,
                "section_lengths": reach.section_lengths,
                "cable_lengths": reach.cable_lengths,
                "position_error": reach.position_error,
                "direction_error": reach.direction_error,
                "solve_time": reach.solve_time,
                "wrap_angle": None,
                "clearance": None,
                "environment_clearance": _finite(min(reach.clearance, plan.clearance)),
                "via": plan.via,
                "trajectory": None,
            }
            if not request.execute:
                return reply
            if plan.status != ReachStatus.SOLVED:
                if reach.status == ReachStatus.SOLVED:  # the trajectory failed
                    return reply
                reply["message"] = f"{plan.message}; not executed (only solved plans are executed)"
                return reply
            self._last_plan_seconds = time.perf_counter() - t0
            traj = plan.trajectory
            if self._install(request.id, traj, index):
                if self._recorder is not None:
                    self._recorder.on_plan(request.id, traj, request.goal.position, request.goal.direction)
                reply["trajectory"] = {"id": request.id, "duration": traj.duration, "samples": traj.n_samples}
                if self._on_change is not None:
                    self._on_change()
                return reply
            log.info("stream moved past the splice point while planning; replanning")
        return {
            **rejected(request.id, "could not splice the new trajectory into the running stream; try again"),
            "status": ReplyStatus.FAILED,
        }

    def _grasp(self, request: messages.PlanRequest, environment) -> dict:
        """Plan a whole-arm grasp from where the robot will be, and stream its approach when grasped."""
        if self._grasp_planner is None:
            self._grasp_planner = GraspPlanner(
                self.motion.robot, rate_hz=self.motion.rate_hz, limits=self.motion.limits
            )
        for _attempt in range(SPLICE_ATTEMPTS):
            t0 = time.perf_counter()
            splice = self.streamer.splice_point(max(0.05, 3.0 * self._last_grasp_seconds))
            if splice is not None:
                index, start = splice
            else:
                index, start = None, self.intake.fresh() or self.streamer.commanded()
            result = self._grasp_planner.solve(request.grasp, start, environment=environment)
            self._last_grasp_seconds = time.perf_counter() - t0
            reply = {
                **rejected(request.id, result.reason),
                "status": _GRASP_REPLY[result.status],
                "config": result.config,
                "section_lengths": result.section_lengths,
                "cable_lengths": result.cable_lengths,
                "wrap_angle": result.wrap_angle,
                "clearance": result.clearance,
                "environment_clearance": _finite(result.environment_clearance),
                "solve_time": result.solve_time,
            }
            if not request.execute:
                return reply
            if result.status != GraspStatus.GRASPED or result.approach is None:
                reply["message"] = f"{result.reason}; not executed (only grasps with an approach are executed)"
                return reply
            traj = result.approach
            if self._install(request.id, traj, index):
                if self._recorder is not None:
                    self._recorder.on_plan(request.id, traj, traj.tip_position[-1])
                reply["trajectory"] = {"id": request.id, "duration": traj.duration, "samples": traj.n_samples}
                if self._on_change is not None:
                    self._on_change()
                return reply
            log.info("stream moved past the splice point while planning the grasp; replanning")
        return {
            **rejected(request.id, "could not splice the grasp's approach into the running stream; try again"),
            "status": ReplyStatus.FAILED,
        }

    def _install(self, request_id: str, traj, index) -> bool:
        """Hand a trajectory to the stream; on success whoever else drives it (teleop) is told it lost it."""
        if not self.streamer.install(request_id, traj, index):
            return False
        if self.on_execute is not None:
            self.on_execute()
        return True

    def _stop(self, request: messages.PlanRequest) -> dict:
        """Brake the running motion to rest within the limits, spliced in a few ticks ahead."""
        reply = {**rejected(request.id, ""), "status": ReplyStatus.STOPPED}
        for _attempt in range(SPLICE_ATTEMPTS):
            splice = self.streamer.splice_point(STOP_LEAD)
            if splice is None:
                reply["message"] = "already at rest: nothing was executing"
                return reply
            index, state = splice
            try:
                traj = plan_stop(self.motion.robot, state, rate_hz=self.motion.rate_hz, limits=self.motion.limits)
            except TrajectoryError as exc:
                self.streamer.stop(f"stop request {request.id}: no braking within the limits ({exc}); halted")
                return {
                    **reply,
                    "status": ReplyStatus.FAILED,
                    "message": f"no braking stays inside the limits ({exc}); the stream was halted",
                }
            if self._install(request.id, traj, index):
                if self._recorder is not None:
                    self._recorder.on_plan(request.id, traj, traj.tip_position[-1])
                reply["message"] = f"braking to rest in {traj.duration:.3f} s"
                reply["trajectory"] = {"id": request.id, "duration": traj.duration, "samples": traj.n_samples}
                if self._on_change is not None:
                    self._on_change()
                return reply
        return {
            **rejected(request.id, "could not splice the stop into the running stream; try again"),
            "status": ReplyStatus.FAILED,
        }


def _finite(value: float) -> float | None:
    """A clearance for a reply: None for inf (nothing to keep clear of)."""
    return float(value) if value is not None and value < float("inf") else None


def _request_id(query) -> str | None:
    return None if query.payload is None else messages.request_id_of(query.payload.to_bytes())


def rejected(request_id: str | None, message: str) -> dict:
    """A reply that answers no plan (status "rejected")."""
    return {
        "id": request_id,
        "status": ReplyStatus.REJECTED,
        "message": message,
        "config": None,
        "section_lengths": None,
        "cable_lengths": None,
        "position_error": None,
        "direction_error": None,
        "solve_time": None,
        "wrap_angle": None,
        "clearance": None,
        "environment_clearance": None,
        "via": 0,
        "trajectory": None,
    }
