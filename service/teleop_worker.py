"""Teleop worker: operator commands from ``<prefix>/teleop`` to spliced, jerk-limited motion.

The subscriber callback only parses and keeps the latest command (never raises; bad ones are counted).
The worker thread takes the latest command at up to :data:`TELEOP_RATE` Hz (faster bursts are coalesced:
only the newest matters), maps it to a shape (:class:`planner.Teleop`), checks the shape against the
environment in force, plans a jerk-limited trajectory to it from the commanded state a few ticks ahead
of the stream (Ruckig, from that state's velocity and acceleration, so a deflection jump is as smooth as
the limits make it) and splices it in. The trajectory passes the same checks as any other (limits,
rates, every sample against the environment) and the streamer's gate.

A goal or grasp request that executes, and every brake (a stop request, the controller's loss),
preempts teleop: commands received before it are dropped (for a request: when it starts planning and
again when its trajectory is handed to the stream), the next one takes over again (spliced just the
same). When no command arrives for ``deadman`` seconds while teleop is moving the trunk, it brakes to
rest within the limits and holds there. Teleop never waits for the plan worker: it plans on its own
thread, from the same start rule (:func:`service.plan_worker.start_for`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from planner import InvalidInputError, MotionPlanner, Teleop, TrajectoryError, Waypoints, plan_trajectory
from planner.environment import environment_clearance, least_clearances
from planner.kinematics import configs_from_section_lengths
from service import messages
from service.brake import Brake
from service.environment_intake import EnvironmentIntake, StaleEnvironmentError
from service.plan_worker import start_for
from service.state_intake import StateIntake
from service.streamer import SetpointStreamer

log = logging.getLogger(__name__)

#: Most shapes per second the worker plans from operator commands.
TELEOP_RATE = 100.0
#: Default dead-man timeout (s).
DEADMAN = 0.5
#: A command's trajectory is spliced in this far ahead of the stream: the margin (s) plus this many times
#: the last command's planning time (planning must finish before the stream reaches the splice).
LEAD_MARGIN = 0.004
LEAD_FACTOR = 1.5


class TeleopWorker:
    """Turns the newest operator command into a spliced trajectory.

    Parameters
    ----------
    motion : MotionPlanner
        Its robot, rate and limits.
    streamer : SetpointStreamer
    environment : EnvironmentIntake
        The map in force (a stale map stops teleop like any plan).
    intake : StateIntake
        The followed controller and its measured state (a motion from rest starts there).
    brake : Brake
        Brakes the stream (the dead-man).
    deadman : float
        Seconds without a command after which a moving trunk brakes to rest (> 0).
    clock : callable
        ``time.monotonic`` by default.
    """

    def __init__(
        self,
        motion: MotionPlanner,
        streamer: SetpointStreamer,
        environment: EnvironmentIntake,
        intake: StateIntake,
        brake: Brake,
        *,
        deadman: float = DEADMAN,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not (isinstance(deadman, (int, float)) and 0.0 < deadman <= 60.0):
            raise InvalidInputError(f"deadman: must be in (0, 60] s, got {deadman!r}")
        self.motion = motion
        self.robot = motion.robot
        self.teleop = Teleop(self.robot, reach=motion.reach)
        self.streamer = streamer
        self.environment = environment
        self.intake = intake
        self.brake = brake
        self.deadman = float(deadman)
        self._clock = clock
        self._lock = threading.Lock()
        # Held across "was teleop preempted?" and the install that depends on it, and by a preemption:
        # a goal or a brake that takes the stream is either before both or after both. (Not ``_lock``:
        # an install from rest publishes the status, which reads this worker's snapshot.)
        self._handover = threading.Lock()
        self._wake = threading.Event()
        self._latest = None  # (received at, command)
        self._target = None  # the shape teleop last commanded (velocity commands integrate on it)
        self._last_command_at = None
        self._active = False  # teleop trajectories are being streamed
        self._preempted_at = -float("inf")
        self._plan_seconds = 0.005
        self._count = 0
        self._counters = {"teleop": 0, "bad_teleop": 0, "teleop_refused": 0, "teleop_holds": 0}
        self._last_refusal: str | None = None
        self._mode = None

    # ------------------------------------------------------------------ zenoh side

    def on_payload(self, payload: bytes) -> None:
        """Take one ``<prefix>/teleop`` payload (never raises)."""
        try:
            command = messages.parse_teleop(payload, self.robot.n_sections)
        except (InvalidInputError, ValueError, OverflowError, RecursionError) as exc:
            with self._lock:
                self._counters["bad_teleop"] += 1
                count = self._counters["bad_teleop"]
            if count <= 10 or count % 1000 == 0:
                log.warning("dropped teleop message #%d: %s", count, exc)
            return
        with self._lock:
            self._counters["teleop"] += 1
            self._latest = (self._clock(), command)
        self._wake.set()

    def preempt(self) -> None:
        """A goal request took the stream: drop what teleop was doing and commands received until now."""
        with self._handover, self._lock:
            self._preempted_at = self._clock()
            self._latest = None
            self._target = None
            self._active = False

    def snapshot(self) -> dict:
        """For the status message."""
        with self._lock:
            age = None if self._last_command_at is None else self._clock() - self._last_command_at
            return {
                "active": self._active,
                "mode": self._mode,
                "deadman": self.deadman,
                "last_command_age": None if age is None else round(age, 3),
                "last_refusal": self._last_refusal,
            }

    def counters(self) -> dict:
        with self._lock:
            return dict(self._counters)

    # ------------------------------------------------------------------ the worker thread

    def run(self, stop: threading.Event) -> None:
        """Plan from the newest command at up to TELEOP_RATE Hz, and brake on the dead-man, until ``stop``."""
        period = 1.0 / TELEOP_RATE
        while not stop.is_set():
            self._wake.wait(timeout=period)
            self._wake.clear()
            began = time.perf_counter()
            try:
                self.step()
            except Exception:  # a bug must not end teleop for the session: log it, keep serving
                log.exception("teleop step failed")
            rest = period - (time.perf_counter() - began)
            if rest > 0:
                stop.wait(rest)

    def step(self) -> None:
        """One round: the newest command if there is one, else the dead-man check."""
        with self._lock:
            latest, self._latest = self._latest, None
            preempted_at = self._preempted_at
        now = self._clock()
        if latest is not None and latest[0] > preempted_at:
            self._follow(latest[1], latest[0])
        elif self._active and self._last_command_at is not None and now - self._last_command_at > self.deadman:
            self._hold()

    def _follow(self, command, received_at: float) -> None:
        t0 = time.perf_counter()
        point = self.streamer.point(LEAD_MARGIN + LEAD_FACTOR * self._plan_seconds)
        start, controller, why = start_for(point, self.intake, self.streamer, execute=True)
        with self._lock:
            base = self._target
            previous = self._last_command_at
            dt = 0.0 if previous is None else received_at - previous
            self._last_command_at = received_at
            self._mode = command.mode
        if start is None:
            self._refuse(f"{why}; teleop moves nothing")
            return
        if base is None:
            base = configs_from_section_lengths(self.robot, start.section_lengths)
        target, _ = self.teleop.shape(command, base, dt)
        try:
            environment = self.environment.current()
        except StaleEnvironmentError as exc:
            self._refuse(f"{exc}; teleop waits for a fresh map")
            return
        if environment_clearance(self.robot, environment, target) < 0.0:
            self._refuse("the commanded shape would enter the environment; holding the last one")
            return
        try:
            traj = plan_trajectory(
                self.robot,
                Waypoints.from_configs(self.robot, target[None]),
                start=start,
                rate_hz=self.motion.rate_hz,
                limits=self.motion.limits,
            )
        except (TrajectoryError, InvalidInputError) as exc:
            self._refuse(f"no trajectory to the commanded shape: {exc}")
            return
        if float(least_clearances(self.robot, environment, traj.config).min()) < 0.0:
            self._refuse("the motion to the commanded shape would enter the environment; holding")
            return
        self._count += 1
        self._plan_seconds = time.perf_counter() - t0
        with self._handover:  # (a preemption is either before the check and the install, or after both)
            with self._lock:
                if received_at <= self._preempted_at:
                    return  # a goal, a grasp or a brake took the stream after this command arrived
            installed = self.streamer.install(f"teleop-{self._count}", traj, point, controller)
            with self._lock:
                if installed:
                    self._target = target
                    self._active = True
                    self._last_refusal = None
                elif self.streamer.cancelled(point) is None and self._latest is None:
                    # the stream passed the splice point while planning: try again unless a newer one came
                    self._latest = (received_at, command)
                    self._last_command_at = previous  # (its velocity step is integrated on the retry)

    def _hold(self) -> None:
        """The dead-man: brake to rest where the trunk is (it holds there)."""
        with self._lock:
            self._active = False
            self._target = None
            self._counters["teleop_holds"] += 1
        if self.streamer.point(0.0).index is None:
            return
        log.info("teleop: no command for %.2f s; braking to rest", self.deadman)
        self.brake("teleop-hold", "the teleop dead-man")

    def _refuse(self, why: str) -> None:
        with self._lock:
            self._counters["teleop_refused"] += 1
            self._last_refusal = why
            count = self._counters["teleop_refused"]
        if count <= 10 or count % 1000 == 0:
            log.warning("teleop command refused (#%d): %s", count, why)
