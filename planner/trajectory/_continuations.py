"""What a :class:`planner.Tracker` keeps in hand: a continuation from its state proved to stay in every box.

Three kinds, each a motion from a state to rest, jerk-limited within the tracker's limits:

- :class:`CubicBrake`, the common-time cubic brake (:mod:`planner.trajectory._brake`), linear in its start
  state: its check against the boxes is exact, and it brakes along a boundary a trunk slides on;
- :class:`RuckigBrake`, every coordinate braking on its own as fast as it can (Ruckig's velocity interface),
  proved inside by the box of every place it can reach (:func:`reach_of_brakes`: cheap, for states far
  from every boundary);
- :class:`LineMotion`, the time-optimal motion along a straight line onto a shape at rest, proved inside
  by the two ends of the segment it sweeps.

Each is immutable; ``state_at(t)`` gives (position, velocity, acceleration) ``t`` s after its start, at rest
at its end and after.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import ruckig

from planner.trajectory._brake import brake_state


@dataclass(frozen=True, eq=False)
class CubicBrake:
    """The cubic brake from (start, velocity, acceleration) of ``duration`` s (coordinates (Q,))."""

    start: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    duration: float

    def state_at(self, t: float):
        p, v, a = brake_state(self.velocity, self.acceleration, self.duration, t)
        return self.start + p, v, a

    @property
    def end(self) -> np.ndarray:
        return self.state_at(self.duration)[0]


@dataclass(frozen=True, eq=False)
class LineMotion:
    """``origin + direction * u(t)``, u a one-coordinate Ruckig trajectory to 0 at rest (``trajectory``), made
    for ``target`` (the object, compared by identity)."""

    origin: np.ndarray
    direction: np.ndarray
    trajectory: ruckig.Trajectory
    target: object = None

    @property
    def duration(self) -> float:
        return float(self.trajectory.duration)

    def state_at(self, t: float):
        d = self.direction
        if t >= self.duration:
            return self.origin.copy(), np.zeros_like(d), np.zeros_like(d)
        u, du, ddu = (float(x[0]) for x in self.trajectory.at_time(t))
        return self.origin + d * u, d * du, d * ddu

    @property
    def end(self) -> np.ndarray:
        return self.origin.copy()


@dataclass(frozen=True, eq=False)
class RuckigBrake:
    """Every coordinate braking on its own from (start, velocity, acceleration) within (acceleration, jerk)
    limits (Ruckig's velocity interface, not synchronised); the Ruckig solve is made on first use."""

    start: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    _trajectory: list = dataclasses.field(default_factory=list, repr=False)

    def _solved(self) -> ruckig.Trajectory:
        if not self._trajectory:
            Q = self.start.size
            inp = ruckig.InputParameter(Q)
            inp.control_interface = ruckig.ControlInterface.Velocity
            inp.synchronization = ruckig.Synchronization.No
            # (positions relative to the start: Ruckig's velocity interface is exact for them)
            inp.current_position = [0.0] * Q
            inp.current_velocity = self.velocity.tolist()
            inp.current_acceleration = self.acceleration.tolist()
            inp.target_velocity = inp.target_acceleration = [0.0] * Q
            inp.max_velocity = (np.abs(self.velocity) + self.acceleration**2 / self.max_jerk + 1.0).tolist()
            inp.max_acceleration = self.max_acceleration.tolist()
            inp.max_jerk = self.max_jerk.tolist()
            trajectory = ruckig.Trajectory(Q)
            ruckig.Ruckig(Q).calculate(inp, trajectory)
            self._trajectory.append(trajectory)
        return self._trajectory[0]

    @property
    def duration(self) -> float:
        return float(self._solved().duration)

    def state_at(self, t: float):
        trajectory = self._solved()
        p, v, a = (np.asarray(x, dtype=float) for x in trajectory.at_time(min(t, trajectory.duration)))
        if t >= trajectory.duration:
            v, a = np.zeros_like(v), np.zeros_like(a)
        return self.start + p, v, a

    @property
    def end(self) -> np.ndarray:
        return self.state_at(self.duration)[0]

    def excursion(self) -> tuple[np.ndarray, np.ndarray]:
        """The least and the greatest displacement (Q,) of every coordinate from its start while it brakes
        (Ruckig's exact position extrema of the brake)."""
        extrema = self._solved().position_extrema
        return np.array([e.min for e in extrema]), np.array([e.max for e in extrema])


def reach_of_brakes(velocity, acceleration, amax, jmax) -> np.ndarray:
    """How far (Q,) each coordinate can move, either way, while it brakes on its own (Ruckig's time-optimal,
    jerk-limited brake): a bound, not the distance.

    Its speed peaks at ``V = |v| + a^2 / 2 j`` (an acceleration that pushes it on is taken to zero first, in
    ``|a| / j``), and a stop from ``V`` at rest acceleration takes ``V / amax + amax / j`` at most at an average
    speed of at most ``V / 2`` (``V sqrt(V / j)`` when the acceleration limit is not reached, which is less by
    the arithmetic-geometric mean). An acceleration against the motion only shortens the stop, and the speed it
    can build the other way is bounded by the same V.
    """
    v, a = np.abs(np.asarray(velocity, dtype=float)), np.abs(np.asarray(acceleration, dtype=float))
    peak = v + a * a / (2.0 * jmax)
    return peak * a / jmax + 0.5 * peak * (peak / amax + amax / jmax)
