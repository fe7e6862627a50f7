"""Braking the stream to rest: a stop request, the loss of the controller, the teleop dead-man.

A brake first ends the stream's epoch (:meth:`SetpointStreamer.cancel`), so nothing planned before it
executes after it. Then the streaming thread brakes at its very next tick
(:meth:`SetpointStreamer.brake_next_tick`): a :class:`planner.Tracker` reset to the state of the last
published setpoint follows a brake proved to stay inside every box, so braking needs no planning and
starts one tick after it is asked for, however busy the planner is. A live stream (teleop) brakes itself
the same way. Only when no such brake exists from the commanded state (the tracker's brakes are
conservative near a boundary), or the streaming thread took no request within :data:`TAKE_WAIT`, is a
brake planned: :func:`planner.plan_stop` spliced in a few control ticks ahead of the stream, at least
:data:`BRAKE_TICKS`, and :data:`BRAKE_MARGIN` times as long as planning the last stop took; a retry goes
twice as far, or the margin times the failed attempt's time. A brake that cannot stay inside the limits,
or cannot be spliced in, halts the stream at once: the controller holds its last setpoint. It runs on
whichever thread asks for it (a zenoh callback, the teleop thread), never behind the plan worker.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from planner import MotionPlanner, MotionState, Tracker, TrackingCoordinates, Trajectory, TrajectoryError, plan_stop
from service.node.stream_state import BrakeTaken, Taken
from service.node.streamer import SetpointStreamer

log = logging.getLogger(__name__)

#: Fewest control ticks ahead of the stream at which a brake is spliced in.
BRAKE_TICKS = 2
#: The brake is spliced in this many times its planning time ahead of the stream.
BRAKE_MARGIN = 2.0
#: Attempts to splice a brake in before the stream is halted instead.
BRAKE_ATTEMPTS = 5
#: Longest wait (s) for the streaming thread to take a brake at its next tick before one is planned instead.
TAKE_WAIT = 0.5


class BrakeStatus(enum.StrEnum):
    """Outcome of a brake."""

    BRAKING = "braking"  # a braking trajectory is spliced in
    AT_REST = "at_rest"  # nothing was executing
    HALTED = "halted"  # no braking within the limits could be spliced in: the stream stopped at once


@dataclass(frozen=True, eq=False)
class BrakeOutcome:
    """What a brake did: its status, one line saying so, the braking trajectory (a planned brake), the ticks to its
    start and its duration."""

    status: BrakeStatus
    message: str
    trajectory: Trajectory | None = None
    ticks: int | None = None
    duration: float | None = None  # how long braking to rest takes (s), when known


class Brake:
    """Brakes the stream to rest within the limits; see the module docstring.

    Parameters
    ----------
    motion : MotionPlanner
        Its robot, rate and limits.
    streamer : SetpointStreamer
    on_brake : callable, optional
        Called with the brake's label before it brakes (the service points it at teleop's preemption).
    on_change : callable, optional
        Called after a braking trajectory was spliced in (status update).
    recorder : optional
        Told of every braking trajectory (``on_plan(id, trajectory, goal_position)``).
    """

    def __init__(
        self,
        motion: MotionPlanner,
        streamer: SetpointStreamer,
        *,
        on_brake: Callable[[str], None] | None = None,
        on_change: Callable[[], None] | None = None,
        recorder=None,
    ):
        self.motion = motion
        self.streamer = streamer
        self.on_brake = on_brake
        self._on_change = on_change
        self._recorder = recorder
        self._lock = threading.Lock()  # one brake at a time
        self._plan_seconds = 0.005  # how long planning the last stop took
        # the brake of every stream (the stream owns it while it brakes: one brake at a time, and a second one
        # finds the stream braking already)
        coordinates = TrackingCoordinates.of(motion.robot, motion.limits)
        rest = MotionState.at_rest(motion.robot.straight_lengths)
        self._tracker = Tracker(coordinates, rest, rate_hz=motion.rate_hz)

    def _lead(self, fewest: int) -> int:
        """Control ticks ahead of the stream to splice the brake in: ``fewest``, or the margin times the last
        planning time when that is longer."""
        return max(fewest, math.ceil(BRAKE_MARGIN * self._plan_seconds * self.motion.rate_hz))

    def __call__(self, label: str, reason: str) -> BrakeOutcome:
        """Brake to rest now; ``label`` names the braking trajectory, ``reason`` (logged) voids what was planned."""
        with self._lock:
            self.streamer.cancel(reason)
            if self.on_brake is not None:
                self.on_brake(label)
            taken = self.streamer.brake_next_tick(label, self._tracker, reason, TAKE_WAIT)
            if taken is not None and taken.status != Taken.REFUSED:
                return self._taken(label, reason, taken)
            why = f"no tick took it within {TAKE_WAIT:g} s" if taken is None else taken.why
            log.warning("%s: no brake from the next tick (%s); planning one", label, why)
            return self._planned(label, reason)

    def _taken(self, label: str, reason: str, taken: BrakeTaken) -> BrakeOutcome:
        """The outcome of a brake the streaming thread took."""
        if taken.status == Taken.AT_REST:
            if taken.stream is None:
                return BrakeOutcome(BrakeStatus.AT_REST, "already at rest: nothing was executing")
            if self._on_change is not None:
                self._on_change()
            log.info("%s: %s had not started; dropped (%s)", label, taken.stream, reason)
            return BrakeOutcome(BrakeStatus.AT_REST, f"already at rest: {taken.stream} had not started (dropped)")
        if taken.status == Taken.LIVE:
            log.info("%s: %s brakes to rest (%s)", label, taken.stream, reason)
            return BrakeOutcome(BrakeStatus.BRAKING, f"{taken.stream} brakes to rest from the next tick", ticks=1)
        if self._on_change is not None:
            self._on_change()
        log.info("%s: braking to rest in %.3f s from the next tick (%s)", label, taken.duration, reason)
        return BrakeOutcome(
            BrakeStatus.BRAKING,
            f"braking to rest in {taken.duration:.3f} s from the next tick",
            ticks=1,
            duration=taken.duration,
        )

    def _planned(self, label: str, reason: str) -> BrakeOutcome:
        """A brake planned with :func:`planner.plan_stop` and spliced in ahead of the stream."""
        rate = self.motion.rate_hz
        ticks = self._lead(BRAKE_TICKS)
        for _attempt in range(BRAKE_ATTEMPTS):
            at = self.streamer.point(ticks / rate)
            if at.index is None:
                return BrakeOutcome(BrakeStatus.AT_REST, "already at rest: nothing was executing")
            t0 = time.perf_counter()
            try:
                traj = plan_stop(self.motion.robot, at.state, rate_hz=rate, limits=self.motion.limits)
            except TrajectoryError as exc:
                message = f"{label}: no braking stays inside the limits ({exc}); the stream was halted"
                self.streamer.stop(message)
                log.error("%s", message)
                return BrakeOutcome(BrakeStatus.HALTED, message)
            self._plan_seconds = time.perf_counter() - t0
            if self.streamer.install(label, traj, at):
                log.info("%s: braking to rest in %.3f s (%s)", label, traj.duration, reason)
                if self._recorder is not None:
                    self._recorder.on_plan(label, traj, traj.tip_position[-1])
                if self._on_change is not None:
                    self._on_change()
                return BrakeOutcome(BrakeStatus.BRAKING, f"braking to rest in {traj.duration:.3f} s", traj, ticks=ticks)
            ticks = self._lead(2 * ticks)
        message = f"{label}: the brake could not be spliced into the stream; the stream was halted"
        self.streamer.stop(message)
        log.error("%s", message)
        return BrakeOutcome(BrakeStatus.HALTED, message)
