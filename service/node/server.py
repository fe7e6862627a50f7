"""The planner service: zenoh in, planner calls, zenoh out.

Keys under the prefix (``continuum/<robot>`` by default; see docs/protocol.md):

``<prefix>/plan``                 queryable: plan (and optionally execute) a goal, or stop
``<prefix>/setpoints``            publisher: one tangled cable setpoint per control tick
``<prefix>/state``                subscriber: measured tangled cable lengths
``<prefix>/status``               publisher and queryable: what the service is doing
``<prefix>/environment``          subscriber (and queried at start): the map of obstacles and mount
``<prefix>/environment/alive``    liveliness token of the map's publisher (watched: no token, stale map)
``<prefix>/teleop``               subscriber: operator commands (joystick modes)
``<prefix>/alive/<session>``      liveliness token of this service session (others watched: one owner)
``<prefix>/controller/alive/<id>``  liveliness token of the robot's controller (watched: it is followed)

:class:`PlannerService` only wires its roles to zenoh: the
:class:`~service.node.plan_worker.PlanWorker` (requests -> :class:`planner.MotionPlanner`),
the :class:`~service.node.streamer.SetpointStreamer` (trajectories -> setpoints, with
the safety gate), the :class:`~service.node.brake.Brake` (stop requests, the controller's loss),
the :class:`~service.node.state_intake.StateIntake` (the followed controller and its measured
state) and the :class:`~service.node.environment_intake.EnvironmentIntake` (the map in
force). It holds no kinematics. One service owns a prefix, for its whole life: a second one on
the same prefix refuses to start, and when two owners meet later (two services started apart,
then linked), the one with the smaller session id keeps the prefix and the other halts its
stream at once and reports it (:attr:`PlannerService.lost`).
"""

from __future__ import annotations

import logging
import sys
import threading
import time

import zenoh

from planner import InvalidInputError, MotionPlanner
from planner.robot import as_robot
from service.node.brake import Brake
from service.node.environment_intake import EnvironmentIntake
from service.node.plan_worker import GRASP_BUDGET, REACH_BUDGET, PlanWorker
from service.node.state_intake import StateIntake
from service.node.streamer import SetpointStreamer
from service.node.teleop_worker import DEADMAN, TeleopWorker
from service.protocol import messages
from service.protocol.transport import (
    JSON,
    controller_tokens,
    default_prefix,
    environment_token,
    last_chunk,
    live_tokens,
    service_token,
)

log = logging.getLogger(__name__)

#: How long (s) a starting service looks for another live owner of its prefix.
OWNER_SEARCH = 1.0
#: The interpreter's thread switch interval while a service runs (s; Python's default is 5 ms).
SWITCH_INTERVAL = 0.0005
#: How long (s) the service waits at start for a publisher to answer with the map it holds.
ENVIRONMENT_FETCH = 0.5


class PrefixTakenError(RuntimeError):
    """Another planner service already owns the prefix (its liveliness token is alive)."""


class PlannerService:
    """Serve plan requests for one robot and stream setpoints to its controller.

    Parameters
    ----------
    robot : Robot or RobotModel
    session : zenoh.Session
        An open session; the service declares its entities on it and undeclares
        them in :meth:`close` (the session itself stays the caller's).
    prefix : str, optional
        Key prefix; default ``continuum/<robot name>``.
    rate_hz : float
        Control rate of the setpoint stream (Hz), 1 to 10000.
    state_timeout : float
        A measured state older than this (s) is stale: an execute request from rest is then
        unavailable, and a plan-only one starts from the last commanded setpoint.
    status_period : float
        Period of the periodic status message (s).
    deadline : float
        A request that waited longer than this (s) before the planner could take it,
        or longer than its own ``timeout``, is dropped unsolved (its caller has gone;
        zenoh's default query timeout is 10 s).
    deadman : float
        Teleop: seconds without an operator command after which a moving trunk brakes to rest.
    reach_budget, grasp_budget : float
        Longest (s) one reach or grasp request may plan before it is abandoned (``"timeout"``).
    motion : MotionPlanner, optional
        The motion planner to use (default: a new one for ``robot`` at ``rate_hz``).
    recorder : planner.view.ServiceRecorder, optional
        Sees every published setpoint, every measured state and every trajectory handed to the
        stream (a 3-D recording); the caller closes it after the service.
    """

    def __init__(
        self,
        robot,
        session: zenoh.Session,
        *,
        prefix: str | None = None,
        rate_hz: float = 500.0,
        state_timeout: float = 0.5,
        status_period: float = 1.0,
        deadline: float = 10.0,
        motion: MotionPlanner | None = None,
        recorder=None,
        deadman: float = DEADMAN,
        reach_budget: float = REACH_BUDGET,
        grasp_budget: float = GRASP_BUDGET,
    ):
        if not (isinstance(rate_hz, (int, float)) and 1.0 <= rate_hz <= 10_000.0):
            raise InvalidInputError(f"rate_hz: must be between 1 and 10000 Hz, got {rate_hz!r}")
        self.robot = as_robot(robot)
        self.prefix = prefix or default_prefix(self.robot.name)
        self.rate_hz = float(rate_hz)
        self.status_period = float(status_period)
        self._session = session
        if motion is not None and motion.rate_hz != self.rate_hz:
            raise InvalidInputError(f"motion: plans at {motion.rate_hz} Hz, the stream runs at {rate_hz} Hz")
        self.motion = motion if motion is not None else MotionPlanner(self.robot, rate_hz=self.rate_hz)
        self.session_id = str(session.info.zid())
        self.streamer = SetpointStreamer(
            self.robot,
            self._put_setpoint,
            rate_hz=self.rate_hz,
            session=self.session_id,
            on_change=self._status_changed,
            recorder=recorder,
            publish_final=self._put_final_setpoint,
        )
        self.intake = StateIntake(self.robot, state_timeout=state_timeout, recorder=recorder)
        self.environment = EnvironmentIntake(self.robot, self.motion.reach.environment)
        self.brake = Brake(
            self.motion,
            self.streamer,
            on_brake=lambda _label: self.teleop.preempt(),
            on_change=self._status_changed,
            recorder=recorder,
        )
        self.worker = PlanWorker(
            self.motion,
            self.streamer,
            self.intake,
            brake=self.brake,
            plan_key=f"{self.prefix}/plan",
            on_change=self._status_changed,
            deadline=deadline,
            reach_budget=reach_budget,
            grasp_budget=grasp_budget,
            recorder=recorder,
            environment=self.environment,
        )
        self.teleop = TeleopWorker(
            self.motion, self.streamer, self.environment, self.intake, self.brake, deadman=deadman
        )
        self.worker.on_execute = self.teleop.preempt
        #: Why this service gave its prefix up (another owner with a smaller session id appeared); None while
        #: it owns it. :attr:`lost_event` is set at the same time.
        self.lost: str | None = None
        self.lost_event = threading.Event()
        self._stop = threading.Event()
        self._status_due = threading.Event()  # (set on every change: the status thread publishes it)
        self._entities = []
        self._withdrawable = []  # what a service that lost its prefix undeclares at once
        self._threads: list[threading.Thread] = []
        self._pub = None
        self._final_pub = None
        self._status_pub = None

    # ------------------------------------------------------------------ life cycle

    def start(self) -> PlannerService:
        """Declare the zenoh entities and start the streaming, planning and status threads.

        Raises
        ------
        PrefixTakenError
            Another service's liveliness token is alive on the prefix (when two start at once,
            both see each other and the one with the larger session id gives way).
        """
        # The streaming thread needs the interpreter at every control tick; with Python's default 5 ms switch
        # interval a busy planning or teleop thread would hold it for several ticks.
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL))
        s = self._session
        others = live_tokens(s, f"{self.prefix}/alive/*", timeout=OWNER_SEARCH)
        if others:
            raise PrefixTakenError(_taken(self.prefix, others))
        self._pub = s.declare_publisher(
            f"{self.prefix}/setpoints",
            encoding=JSON,
            # A congested or stalled subscriber loses setpoints (the gap in seq tells it) rather than
            # holding up the stream for every other one.
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        # The final setpoint of a trajectory is the rest a controller holds: it is never dropped (blocking
        # for one message at the end of a stream holds up nothing that follows it).
        self._final_pub = s.declare_publisher(
            f"{self.prefix}/setpoints",
            encoding=JSON,
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )
        self._status_pub = s.declare_publisher(f"{self.prefix}/status", encoding=JSON)
        plan = s.declare_queryable(f"{self.prefix}/plan", lambda q: self.worker.submit(q, self._reply_plan))
        self._entities = [
            self._pub,
            self._final_pub,
            self._status_pub,
            plan,
            s.declare_queryable(f"{self.prefix}/status", self._on_status_query),
            s.declare_subscriber(
                f"{self.prefix}/state", lambda sample: self.intake.on_payload(sample.payload.to_bytes())
            ),
            s.liveliness().declare_subscriber(controller_tokens(self.prefix), self._on_controller, history=True),
            s.declare_subscriber(f"{self.prefix}/environment", self._on_environment),
            s.declare_subscriber(
                f"{self.prefix}/teleop", lambda sample: self.teleop.on_payload(sample.payload.to_bytes())
            ),
            s.liveliness().declare_subscriber(
                environment_token(self.prefix), self._on_environment_publisher, history=True
            ),
            # every other owner that appears from now on, for the life of the service
            s.liveliness().declare_subscriber(f"{self.prefix}/alive/*", self._on_owner),
        ]
        self._fetch_environment()
        # The token last: once a client sees it, the service answers. Two services starting at once both
        # see each other's tokens now, and the one with the larger session id gives way.
        token = s.liveliness().declare_token(service_token(self.prefix, self.session_id))
        self._entities.append(token)
        self._withdrawable = [token, plan]
        time.sleep(0.1)
        mine = service_token(self.prefix, self.session_id)
        rivals = [k for k in live_tokens(s, f"{self.prefix}/alive/*", timeout=OWNER_SEARCH) if k != mine]
        if any(last_chunk(k) < self.session_id for k in rivals):
            self.close()
            raise PrefixTakenError(_taken(self.prefix, rivals))
        for name, target in (
            ("setpoint-stream", lambda: self.streamer.run(self._stop)),
            ("planner", lambda: self.worker.run(self._stop, self._reply_plan)),
            ("status", self._status_loop),
            ("teleop", lambda: self.teleop.run(self._stop)),
        ):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        log.info(
            "serving %s on %s/* at %.0f Hz (session %s)", self.robot.name, self.prefix, self.rate_hz, self.session_id
        )
        return self

    def close(self) -> None:
        """Stop streaming and undeclare every zenoh entity (idempotent)."""
        self._stop.set()
        self._status_due.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads = []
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

    # ------------------------------------------------------------------ the controller and other owners

    def _on_controller(self, sample: zenoh.Sample) -> None:
        """A controller's token came or went: the one followed going brakes the stream at once."""
        controller = last_chunk(str(sample.key_expr))
        lost = self.intake.on_token(controller, sample.kind != zenoh.SampleKind.DELETE)
        if lost is not None and not self._stop.is_set():  # (closing: the stream has ended with its thread)
            self.brake(f"controller-{lost}-gone", f"the loss of controller {lost}")
        self._status_changed()

    def _on_owner(self, sample: zenoh.Sample) -> None:
        """Another service's token on the prefix: the smaller session id keeps it, the other gives way."""
        other = last_chunk(str(sample.key_expr))
        if sample.kind == zenoh.SampleKind.DELETE or other == self.session_id or self.lost is not None:
            return
        if other > self.session_id:
            log.warning("another planner service (session %s) appeared on %s; it gives way", other, self.prefix)
            return
        self.lost = (
            f"another planner service (session {other}) owns {self.prefix} too and keeps it (its session id is "
            f"the smaller); this one stopped streaming"
        )
        self.streamer.halt(self.lost)
        log.error("%s", self.lost)
        self.lost_event.set()
        # undeclared off zenoh's callback thread: the token and the plan queryable go at once
        threading.Thread(target=self._withdraw, name="withdraw", daemon=True).start()

    def _withdraw(self) -> None:
        for entity in self._withdrawable:
            try:
                entity.undeclare()
            except zenoh.ZError as exc:
                log.debug("undeclare: %s", exc)
        self._entities = [e for e in self._entities if e not in self._withdrawable]
        self._withdrawable = []

    # ------------------------------------------------------------------ environment

    def _on_environment(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.environment.on_payload(sample.payload.to_bytes())
            self._status_changed()

    def _on_environment_publisher(self, sample: zenoh.Sample) -> None:
        alive = sample.kind != zenoh.SampleKind.DELETE
        self.environment.on_liveliness(str(sample.key_expr), alive)
        if alive:  # a map put before the token was seen was refused: fetch it (off zenoh's callback thread)
            threading.Thread(target=self._fetch_environment, name="environment-fetch", daemon=True).start()
        self._status_changed()

    def _fetch_environment(self) -> None:
        """Ask for the map a publisher already holds (it answers queries on ``<prefix>/environment``)."""
        try:
            for reply in self._session.get(f"{self.prefix}/environment", timeout=ENVIRONMENT_FETCH):
                if reply.ok is not None:
                    self.environment.on_payload(reply.ok.payload.to_bytes())
        except zenoh.ZError as exc:
            log.info("could not query the environment map: %s", exc)

    # ------------------------------------------------------------------ status

    def status(self) -> dict:
        """The service's current status message (see docs/protocol.md)."""
        stream = self.streamer.snapshot()
        age = self.intake.age()
        return {
            "robot": self.robot.name,
            "session": self.session_id,
            "state": "executing" if stream["executing"] else ("lost" if self.lost else "idle"),
            "trajectory": stream["trajectory"],
            "streaming_to": stream["streaming_to"],
            "seq": stream["seq"],
            "last_error": stream["last_error"],
            **self.intake.snapshot(),
            "lost": self.lost,
            "counters": {
                **self.worker.counters(),
                **self.intake.counters(),
                **self.environment.counters(),
                **self.teleop.counters(),
                "published": stream["published"],
            },
            "teleop": self.teleop.snapshot(),
            "environment": self.environment.snapshot(),
            "measured_state_age": None if age is None else round(age, 4),
        }

    def _publish_status(self) -> None:
        if self._status_pub is None:
            return
        try:
            self._status_pub.put(messages.encode(self.status()))
        except zenoh.ZError as exc:
            log.debug("status publish failed: %s", exc)

    def _status_changed(self) -> None:
        """A change of state: the status thread publishes it at once (not the caller, who may be about to start
        a stream: building the status takes longer than a control tick)."""
        self._status_due.set()

    def _status_loop(self) -> None:
        """Publish the status on every change and every ``status_period`` s otherwise."""
        while True:
            self._status_due.wait(self.status_period)
            self._status_due.clear()
            if self._stop.is_set():
                return
            self._publish_status()

    def _on_status_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(f"{self.prefix}/status", messages.encode(self.status()), encoding=JSON)
        except zenoh.ZError as exc:
            log.info("could not reply to a status query: %s", exc)

    def _reply_plan(self, query: zenoh.Query, reply: dict) -> None:
        try:
            query.reply(f"{self.prefix}/plan", messages.encode(reply), encoding=JSON)
        except zenoh.ZError as exc:  # the caller has gone (timed out)
            log.info("could not reply to a plan request: %s", exc)

    def _put_setpoint(self, payload: bytes) -> None:
        self._pub.put(payload)

    def _put_final_setpoint(self, payload: bytes) -> None:
        self._final_pub.put(payload)


def _taken(prefix: str, tokens: list[str]) -> str:
    sessions = ", ".join(sorted(last_chunk(t) for t in tokens))
    return (
        f"another planner service owns {prefix} (live session {sessions}); stop it first, or give this one "
        "another --prefix"
    )
