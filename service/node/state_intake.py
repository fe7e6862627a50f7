"""State intake: which controller the service follows, and the measured state it can trust.

A controller declares the liveliness token ``<prefix>/controller/alive/<id>`` and names that id in
every state message. The service follows one controller at a time: the only one alive when none is
followed (with two or more alive and none followed it follows none: it cannot tell which one drives
the robot). Only the followed controller's states are used; states naming any other source are
counted and ignored. A state that moves a cable farther than its actuator can in the time since the
controller's previous accepted state (:func:`planner.safety.step_violation`; the time is the controller's
own, but at most :data:`CLOCK_SLACK` more than between their arrivals) is a fault: it is not used, the
status says why, and no execution starts until the controller's states are consistent again. A state
farther outside the limits than :data:`START_TOLERANCE` is not used either: a motion starts within
that distance of where the robot is.

Runs in zenoh's callbacks, so it never raises and never blocks on the streamer or the planner:
a malformed or unusable message is counted and logged (the first ten, then every thousandth).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner import InvalidInputError, MotionState, Robot, start_from_measured
from planner.motion import START_TOLERANCE
from planner.safety import step_violation
from service.protocol import messages

log = logging.getLogger(__name__)

#: How much longer (s) than the time between their arrivals two states of a controller may say lay between them
#: (the network delayed the first more than the second).
CLOCK_SLACK = 0.1


@dataclass(frozen=True)
class Measured:
    """One accepted state of the followed controller."""

    received: float  # the intake's clock (s)
    t: float  # the controller's clock (s)
    cable_lengths: np.ndarray  # (n_sections, N), m, as measured
    start: MotionState | None  # projected into the limits; None when farther out than START_TOLERANCE
    unusable: str | None  # why ``start`` is None


class StateIntake:
    """The followed controller and its latest trustworthy measured state.

    Parameters
    ----------
    robot : Robot
    state_timeout : float
        A state older than this (s) is stale and not used to start plans.
    clock : callable
        ``time.monotonic`` by default.
    recorder : optional
        An observer with ``clock()`` and ``on_state(time, cable_lengths)`` (a
        :class:`planner.view.ServiceRecorder`), told of every accepted state.
    """

    def __init__(
        self, robot: Robot, *, state_timeout: float, clock: Callable[[], float] = time.monotonic, recorder=None
    ):
        self.robot = robot
        self._recorder = recorder
        self.state_timeout = float(state_timeout)
        self._clock = clock
        self._lock = threading.Lock()
        self._alive: set[str] = set()  # ids of the live controller tokens
        self._followed: str | None = None
        self._latest: Measured | None = None  # of the followed controller
        self._fault: str | None = None  # why its newest state was not accepted (cleared by the next good one)
        self._counters = {"state": 0, "bad_state": 0, "foreign_state": 0, "state_faults": 0}

    # ------------------------------------------------------------------ zenoh side

    def on_token(self, controller_id: str, alive: bool) -> str | None:
        """A controller's token appeared (``alive``) or went; returns the id of the followed controller if it went."""
        with self._lock:
            lost = None
            if alive:
                self._alive.add(controller_id)
            else:
                self._alive.discard(controller_id)
                if controller_id == self._followed:
                    lost, self._followed, self._latest, self._fault = controller_id, None, None, None
            if self._followed is None and len(self._alive) == 1:
                self._followed = next(iter(self._alive))
                log.info("following controller %s", self._followed)
            elif alive and controller_id != self._followed:
                log.warning(
                    "controller %s appeared while %s; its states are ignored",
                    controller_id,
                    f"{self._followed} is followed" if self._followed else f"{len(self._alive)} are alive",
                )
        if lost is not None:
            log.warning("controller %s gone", lost)
        return lost

    def on_payload(self, payload: bytes) -> None:
        """Take one ``<prefix>/state`` payload (never raises)."""
        try:
            state = messages.parse_state(payload, self.robot)
        except (InvalidInputError, ValueError, OverflowError, RecursionError) as exc:
            self._drop("bad_state", f"dropped state message: {exc}")
            return
        now = self._clock()
        with self._lock:
            followed, previous = self._followed, self._latest
        if state.controller != followed:
            who = f"controller {followed} is followed" if followed else "no controller is followed"
            self._drop("foreign_state", f"ignored a state of {state.controller!r}: {who}")
            return
        if previous is not None:
            # the time between the two on the controller's clock, but never more than on ours (plus the
            # jitter of the network): a state that names a later time cannot buy itself a larger step
            received = now - previous.received
            dt = max(received, min(state.t - previous.t, received + CLOCK_SLACK))
            why = step_violation(self.robot, previous.cable_lengths, state.cable_lengths, dt)
            if why is not None:
                fault = f"a state of controller {followed} was refused: {why}"
                with self._lock:
                    if self._followed == followed:
                        self._fault = fault
                self._drop("state_faults", fault)
                return
        try:
            start, unusable = start_from_measured(self.robot, state.cable_lengths, tolerance=START_TOLERANCE), None
        except InvalidInputError as exc:
            start, unusable = None, str(exc)
        measured = Measured(now, state.t, state.cable_lengths, start, unusable)
        with self._lock:
            if self._followed != followed:  # the controller went meanwhile
                return
            self._counters["state"] += 1
            self._latest, self._fault = measured, None
        if self._recorder is not None:
            self._recorder.on_state(self._recorder.clock(), state.cable_lengths)

    def _drop(self, counter: str, message: str) -> None:
        with self._lock:
            self._counters[counter] += 1
            count = self._counters[counter]
        if count <= 10 or count % 1000 == 0:
            log.warning("%s (#%d)", message, count)

    # ------------------------------------------------------------------ read by the others

    def followed(self) -> str | None:
        """The id of the controller followed (None: none)."""
        with self._lock:
            return self._followed

    def start(self) -> tuple[str | None, MotionState | None, str]:
        """``(controller id, start, why)``: the followed controller and the rest state its latest fresh,
        trusted measurement gives; ``start`` is None with ``why`` saying what is missing."""
        with self._lock:
            followed, latest, fault, alive = self._followed, self._latest, self._fault, len(self._alive)
        if followed is None:
            if alive > 1:
                return (
                    None,
                    None,
                    f"{alive} controllers are alive on <prefix>/controller/alive/*: which one drives the robot "
                    "cannot be told",
                )
            return None, None, "no controller (no live token on <prefix>/controller/alive/<id>)"
        if fault is not None:
            return followed, None, fault
        if latest is None:
            return followed, None, f"no state from controller {followed} yet"
        age = self._clock() - latest.received
        if age > self.state_timeout:
            return followed, None, f"the state of controller {followed} is stale ({age:.2f} s old)"
        if latest.start is None:
            return followed, None, latest.unusable
        return followed, latest.start, ""

    def fresh(self) -> MotionState | None:
        """The followed controller's latest trusted state as a rest state, if fresh; else None."""
        return self.start()[1]

    def age(self) -> float | None:
        """Seconds since the followed controller's latest accepted state (None before any)."""
        with self._lock:
            return None if self._latest is None else self._clock() - self._latest.received

    def snapshot(self) -> dict:
        """For the status message: the followed controller, how many are alive, and any fault."""
        with self._lock:
            return {"controller": self._followed, "controllers": len(self._alive), "state_fault": self._fault}

    def counters(self) -> dict:
        """``state`` (accepted), ``bad_state`` (malformed), ``foreign_state`` (not from the followed
        controller) and ``state_faults`` (refused as physically impossible)."""
        with self._lock:
            return dict(self._counters)
