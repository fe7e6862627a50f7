"""The plan worker: plan requests from a bounded queue, one at a time, through the motion API.

Zenoh's own threads parse every request as it arrives and answer at once what needs no planning: bad
requests, a full queue ("busy"), an execute sent to a key expression other than the robot's own plan key,
and stops (braked there and then: a stop never waits behind a solve). Reach and grasp requests wait in
the queue; the worker takes them one at a time, each with a planning budget (its caller's deadline,
capped by :attr:`PlanWorker.reach_budget` or :attr:`PlanWorker.grasp_budget`) after which the planner
abandons it ("timeout").

The policy is the planner's: a goal or a grasp is one call, :meth:`planner.MotionPlanner.plan_to`, from
the start the one start rule gives (:func:`planner.choose_start`, fed by :func:`service.node.start.start_for`),
spliced into a running stream at the lead of the one splice rule (:func:`planner.splice_lead`), and only
what the answer calls ``executable`` is streamed. This module translates requests to those calls and
answers to replies. A plan made from a point a stop has voided is never executed.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable

from planner import GraspResult, InvalidInputError, MotionPlan, MotionPlanner, StartChoice, splice_lead
from service.node.brake import Brake, BrakeStatus
from service.node.environment_intake import EnvironmentIntake, StaleEnvironmentError
from service.node.start import start_for
from service.node.state_intake import StateIntake
from service.node.streamer import SetpointStreamer, StreamPoint
from service.protocol import messages
from service.protocol.messages import ReplyStatus

log = logging.getLogger(__name__)

#: Plan requests that may wait for the planner; more are answered "rejected" (busy) at once.
QUEUE_LENGTH = 64
#: Attempts to splice a new trajectory into a running stream before giving up.
SPLICE_ATTEMPTS = 4
#: Longest wait (s) for a live stream (teleop) to brake to rest before a plan that executes starts.
LIVE_BRAKE_WAIT = 2.0
#: Longest a reach request may plan (s), whatever its deadline (routes around obstacles take the longest).
REACH_BUDGET = 5.0
#: Longest a grasp request may plan (s), whatever its deadline.
GRASP_BUDGET = 10.0
#: Reply status of each grasp outcome (keyed by the status's value).
_GRASP_REPLY = {
    "grasped": ReplyStatus.SOLVED,
    "partial": ReplyStatus.PARTIAL,
    "infeasible": ReplyStatus.UNREACHABLE,
    "failed": ReplyStatus.FAILED,
    "timeout": ReplyStatus.TIMEOUT,
}
#: The counter each reply status adds to (the others count only as requests).
_COUNTED = {
    ReplyStatus.REJECTED: "rejected",
    ReplyStatus.FAILED: "failed",
    ReplyStatus.UNAVAILABLE: "unavailable",
    ReplyStatus.TIMEOUT: "timeout",
    ReplyStatus.STOPPED: "stopped",
}


class PlanWorker:
    """Answers plan requests; see the module docstring.

    Parameters
    ----------
    motion : MotionPlanner
    streamer : SetpointStreamer
    intake : StateIntake
        The followed controller and its measured state.
    brake : Brake, optional
        Brakes the stream for a stop request (default: a new one).
    plan_key : str
        The robot's own plan key (``<prefix>/plan``): only a query on exactly this key executes or stops.
    on_change : callable, optional
        Called after a trajectory was handed to the streamer (status update).
    deadline : float
        Requests that waited longer than this (s), or than their own ``timeout``, before the
        planner took them are dropped unsolved: their caller has given up.
    reach_budget, grasp_budget : float
        Longest (s) one reach or grasp request may plan before it is abandoned (``"timeout"``).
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
        brake: Brake | None = None,
        plan_key: str = "",
        on_change: Callable[[], None] | None = None,
        deadline: float = 10.0,
        reach_budget: float = REACH_BUDGET,
        grasp_budget: float = GRASP_BUDGET,
        clock: Callable[[], float] = time.monotonic,
        recorder=None,
        environment: EnvironmentIntake | None = None,
    ):
        for name, value in (("deadline", deadline), ("reach_budget", reach_budget), ("grasp_budget", grasp_budget)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value <= 600.0:
                raise InvalidInputError(f"{name}: must be in (0, 600] s, got {value!r}")
        self.motion = motion
        self.environment = environment or EnvironmentIntake(motion.robot, motion.reach.environment, clock=clock)
        self._recorder = recorder
        self.streamer = streamer
        self.intake = intake
        self.brake = brake or Brake(motion, streamer, on_change=on_change, recorder=recorder)
        self.plan_key = plan_key
        self.deadline = float(deadline)
        self.reach_budget = float(reach_budget)
        self.grasp_budget = float(grasp_budget)
        self._on_change = on_change
        self._clock = clock
        self.queue: queue.Queue = queue.Queue(maxsize=QUEUE_LENGTH)
        self.busy = threading.Lock()  # held while a request is being planned
        self._lock = threading.Lock()
        self._counters = dict.fromkeys(
            ("requests", "rejected", "busy", "dropped", "unavailable", "failed", "timeout", "stopped", "stops"), 0
        )
        #: How long the last plan of each kind took (s): the splice lead of the next (:func:`planner.splice_lead`).
        self._planning_seconds = {"reach": 0.01, "grasp": 1.0}
        #: Called when an execute request starts planning and again just before its trajectory is handed to the
        #: stream (the service points it at teleop: its commands received until then are dropped).
        self.on_execute: Callable[[], None] | None = None

    def counters(self) -> dict:
        """``requests``, ``rejected``, ``busy``, ``dropped``, ``unavailable``, ``failed``, ``timeout``,
        ``stopped`` (execute requests a stop overtook) and ``stops`` (stop requests) so far."""
        with self._lock:
            return dict(self._counters)

    def _count(self, key: str) -> None:
        with self._lock:
            self._counters[key] += 1

    def _tally(self, reply: dict) -> dict:
        """Count a reply by its status; returns it."""
        counter = _COUNTED.get(reply["status"])
        if counter is not None:
            self._count(counter)
        return reply

    # ------------------------------------------------------------------ zenoh side

    def submit(self, query, reply: Callable[[object, dict], None]) -> None:
        """Take a zenoh query (on zenoh's thread): answer at once what needs no planning, queue the rest."""
        received, epoch = self._clock(), self.streamer.epoch()
        payload = b"" if query.payload is None else query.payload.to_bytes()
        answer, request = self.triage(payload, str(query.key_expr))
        if answer is None:
            try:
                self.queue.put_nowait((query, request, received, epoch))
                return
            except queue.Full:
                self._count("busy")
                answer = rejected(messages.request_id_of(payload), f"busy: {QUEUE_LENGTH} requests are waiting")
        with query:
            reply(query, answer)

    def triage(self, payload: bytes, key: str) -> tuple[dict | None, messages.PlanRequest | None]:
        """``(answer, request)``: the immediate answer to a request payload sent to ``key``, or ``(None,
        request)`` when the parsed request is to be planned.

        Counts the request. Bad requests are rejected, a stop is braked here, and an execute request on
        any key expression other than :attr:`plan_key` is rejected (a query that may reach several robots
        is planned, never executed).
        """
        self._count("requests")
        try:
            request = messages.parse_plan_request(payload)
        except InvalidInputError as exc:
            return self._tally(rejected(messages.request_id_of(payload), str(exc))), None
        own = not self.plan_key or key == self.plan_key
        if request.kind == "stop":
            self._count("stops")
            if not own:
                why = f"stop: sent to {key!r}; a stop is taken only on the robot's own key {self.plan_key!r}"
                return self._tally(rejected(request.id, why)), request
            return self.stop(request), request
        if request.execute and not own:
            why = (
                f"execute: the query's key expression {key!r} is not the robot's own key {self.plan_key!r}; "
                "a query that may reach several robots is planned only without execute"
            )
            return self._tally(rejected(request.id, why)), request
        return None, request

    def respond(self, payload: bytes, key: str | None = None) -> dict:
        """The reply to one request payload sent to ``key`` (default: the robot's own plan key), planned on
        the caller's thread: what :meth:`submit` and :meth:`run` do together, without zenoh."""
        received, epoch = self._clock(), self.streamer.epoch()
        answer, request = self.triage(payload, self.plan_key if key is None else key)
        return answer if answer is not None else self.answer(request, received, epoch)

    def run(self, stop: threading.Event, reply: Callable[[object, dict], None]) -> None:
        """Answer queued queries until ``stop`` is set, then refuse what is still waiting."""
        while not stop.is_set():
            try:
                query, request, received, epoch = self.queue.get(timeout=0.1)
            except queue.Empty:
                continue
            with query:
                reply(query, self.answer(request, received, epoch))
        while True:
            try:
                query, request, _, _ = self.queue.get_nowait()
            except queue.Empty:
                return
            with query:
                reply(query, self._tally(rejected(request.id, "the service is shutting down")))

    def answer(self, request: messages.PlanRequest, received: float, epoch: int) -> dict:
        """The reply to one queued request received at ``received`` (the worker's clock) in the stream's
        ``epoch``; a bug never takes the service down."""
        try:
            reply = self.handle(request, received, epoch)
        except Exception as exc:
            log.exception("plan request failed")
            reply = {
                **rejected(request.id, f"internal error: {type(exc).__name__}: {exc}"),
                "status": ReplyStatus.FAILED,
            }
        return self._tally(reply)

    # ------------------------------------------------------------------ planning

    def handle(self, request: messages.PlanRequest, received: float, epoch: int) -> dict:
        """Plan one parsed reach or grasp request received at ``received`` in the stream's ``epoch`` (a stop
        since voids its execution); the reply message (dict)."""
        now = self._clock()
        waited = now - received
        deadline = self.deadline if request.timeout is None else min(self.deadline, request.timeout)
        if waited > deadline:
            self._count("dropped")
            return rejected(request.id, f"dropped: it waited {waited:.3f} s, longer than its deadline {deadline:g} s")
        budget = min(deadline - waited, self.grasp_budget if request.kind == "grasp" else self.reach_budget)
        until = time.monotonic() + budget  # the planner's deadline (time.monotonic)
        try:
            environment = request.environment or self.environment.current()
        except StaleEnvironmentError as exc:
            return unavailable(
                request.id,
                f"{exc}; nothing was planned; publish the map again or send an 'environment' with the request",
            )
        with self.busy:
            if request.execute and self.on_execute is not None:
                self.on_execute()  # teleop stops driving (and its dead-man braking) while this is planned
            try:
                return self._plan(request, environment, until, budget, epoch)
            except InvalidInputError as exc:
                return rejected(request.id, str(exc))

    def _point(self, lead: float, request: messages.PlanRequest) -> StreamPoint:
        """Where a plan starts, ``lead`` s ahead of the stream; a live stream (teleop) is braked to rest first
        when the plan is to execute (nothing is spliced into a live stream)."""
        point = self.streamer.point(lead)
        if point.live is None or not request.execute:
            return point
        self.streamer.brake_live(f"a goal request ({request.id})")
        if not self.streamer.wait_live_end(LIVE_BRAKE_WAIT):
            log.warning("%s did not come to rest in %g s", point.live, LIVE_BRAKE_WAIT)
        return self.streamer.point(lead)

    def start_for(self, point: StreamPoint, execute: bool) -> StartChoice:
        """The one start rule (:func:`planner.choose_start`) with this worker's intake and stream."""
        return start_for(point, self.intake, self.streamer, execute)

    def _plan(self, request: messages.PlanRequest, environment, until: float, budget: float, epoch: int) -> dict:
        """Plan a goal or a grasp from where the robot will be (:meth:`planner.MotionPlanner.plan_to`), and
        stream the motion when it may be executed, spliced in by :func:`planner.splice_lead`."""
        goal = request.grasp if request.kind == "grasp" else request.goal
        for attempt in range(SPLICE_ATTEMPTS):
            t0 = time.perf_counter()
            point = self._point(splice_lead(self._planning_seconds[request.kind], attempt), request)
            start = self.start_for(point, request.execute)
            if start.state is None:
                return unavailable(request.id, f"{start.why}; nothing was executed; plan-only requests still work")
            result = self.motion.plan_to(
                start.state, goal, execute=request.execute, environment=environment, deadline=until
            )
            self._planning_seconds[request.kind] = time.perf_counter() - t0
            reply = (
                reply_from_grasp(request.id, result) if request.kind == "grasp" else reply_from_plan(request.id, result)
            )
            if reply["status"] == ReplyStatus.TIMEOUT:
                reply["message"] = f"abandoned: the planning budget of {budget:.3g} s ran out ({reply['message']})"
                return reply
            if not request.execute:
                return reply
            if point.epoch != epoch:
                return self._overtaken(reply, epoch)
            if result.executable is None:
                reply["message"] = result.why_not_executed()
                return reply
            outcome = self._install(request.id, result.executable, point, start.controller, reply, request.goal)
            if outcome is not None:
                return outcome
        what = "the grasp's approach" if request.kind == "grasp" else "the new trajectory"
        return {
            **rejected(request.id, f"could not splice {what} into the running stream; try again"),
            "status": ReplyStatus.FAILED,
        }

    def _install(self, request_id: str, traj, point: StreamPoint, controller, reply: dict, goal) -> dict | None:
        """Hand a trajectory to the stream: the executed reply, the reply saying a stop overtook it, or None when
        the stream moved past the point meanwhile (plan again)."""
        if self.on_execute is not None:
            self.on_execute()  # whoever else drives the stream (teleop) loses it, before it is taken
        if self.streamer.install(request_id, traj, point, controller):
            if self._recorder is not None:
                if goal is None:
                    self._recorder.on_plan(request_id, traj, traj.tip_position[-1])
                else:
                    self._recorder.on_plan(request_id, traj, goal.position, goal.direction)
            reply["trajectory"] = {"id": request_id, "duration": traj.duration, "samples": traj.n_samples}
            if self._on_change is not None:
                self._on_change()
            return reply
        if self.streamer.cancelled(point) is not None:
            return self._overtaken(reply, point)
        log.info("stream moved past the splice point while planning %s; planning again", request_id)
        return None

    def _overtaken(self, reply: dict, since: StreamPoint | int) -> dict:
        """The reply to an execute request that a stop (or the controller's loss) overtook: planned, not executed."""
        why = self.streamer.cancelled(since) or "a stop"
        return {
            **reply,
            "status": ReplyStatus.STOPPED,
            "message": f"planned ({reply['message']}), but not executed: overtaken by {why}",
            "trajectory": None,
        }

    def stop(self, request: messages.PlanRequest) -> dict:
        """Brake the running motion to rest within the limits (on the caller's thread: never queued)."""
        outcome = self.brake(request.id, f"a stop request ({request.id})")
        reply = {**rejected(request.id, outcome.message), "status": ReplyStatus.STOPPED}
        if outcome.status == BrakeStatus.HALTED:
            reply["status"] = ReplyStatus.FAILED
        elif outcome.trajectory is not None:
            traj = outcome.trajectory
            reply["trajectory"] = {"id": request.id, "duration": traj.duration, "samples": traj.n_samples}
        elif outcome.duration is not None:  # braked tick by tick: one setpoint per tick until at rest
            samples = max(1, math.ceil(outcome.duration * self.motion.rate_hz - 1e-9))
            reply["trajectory"] = {"id": request.id, "duration": outcome.duration, "samples": samples}
        return self._tally(reply) if reply["status"] == ReplyStatus.FAILED else reply


def reply_from_plan(request_id: str, plan: MotionPlan) -> dict:
    """The reply message of a goal's :class:`planner.MotionPlan` (not yet executed)."""
    reach = plan.reaches[0]
    return {
        "id": request_id,
        "status": ReplyStatus(plan.status),
        "message": plan.message,
        "config": reach.config,
        "section_lengths": reach.section_lengths,
        "cable_lengths": reach.cable_lengths,
        "position_error": reach.position_error,
        "direction_error": reach.direction_error,
        "solve_time": reach.solve_time,
        "solver": reach.solver,
        "wrap_angle": None,
        "clearance": None,
        "environment_clearance": _finite(min(reach.clearance, plan.clearance)),
        "via": plan.via,
        "trajectory": None,
    }


def reply_from_grasp(request_id: str, result: GraspResult) -> dict:
    """The reply message of a :class:`planner.GraspResult` (not yet executed)."""
    return {
        **rejected(request_id, result.reason),
        "status": _GRASP_REPLY[result.status],
        "config": result.config,
        "section_lengths": result.section_lengths,
        "cable_lengths": result.cable_lengths,
        "wrap_angle": result.wrap_angle,
        "clearance": result.clearance,
        "environment_clearance": _finite(result.environment_clearance),
        "solve_time": result.solve_time,
    }


def _finite(value: float) -> float | None:
    """A clearance for a reply: None for inf (nothing to keep clear of)."""
    return float(value) if value is not None and value < float("inf") else None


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
        "solver": None,
        "wrap_angle": None,
        "clearance": None,
        "environment_clearance": None,
        "via": 0,
        "trajectory": None,
    }


def unavailable(request_id: str | None, why: str) -> dict:
    """A reply for a request the service cannot serve now (status "unavailable")."""
    return {**rejected(request_id, f"unavailable: {why}"), "status": ReplyStatus.UNAVAILABLE}
