"""Ruckig segments and the exact piecewise constant-jerk profiles they describe.

Sampling is vectorised: the per-DOF constant-jerk pieces of every Ruckig profile
(brake pre-profile and seven phases) are collected into one
:class:`PiecewiseCubic`, evaluated for all sample times at once (Ruckig's own
``at_time`` is one Python call per sample). This reads Ruckig's internal profile
layout (``profiles[0][d].brake``, ``.t``, ``.p``, ``.v``, ``.a``, ``.j``), which is
why the dependency is pinned to one minor version and a test compares the
evaluation with ``at_time``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import ruckig

#: Pieces per DOF and segment: 2 brake + 7 Ruckig phases.
PIECES = 9
_COLLINEAR = 1e-6  # relative tolerance for "this state moves along the leg's line"


class TrajectoryStatus(enum.StrEnum):
    """Why a trajectory could not be generated for valid input (:class:`TrajectoryError` ``.status``).

    Attributes
    ----------
    RUCKIG : "ruckig"
        Ruckig reported an error.
    LIMITS : "limits"
        A segment could not be kept inside the length/travel boxes (e.g. a moving
        start that cannot stop in time).
    RATES : "rates"
        The sampled setpoints break a velocity, acceleration or jerk limit even
        after re-timing.
    SAFETY : "safety"
        The final independent check (:func:`planner.safety.limit_violations`,
        finiteness) failed.
    COLLISION : "collision"
        Every route found passes through the environment (:meth:`planner.MotionPlanner.plan`).
    """

    RUCKIG = "ruckig"
    LIMITS = "limits"
    RATES = "rates"
    SAFETY = "safety"
    COLLISION = "collision"


class TrajectoryError(RuntimeError):
    """A trajectory could not be generated for valid input (a solver outcome, not bad input).

    Attributes
    ----------
    status : TrajectoryStatus
    """

    def __init__(self, status: TrajectoryStatus | str, message: str):
        super().__init__(message)
        self.status = TrajectoryStatus(status)


@dataclass(frozen=True, eq=False)
class PiecewiseCubic:
    """Per-DOF constant-jerk pieces: the exact trajectory Ruckig computed.

    Attributes
    ----------
    starts : ndarray, shape (D, M)
        Start time of every piece (s), non-decreasing along M; a piece lasts
        until the next one starts (the last one forever, with its state).
    p, v, a, j : ndarray, shape (D, M)
        Position (m), velocity (m/s), acceleration (m/s^2) at the start of the
        piece and its constant jerk (m/s^3).
    """

    starts: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at times ``t`` (K,), each (K, D)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        D = self.starts.shape[0]
        idx = np.empty((t.size, D), dtype=np.intp)
        for d in range(D):
            idx[:, d] = np.searchsorted(self.starts[d], t, side="right") - 1
        np.maximum(idx, 0, out=idx)
        dof = np.arange(D)
        dt = t[:, None] - self.starts[dof, idx]
        p, v, a, j = self.p[dof, idx], self.v[dof, idx], self.a[dof, idx], self.j[dof, idx]
        pos = p + dt * (v + dt * (0.5 * a + dt * (j / 6.0)))
        vel = v + dt * (a + dt * (0.5 * j))
        acc = a + dt * j
        return pos, vel, acc


def solve_ruckig(
    p0, v0, a0, p1, v1, a1, vmax, amax, jmax, *, velocity_interface=False, independent=False
) -> ruckig.Trajectory:
    """One state-to-state segment: phase synchronisation, else time (or none: every DOF on its own).

    Raises
    ------
    TrajectoryError
        ``"ruckig"`` when Ruckig computes no trajectory.
    """
    D = p0.size
    last = None
    syncs = (ruckig.Synchronization.No,) if independent else (ruckig.Synchronization.Phase, ruckig.Synchronization.Time)
    for sync in syncs:
        inp = ruckig.InputParameter(D)
        if velocity_interface:
            inp.control_interface = ruckig.ControlInterface.Velocity
        inp.current_position = p0
        inp.current_velocity = v0
        inp.current_acceleration = a0
        inp.target_position = p1
        inp.target_velocity = v1
        inp.target_acceleration = a1
        inp.max_velocity = vmax
        inp.max_acceleration = amax
        inp.max_jerk = jmax
        inp.synchronization = sync
        traj = ruckig.Trajectory(D)
        try:
            result = ruckig.Ruckig(D).calculate(inp, traj)
        except ruckig.RuckigError as exc:
            last = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        if result in (ruckig.Result.Working, ruckig.Result.Finished):
            return traj
        last = str(result)
    raise TrajectoryError(TrajectoryStatus.RUCKIG, f"Ruckig could not compute a segment: {last}")


def profile_pieces(traj: ruckig.Trajectory, D: int):
    """(starts, p, v, a, j), each (D, :data:`PIECES`): the constant-jerk pieces of a one-section Ruckig trajectory."""
    starts = np.zeros((D, PIECES))
    p = np.zeros((D, PIECES))
    v = np.zeros((D, PIECES))
    a = np.zeros((D, PIECES))
    j = np.zeros((D, PIECES))
    for d, prof in enumerate(traj.profiles[0]):
        brake = prof.brake
        tb = brake.duration
        if tb > 0.0:
            bt = brake.t
            starts[d, :2] = (0.0, bt[0])
            p[d, :2] = brake.p
            v[d, :2] = brake.v
            a[d, :2] = brake.a
            j[d, :2] = brake.j
            if bt[1] <= 0.0:  # second brake piece unused: repeat the first
                p[d, 1], v[d, 1], a[d, 1], j[d, 1], starts[d, 1] = p[d, 0], v[d, 0], a[d, 0], j[d, 0], 0.0
        else:
            p[d, :2] = prof.p[0]
            v[d, :2] = prof.v[0]
            a[d, :2] = prof.a[0]
        t = np.asarray(prof.t)
        starts[d, 2:] = tb + np.concatenate(([0.0], np.cumsum(t[:-1])))
        p[d, 2:] = prof.p[:7]
        v[d, 2:] = prof.v[:7]
        a[d, 2:] = prof.a[:7]
        j[d, 2:] = prof.j
    return starts, p, v, a, j


def profile_end(traj: ruckig.Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where Ruckig's profile really ends (position, velocity, acceleration), each (D,).

    Ruckig's step 2 meets target positions only to ~1e-8 m; chaining from the true end keeps a
    trajectory exactly C^2.
    """
    profiles = traj.profiles[0]
    return tuple(np.array([getattr(prof, f)[7] for prof in profiles]) for f in ("p", "v", "a"))


def line_limits(delta, vmax, amax, jmax):
    """Per-DOF limits proportional to the move: phase synchronisation always succeeds (a straight line)."""
    mag = np.abs(delta)
    moving = mag > 0
    out = []
    for lim in (vmax, amax, jmax):
        scale = np.min(lim[moving] / mag[moving])
        out.append(np.where(moving, mag * scale, lim))
    return out


def collinear(direction, *vectors) -> bool:
    """True when ``direction`` is non-zero and every vector is parallel to it (to round-off)."""
    norm = float(np.linalg.norm(direction))
    if norm == 0.0:
        return False
    u = direction / norm
    for vec in vectors:
        off = vec - (vec @ u) * u
        if np.linalg.norm(off) > _COLLINEAR * float(np.linalg.norm(vec)) + 1e-12:
            return False
    return True
