"""State intake: the controller's measured cable lengths, parsed, projected and timestamped.

Runs in zenoh's subscriber callback, so it never raises and never blocks on
the streamer or the planner: a malformed or unusable message is counted and
logged (the first ten, then every thousandth).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from planner import InvalidInputError, MotionState, Robot, start_from_measured
from service import messages

log = logging.getLogger(__name__)


class StateIntake:
    """The latest usable measured state of the robot.

    Parameters
    ----------
    robot : Robot
    state_timeout : float
        A state older than this (s) is stale and not used to start plans.
    clock : callable
        ``time.monotonic`` by default.
    recorder : optional
        An observer with ``clock()`` and ``on_state(time, cable_lengths)`` (a
        :class:`planner.view.ServiceRecorder`), told of every usable state.
    """

    def __init__(
        self, robot: Robot, *, state_timeout: float, clock: Callable[[], float] = time.monotonic, recorder=None
    ):
        self.robot = robot
        self._recorder = recorder
        self.state_timeout = float(state_timeout)
        self._clock = clock
        self._lock = threading.Lock()
        self._latest: tuple[float, MotionState] | None = None
        self._received = 0
        self._bad = 0

    def on_payload(self, payload: bytes) -> None:
        """Take one ``<prefix>/state`` payload (never raises)."""
        try:
            state = messages.parse_state(payload, self.robot)
            projected = start_from_measured(self.robot, state.cable_lengths)
        except (InvalidInputError, ValueError, OverflowError, RecursionError) as exc:
            with self._lock:
                self._bad += 1
                count = self._bad
            if count <= 10 or count % 1000 == 0:
                log.warning("dropped state message #%d: %s", count, exc)
            return
        with self._lock:
            self._received += 1
            self._latest = (self._clock(), projected)
        if self._recorder is not None:
            self._recorder.on_state(self._recorder.clock(), state.cable_lengths)

    def fresh(self) -> MotionState | None:
        """The latest state, if younger than ``state_timeout``; else None."""
        with self._lock:
            if self._latest is None or self._clock() - self._latest[0] > self.state_timeout:
                return None
            return self._latest[1]

    def age(self) -> float | None:
        """Seconds since the latest usable state (None before any)."""
        with self._lock:
            return None if self._latest is None else self._clock() - self._latest[0]

    def counters(self) -> dict:
        """``state`` (usable messages) and ``bad_state`` (dropped ones)."""
        with self._lock:
            return {"state": self._received, "bad_state": self._bad}
