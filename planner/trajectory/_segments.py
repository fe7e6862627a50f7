"""Chaining Ruckig segments through a sequence of points in actuator coordinates.

* Rest-to-rest segments ("line") get per-DOF limits proportional to the move,
  which makes Ruckig's phase synchronisation always succeed: the segment is an
  exact straight line in actuator space, hence also in section-length space (the
  tangle map is affine). Both the section-length box and the actuator travel box
  are convex, so such segments cannot leave them; along the line this is still
  the time-optimal profile.
* Segments that start from a moving state (preemption) or pass a waypoint with
  non-zero velocity ("move"): when every boundary state is collinear with the
  move they get the same proportional limits and stay straight; otherwise the
  plain per-DOF limits (Ruckig falls back to time synchronisation). Those can
  overshoot, so every sample is checked and an offending leg is fixed
  (:func:`fix_legs`): its pass-through waypoints become rest points, and a moving
  start first brakes to rest ("brake": synchronised; "stop": every actuator as
  fast as it can) before moving on in straight lines.
* Moving states are chained from where Ruckig's profile really ends, so the
  whole trajectory is exactly C^2; a rest point reached by a moving segment gets
  a last tiny straight creep so that rest points, and the end, are exact.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from planner.trajectory._profile import PIECES, collinear, line_limits, profile_end, profile_pieces, solve_ruckig


class Motion(enum.StrEnum):
    """What a segment does."""

    LINE = "line"  # rest to rest along a straight line
    MOVE = "move"  # from or to a moving state
    BRAKE = "brake"  # a moving start comes to rest, synchronised
    STOP = "stop"  # a moving start comes to rest, every actuator as fast as it can
    DWELL = "dwell"  # hold still


@dataclass(frozen=True, eq=False)
class Segment:
    """One chained piece of motion.

    Attributes
    ----------
    leg : int
        Index i of the leg points[i] -> points[i + 1] it belongs to.
    motion : Motion
    duration : float
        s.
    starts, p, v, a, j : ndarray, shape (D, PIECES)
        The constant-jerk pieces, times relative to the segment start.
    end : tuple of ndarray
        Position, velocity, acceleration at the end, each (D,).
    """

    leg: int
    motion: Motion
    duration: float
    starts: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    end: tuple[np.ndarray, np.ndarray, np.ndarray]


def make_segment(leg, motion: Motion, p0, v0, a0, p1, v1, vmax, amax, jmax) -> Segment | None:
    """One segment from state (p0, v0, a0) to (p1, v1, 0) (``None`` for a line of zero length)."""
    D = p0.size
    zero = np.zeros(D)
    if motion == Motion.LINE:
        delta = p1 - p0
        if not np.any(delta):
            return None
        traj = solve_ruckig(p0, zero, zero, p1, zero, zero, *line_limits(delta, vmax, amax, jmax))
    elif motion == Motion.BRAKE:
        direction = v0 if np.any(v0) else a0
        lim = line_limits(direction, vmax, amax, jmax) if collinear(direction, v0, a0) else (vmax, amax, jmax)
        traj = solve_ruckig(p0, v0, a0, p0, zero, zero, *lim, velocity_interface=True)
    elif motion == Motion.STOP:
        traj = solve_ruckig(p0, v0, a0, p0, zero, zero, vmax, amax, jmax, velocity_interface=True, independent=True)
    else:
        delta = p1 - p0
        lim = line_limits(delta, vmax, amax, jmax) if collinear(delta, v0, a0, v1) else (vmax, amax, jmax)
        traj = solve_ruckig(p0, v0, a0, p1, v1, zero, *lim)
    starts, p, v, a, j = profile_pieces(traj, D)
    if motion == Motion.LINE:
        end = (p1.copy(), zero, zero)  # exact to round-off for phase-synchronised lines
    else:
        end = profile_end(traj)
        if motion in (Motion.BRAKE, Motion.STOP):
            end = (end[0], zero, zero)
    return Segment(leg, motion, float(traj.duration), starts, p, v, a, j, end)


def dwell_segment(leg, pos, seconds) -> Segment:
    """Hold ``pos`` (D,) still for ``seconds``."""
    D = pos.size
    z = np.zeros((D, PIECES))
    p = np.broadcast_to(pos[:, None], (D, PIECES)).copy()
    zero = np.zeros(D)
    return Segment(
        leg, Motion.DWELL, float(seconds), z.copy(), p, z.copy(), z.copy(), z.copy(), (pos.copy(), zero, zero)
    )


def chain_segments(points, pass_v, rest, point_dwell, v0, a0, brake, vmax, amax, jmax):
    """Chain the segments through ``points`` (P, D); returns (segments, arrival time of every point)."""
    P, D = points.shape
    zero = np.zeros(D)
    segments = []
    arrival = np.zeros(P)
    clock = 0.0

    def add(seg):
        nonlocal clock
        if seg is not None:
            segments.append(seg)
            clock += seg.duration

    pos, vel, acc = points[0], v0, a0
    if point_dwell[0] > 0:
        add(dwell_segment(0, pos, point_dwell[0]))
    for i in range(P - 1):
        target_v = zero if rest[i + 1] else pass_v[i + 1]
        if i == 0 and brake is not None:
            seg = make_segment(0, brake, pos, vel, acc, None, None, vmax, amax, jmax)
            add(seg)
            pos, vel, acc = seg.end
        if not np.any(vel) and not np.any(acc) and not np.any(target_v):
            add(make_segment(i, Motion.LINE, pos, None, None, points[i + 1], None, vmax, amax, jmax))
            pos, vel, acc = points[i + 1], zero, zero
        else:
            seg = make_segment(i, Motion.MOVE, pos, vel, acc, points[i + 1], target_v, vmax, amax, jmax)
            add(seg)
            if np.any(target_v):
                pos, vel, acc = seg.end  # pass through within Ruckig's precision
            else:
                # rest point: creep the last <= 1e-8 m in a straight line, so rest points are exact
                add(make_segment(i, Motion.LINE, seg.end[0], None, None, points[i + 1], None, vmax, amax, jmax))
                pos, vel, acc = points[i + 1], zero, zero
        arrival[i + 1] = clock
        if point_dwell[i + 1] > 0:
            add(dwell_segment(i, pos, point_dwell[i + 1]))
    return segments, arrival


def pass_velocity(points, durations, vmax):
    """Heuristic velocity at interior points: min of neighbouring mean speeds, 0 at reversals."""
    v = np.zeros_like(points)
    for i in range(1, len(points) - 1):
        din = points[i] - points[i - 1]
        dout = points[i + 1] - points[i]
        if durations[i - 1] <= 0 or durations[i] <= 0:
            continue
        same = din * dout > 0
        speed = np.minimum(np.abs(din) / durations[i - 1], np.abs(dout) / durations[i])
        v[i] = np.where(same, np.sign(din) * np.minimum(speed, vmax), 0.0)
    return v


def fix_legs(legs_bad, rest, brake, moving_start):
    """Fix the legs whose samples leave a box: rest at their pass-through points, brake a moving start.

    Straight lines and dwells cannot leave the (convex) boxes, so only "move" legs (and a
    brake that is not straight) can be at fault. Returns (brake, whether anything changed);
    ``rest`` is updated in place.
    """
    P = rest.size
    changed = False
    for leg, motion in legs_bad:
        fixed = False
        if motion == Motion.MOVE:
            for end in (leg, leg + 1):
                if 0 < end < P - 1 and not rest[end]:
                    rest[end] = True
                    fixed = True
            if not fixed and leg == 0 and moving_start and brake is None:
                brake, fixed = Motion.BRAKE, True
        elif motion == Motion.BRAKE:
            brake, fixed = Motion.STOP, True
        changed |= fixed
    return brake, changed
