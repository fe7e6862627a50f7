"""Teleop worker: operator commands from ``<prefix>/teleop`` to a live target the stream tracks every tick.

The subscriber callback only parses and keeps the newest command (never raises; bad ones are counted).
The worker thread, woken by every command and at :data:`TELEOP_RATE` Hz otherwise, turns the held
command into the next target (:class:`planner.TeleopFollower`: the mode's shape, a rate command moving
the target, the environment check every planned motion gets) and hands it to the live stream
(:meth:`SetpointStreamer.follow` once, then :meth:`SetpointStreamer.retarget`): every control tick a
:class:`planner.Tracker` moves the commanded state one tick towards it, jerk-limited from whatever state
it is in and inside every box, so a new command is answered on the next tick and the trunk never stops
between commands. Every sample still passes the streamer's gate.

A goal or grasp request that executes, and every brake (a stop request, the controller's loss),
preempts teleop: the live stream brakes to rest from the next tick and ends, and commands received
before it are dropped; the next command takes over again, from the stream's last setpoint (a running
trajectory is left at the next tick without a jump) or, from rest, by the start rule of every plan
(:func:`planner.choose_start`). When no command arrives for ``deadman`` seconds while teleop
drives the trunk, the live stream brakes to rest and ends.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from planner import InvalidInputError, MotionPlanner, MotionState, TeleopFollower, Tracker, TrackingCoordinates
from planner.kinematics import configs_from_section_lengths, tip_position
from service.node.brake import Brake
from service.node.environment_intake import EnvironmentIntake, StaleEnvironmentError
from service.node.start import start_for
from service.node.state_intake import StateIntake
from service.node.streamer import SetpointStreamer
from service.protocol import messages

log = logging.getLogger(__name__)

#: Teleop steps per second while a command is held (each moves the target; the stream tracks it every tick).
TELEOP_RATE = 100.0
#: Default dead-man timeout (s).
DEADMAN = 0.5
#: Attempts to take over a running trajectory before the command is refused (the stream moved on meanwhile).
FOLLOW_ATTEMPTS = 5
#: Commands kept between two teleop steps (a worker that falls behind still integrates every one it missed).
ARRIVALS = 1024
#: At the dead-man, a rate command let go (its target at rest) may settle onto its target for this long (s)
#: before the stream brakes where it is.
SETTLE = 2.0


class TeleopWorker:
    """Turns the held operator command into the target of a live stream.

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
        self.coordinates = TrackingCoordinates.of(self.robot, motion.limits)
        self.follower = TeleopFollower(motion, self.coordinates)
        # one tracker, reused by every engagement (the stream owns it while teleop streams)
        self.tracker = Tracker(
            self.coordinates, MotionState.at_rest(self.robot.straight_lengths), rate_hz=motion.rate_hz
        )
        self.streamer = streamer
        self.environment = environment
        self.intake = intake
        self.brake = brake
        self.deadman = float(deadman)
        self._clock = clock
        self._lock = threading.Lock()
        # Held across "was teleop preempted?" and the stream change that depends on it, and by a preemption:
        # a goal or a brake that takes the stream is either before both or after both. (Not ``_lock``: a
        # stream that starts from rest publishes the status, which reads this worker's snapshot.)
        self._handover = threading.Lock()
        self._wake = threading.Event()
        self._arrived = deque(maxlen=ARRIVALS)  # (received at, command): every one since the last step, newest last
        self._held = None  # (received at, command): the one being followed
        self._live: str | None = None  # id of the live stream teleop drives
        self._preempted_at = -float("inf")
        self._count = 0
        self._counters = {"teleop": 0, "bad_teleop": 0, "teleop_refused": 0, "teleop_holds": 0, "teleop_limited": 0}
        self._last_refusal: str | None = None
        self._mode = None
        self._tracking: dict | None = None
        self._last_tip = None  # (time, tip of the commanded state) for the achieved speed
        self._followed = None  # the command the live target was last computed from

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
            self._arrived.append((self._clock(), command))
        self._wake.set()

    def preempt(self) -> None:
        """A goal request or a brake took the stream: the live stream brakes to rest, and commands received
        until now are dropped."""
        with self._handover:
            with self._lock:
                self._preempted_at = self._clock()
                self._held = None
                self._arrived.clear()
                live, self._live = self._live, None
            if live is not None:
                self.streamer.brake_live("teleop preempted")

    def snapshot(self) -> dict:
        """For the status message: ``tracking`` has the tracker's last status (``tracking``, ``arrived``,
        ``limited``, ``braking``, ``at_rest``) and, with ``limited``, the box that would have been left."""
        with self._lock:
            held, live = self._held, self._live
            age = None if held is None else self._clock() - held[0]
            out = {
                "active": live is not None,
                "mode": self._mode,
                "deadman": self.deadman,
                "last_command_age": None if age is None else round(age, 3),
                "last_refusal": self._last_refusal,
                "tracking": None if self._tracking is None else dict(self._tracking),
            }
        step = None if live is None else self.streamer.live_step(live)
        if out["tracking"] is not None:
            out["tracking"]["status"] = None if step is None else str(step.status)
            out["tracking"]["box"] = None if step is None else step.limit
        return out

    def counters(self) -> dict:
        with self._lock:
            return dict(self._counters)

    # ------------------------------------------------------------------ the worker thread

    def run(self, stop: threading.Event) -> None:
        """Step on every new command at once and at TELEOP_RATE Hz while one is held, until ``stop``."""
        period = 1.0 / TELEOP_RATE
        next_step = time.monotonic()
        while not stop.is_set():
            self._wake.wait(timeout=max(0.0, next_step - time.monotonic()))
            self._wake.clear()
            next_step = time.monotonic() + period
            try:
                self.step()
            except Exception:  # a bug must not end teleop for the session: log it, keep serving
                log.exception("teleop step failed")

    def step(self) -> None:
        """One round: take the newest command, move the target of the held one, or brake on the dead-man."""
        with self._lock:
            # the newest is followed; the ones before it still moved the target while they were held (a rate
            # command's update integrates them)
            arrived = [a for a in self._arrived if a[0] > self._preempted_at]
            self._arrived.clear()
            between = arrived[:-1]
            if arrived:
                self._held = arrived[-1]
                self._mode = arrived[-1][1].mode
            held = self._held
        if held is None:
            return
        if self._clock() - held[0] > self.deadman:
            self._hold()
            return
        command = held[1]
        if command.mode in ("velocity", "tip") or command != self._followed or self._live is None:
            self._follow(*held, between)  # (else the same shape as last time: the stream is tracking it already)
        self._measure()  # (after: a new command is not held up by it)

    def _follow(self, received_at: float, command, between=()) -> None:
        now = self._clock()
        try:
            environment = self.environment.current()
        except StaleEnvironmentError as exc:
            self._refuse(f"{exc}; teleop waits for a fresh map")
            return
        with self._lock:
            live = self._live
        if live is None:
            self._engage(received_at, command, now, environment)
            return
        try:
            update = self.follower.update(command, received_at, now, environment, between)
        except InvalidInputError as exc:
            self._refuse(str(exc))
            return
        self._note(update, now)
        with self._handover:
            with self._lock:
                if received_at <= self._preempted_at or self._live != live:
                    return
            self._followed = command
            if not self.streamer.retarget(live, update.target):  # it ended (braked, stopped): a new command
                with self._lock:  # starts again
                    if self._live == live:
                        self._live = None
                    self._held = None

    def _engage(self, received_at: float, command, now: float, environment) -> None:
        """Start a live stream for the held command: from rest by the start rule, or taking a running
        trajectory over at the next tick."""
        for _attempt in range(FOLLOW_ATTEMPTS):
            point = self.streamer.point(0.0)
            if point.live is not None:
                self._refuse(f"{point.live} is still braking; teleop takes over when it is at rest")
                return
            choice = start_for(point, self.intake, self.streamer, execute=True)
            if choice.state is None:
                self._refuse(f"{choice.why}; teleop moves nothing")
                return
            start, controller = choice.state, choice.controller
            origin = self.streamer.commanded() if point.index is not None else start
            # (from when the command arrived: a rate command moves the target for the time it took to get here)
            self.follower.engage(configs_from_section_lengths(self.robot, origin.section_lengths), received_at)
            try:
                update = self.follower.update(command, received_at, now, environment)
            except InvalidInputError as exc:
                self._refuse(str(exc))
                return
            self._note(update, now)
            self._count += 1
            live = f"teleop-{self._count}"
            with self._handover:
                with self._lock:
                    if received_at <= self._preempted_at:
                        return  # a goal, a grasp or a brake took the stream after this command arrived
                ok, why = self.streamer.follow(
                    live, self.tracker, update.target, point, None if point.index is not None else start, controller
                )
                if ok:
                    with self._lock:
                        self._live = live
                        self._last_refusal = None
                    self._followed = command
                    return
            if self.streamer.cancelled(point) is not None or "cannot be followed" in why:
                self._refuse(f"teleop could not take the stream: {why}")
                return
        self._refuse(f"teleop could not take the stream: {why}")

    def _measure(self) -> None:
        """The tip speed the stream achieves, between two teleop steps (for the status)."""
        now = self._clock()
        commanded = self.streamer.commanded()
        tip = tip_position(self.robot, configs_from_section_lengths(self.robot, commanded.section_lengths))
        with self._lock:
            last, self._last_tip = self._last_tip, (now, tip)
            if last is not None and now > last[0] and self._tracking is not None:
                self._tracking["tip_speed"] = round(float(np.linalg.norm(tip - last[1]) / (now - last[0])), 6)

    def _note(self, update, now: float) -> None:
        """Keep what the status says of the tracking (the commanded speed, the limit in the way)."""
        with self._lock:
            if update.limited_by is not None:
                self._counters["teleop_limited"] += 1
            if update.refused is not None:
                self._counters["teleop_refused"] += 1
            self._last_refusal = update.refused
            speed = update.commanded_tip_speed
            self._tracking = {
                "commanded_tip_speed": None if speed is None else round(speed, 6),
                "tip_speed": None if self._tracking is None else self._tracking.get("tip_speed"),
                "limited_by": update.limited_by,
            }

    def _hold(self) -> None:
        """The dead-man: the live stream brakes to rest (and ends there). A rate command let go (its target
        stopped where it got to) settles onto that target, within SETTLE s, so the tip ends where the command
        took it instead of overshooting it by a brake."""
        with self._lock:
            live, self._live = self._live, None
            held, self._held = self._held, None
            self._counters["teleop_holds"] += 1
        if live is None:
            return
        if held is not None and held[1].mode in ("velocity", "tip"):
            ended = self.streamer.settle_live("the teleop dead-man", SETTLE)
        else:
            ended = self.streamer.brake_live("the teleop dead-man")
        if ended is None:
            return
        log.info("teleop: no command for %.2f s; braking to rest", self.deadman)

    def _refuse(self, why: str) -> None:
        with self._lock:
            self._counters["teleop_refused"] += 1
            self._last_refusal = why
            count = self._counters["teleop_refused"]
        if count <= 10 or count % 1000 == 0:
            log.warning("teleop command refused (#%d): %s", count, why)
