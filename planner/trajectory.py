"""Jerk-limited trajectories between shapes, with tangled cable setpoints.

A trajectory runs through a sequence of waypoints (section configurations or
per-section lengths), is generated with Ruckig (community edition: chained
state-to-state segments, no intermediate waypoints, no position limits), is
sampled at a fixed rate, and every sample is tangled into the actuator (cable)
setpoints a controller receives.

How the actuator limits are guaranteed
--------------------------------------
The motion limits of a section (``velocity_max``, ``acceleration_max``,
``jerk_max``) belong to its actuators, i.e. to the *tangled* cable lengths. For
equally spaced cables the tangle map is exactly affine in the per-section
lengths: the length a cable at angle psi spends in section j is
``mean(l_j) + (2/N) sum_m (l_jm - mean(l_j)) cos(psi_jm - psi)`` (the sinc
factor of the guides cancels between :func:`planner.kinematics.config_from_lengths`
and the length formula), plus the connector. So ``c = A l + b`` with a constant,
unit lower block-triangular ``A`` (identity for intrinsic robots). This module
therefore runs Ruckig over the n_sections*N lengths *expressed in actuator
coordinates* ``c``; the section lengths are ``A^-1 (c - b)``. Consequences:

* Ruckig's own guarantee is the guarantee on the tangled setpoints: no
  Jacobian row-sum bound (which would slow a tendon-3s trunk down ~4x) and no
  iteration is needed. The sampled setpoints are still checked numerically
  (finite differences, see :func:`rate_violations`) and, should that check ever
  fail, the limits are scaled down (time stretched) and the plan repeated.
* Rest-to-rest segments get per-DOF limits proportional to the move
  (``|delta_d| * min_e(limit_e / |delta_e|)``), which makes Ruckig's phase
  synchronisation always succeed: the segment is an exact straight line in
  actuator space, hence also in section-length space (A is affine). Both the
  section-length box and the actuator travel box are convex, so such segments
  cannot leave them; along the line this is still the time-optimal profile.
* Segments that start from a moving state (preemption) or pass a waypoint with
  non-zero velocity (``pass_through=True``): when every boundary state is
  collinear with the move (preempting a straight leg along its own line,
  collinear waypoints) they get the same proportional limits and stay exact
  straight lines; otherwise the plain per-DOF limits with
  ``Synchronization.Phase`` (Ruckig falls back to time synchronisation). Those
  can overshoot, so every sample is checked and an offending segment is fixed:
  its pass-through waypoints become rest points, and a moving start first
  brakes to rest (Ruckig velocity interface; synchronised, and if that still
  leaves a box, every actuator stopping as fast as it can) before moving on in
  straight lines. If even that leaves a box, the start state cannot be stopped
  inside the limits (a :class:`TrajectoryError`).
* Moving states are chained from where Ruckig's profile really ends (its
  position precision is ~1e-8 m), so the whole trajectory is exactly C^2; a
  rest point reached by a moving segment gets a last tiny straight creep so that
  rest points, and the end, are exact.
* With more than three cables per section (tendon-4c), per-section lengths must
  also stay those of a constant-curvature arc (N - 3 linear conditions per
  section, e.g. ``l1 + l3 = l2 + l4``): straight legs between arcs do; a
  time-synchronised moving segment generally does not, and is fixed like a box
  violation (tolerance :data:`CONSISTENCY_TOLERANCE`). For such robots a
  preemption is therefore "brake along the old line, then go".

Sampling is vectorised: the per-DOF constant-jerk pieces of every Ruckig
profile (brake pre-profile and seven phases) are collected into one
:class:`PiecewiseCubic`, evaluated for all sample times at once (Ruckig's own
``at_time`` is one Python call per sample) and tangled in one call.

Failures
--------
Bad input raises :class:`~planner.errors.InvalidInputError`. Solver outcomes
(Ruckig reporting an error, a moving start that cannot stop inside the limits,
a final check that fails) raise :class:`TrajectoryError`, which carries a
``status`` string like Ruckig's result codes. Nothing is ever returned that is
not finite or that :func:`planner.safety.limit_violations` rejects.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import ruckig

from planner.errors import InvalidInputError, as_finite_array
from planner.kinematics import (
    configs_from_section_lengths,
    section_lengths_from_configs,
    tip_position,
)
from planner.model import RobotModel
from planner.safety import LIMIT_TOLERANCE, limit_violations
from planner.tangle import tangle

log = logging.getLogger(__name__)

WAYPOINT_KINDS = ("config", "lengths")
"""Accepted values of the ``kind`` argument of :func:`plan_trajectory`."""

RATE_TOLERANCE = 1e-9
"""Relative slack on velocity, acceleration and jerk limits in the sampled check.

Sampling itself needs no slack: the k-th divided difference of a C^2,
piecewise-cubic signal (a jerk-limited profile) times k! is a weighted mean of
its k-th derivative (Peano kernel = a non-negative B-spline), so it never
exceeds the true maximum. The slack covers Ruckig's own 1e-12 tolerances; an
absolute term ``2^k * 16 eps max|c| / h_min^k`` covers float round-off of the
positions (h_min = the shortest sample interval).
"""

END_GAP = 0.25
"""A grid sample closer than ``END_GAP / rate_hz`` to the end is dropped, so the
last interval (which ends exactly at ``duration``) is 0.25 to 1.25 periods."""

CONSISTENCY_TOLERANCE = 1e-6
"""With N > 3 cables per section, largest deviation (m) of a sample's section lengths from
those of a constant-curvature arc. Rest-to-rest legs are exact to round-off; legs through
moving states inherit Ruckig's ~1e-8 m end-position precision."""

_COLLINEAR = 1e-6  # relative tolerance for "this state moves along the leg's line"
_RETIME_FACTOR = 0.97
_MAX_RETIME = 10
_REST_EPS = 1e-12  # |v| (m/s) and |a| (m/s^2) below this count as rest
_PIECES = 9  # pieces per DOF and segment: 2 brake + 7 Ruckig phases


class TrajectoryError(RuntimeError):
    """A trajectory could not be generated for valid input (a solver outcome).

    Attributes
    ----------
    status : str
        ``"ruckig"``: Ruckig reported an error; ``"limits"``: a segment could not
        be kept inside the length/travel boxes (e.g. a moving start that cannot
        stop in time); ``"rates"``: the sampled setpoints break a velocity,
        acceleration or jerk limit even after re-timing; ``"safety"``: the final
        independent check (:func:`planner.safety.limit_violations`, finiteness)
        failed.
    """

    def __init__(self, status: str, message: str):
        super().__init__(message)
        self.status = status


# ---------------------------------------------------------------------------
# Limits
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MotionLimits:
    """Velocity, acceleration and jerk limits of the actuators (tangled lengths).

    Parameters
    ----------
    velocity, acceleration, jerk : float or array_like
        Limits in m/s, m/s^2, m/s^3, > 0: a scalar (all actuators), one value
        per section, shape (n_sections,), or one per actuator, shape
        (n_sections, N). Stored as read-only float arrays of the given shape;
        :meth:`per_dof` broadcasts them for a model.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self):
        for name in ("velocity", "acceleration", "jerk"):
            arr = as_finite_array(getattr(self, name), f"limits.{name}")
            if arr.ndim > 2:
                raise InvalidInputError(
                    f"limits.{name}: expected a scalar, (n_sections,) or (n_sections, N), got shape {arr.shape}"
                )
            if np.any(arr <= 0):
                raise InvalidInputError(f"limits.{name}: every limit must be > 0, got min {arr.min():g}")
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def per_dof(self, model: RobotModel) -> MotionLimits:
        """The same limits broadcast to shape (n_sections, N) for ``model``."""
        want = (model.n_sections, model.n_cables)
        out = {}
        for name in ("velocity", "acceleration", "jerk"):
            arr = getattr(self, name)
            if arr.ndim == 1:
                if arr.shape != (model.n_sections,):
                    raise InvalidInputError(
                        f"limits.{name}: per-section limits need {model.n_sections} values for {model.name}, "
                        f"got {arr.shape[0]}"
                    )
                arr = arr[:, None]
            elif arr.ndim == 2 and arr.shape != want:
                raise InvalidInputError(f"limits.{name}: per-actuator limits need shape {want}, got {arr.shape}")
            out[name] = np.broadcast_to(arr, want).copy()
        return MotionLimits(**out)

    def scaled(self, factor: float) -> MotionLimits:
        """Limits of the same motion slowed down in time by ``1/factor`` (0 < factor)."""
        return MotionLimits(self.velocity * factor, self.acceleration * factor**2, self.jerk * factor**3)

    def flat(self, model: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(velocity, acceleration, jerk), each flattened to shape (n_sections * N,)."""
        want = (model.n_sections, model.n_cables)
        full = self if all(getattr(self, f).shape == want for f in ("velocity", "acceleration", "jerk")) else None
        if full is None:
            full = self.per_dof(model)
        return full.velocity.ravel(), full.acceleration.ravel(), full.jerk.ravel()


def limits_from_model(model: RobotModel) -> MotionLimits:
    """Actuator motion limits of ``model``, shape (n_sections, N) each (m/s, m/s^2, m/s^3)."""
    n = model.n_cables
    return MotionLimits(
        velocity=np.array([[s.velocity_max] * n for s in model.sections]),
        acceleration=np.array([[s.acceleration_max] * n for s in model.sections]),
        jerk=np.array([[s.jerk_max] * n for s in model.sections]),
    )


# ---------------------------------------------------------------------------
# The affine tangle map
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ActuatorMap:
    """The tangle map as ``c = A l + b`` over flattened (n_sections * N,) lengths.

    Attributes
    ----------
    matrix : ndarray, shape (D, D)
        A = d(cable lengths)/d(section lengths), D = n_sections * N.
    offset : ndarray, shape (D,)
        b (m): the connector lengths the distal cables run through.
    inverse : ndarray, shape (D, D)
        A^-1.
    shape : tuple of int
        (n_sections, N).
    residual : ndarray or None, shape (D, D)
        ``I - P`` with ``P`` the block-diagonal projector of each section's lengths
        onto those of a constant-curvature arc, ``P_im = (1 + 2 cos(psi_i - psi_m)) / N``
        (what ``lengths_from_config(config_from_lengths(l))`` does). ``None`` for
        N = 3, where every length triple is an arc. With N > 3 cables per section
        the lengths must satisfy N - 3 linear conditions (four cables: l1 + l3 =
        l2 + l4), otherwise the cables fight each other.
    """

    matrix: np.ndarray
    offset: np.ndarray
    inverse: np.ndarray
    shape: tuple[int, int]
    residual: np.ndarray | None = None

    def inconsistency(self, section_lengths: np.ndarray) -> np.ndarray:
        """Largest deviation (m) of each shape (..., n, N) from an arc per section, shape (...)."""
        if self.residual is None:
            return np.zeros(section_lengths.shape[:-2])
        flat = section_lengths.reshape(*section_lengths.shape[:-2], -1)
        return np.max(np.abs(flat @ self.residual.T), axis=-1)

    def cables(self, section_lengths: np.ndarray) -> np.ndarray:
        """Cable lengths (..., n, N) from section lengths (..., n, N) (m)."""
        flat = section_lengths.reshape(*section_lengths.shape[:-2], -1)
        return (flat @ self.matrix.T + self.offset).reshape(section_lengths.shape)

    def sections(self, cable_lengths: np.ndarray) -> np.ndarray:
        """Section lengths (..., n, N) from cable lengths (..., n, N) (m)."""
        flat = cable_lengths.reshape(*cable_lengths.shape[:-2], -1)
        return ((flat - self.offset) @ self.inverse.T).reshape(cable_lengths.shape)

    def cable_rates(self, section_rates: np.ndarray) -> np.ndarray:
        """Cable velocities/accelerations from section ones, (..., n, N)."""
        flat = section_rates.reshape(*section_rates.shape[:-2], -1)
        return (flat @ self.matrix.T).reshape(section_rates.shape)

    def section_rates(self, cable_rates: np.ndarray) -> np.ndarray:
        """Section velocities/accelerations from cable ones, (..., n, N)."""
        flat = cable_rates.reshape(*cable_rates.shape[:-2], -1)
        return (flat @ self.inverse.T).reshape(cable_rates.shape)


@functools.lru_cache(maxsize=64)
def actuator_map(model: RobotModel) -> ActuatorMap:
    """The tangle map of ``model`` as an affine map (cached per model).

    Probes :func:`planner.tangle.tangle` itself (central differences, exact for
    an affine map) and verifies the affine form at points spread over the
    length box, so the map always agrees with the tangle in use.

    Raises
    ------
    RuntimeError
        If the tangle of this model is not affine (it is for every valid model
        with the current kinematics; this guards the derivation above).
    """
    n, N = model.n_sections, model.n_cables
    D = n * N
    lo = model.length_min[:, None] * np.ones((1, N))
    hi = model.length_max[:, None] * np.ones((1, N))
    mid = 0.5 * (lo + hi)
    step = 0.25 * (hi - lo)
    probes = np.broadcast_to(mid, (2 * D, n, N)).copy()
    for k in range(D):
        probes[2 * k].flat[k] += step.flat[k]
        probes[2 * k + 1].flat[k] -= step.flat[k]
    values = tangle(model, probes).reshape(2 * D, D)
    matrix = ((values[0::2] - values[1::2]) / (2.0 * step.ravel()[:, None])).T
    offset = tangle(model, mid).ravel() - matrix @ mid.ravel()
    rng = np.random.default_rng(0)
    check = lo + (hi - lo) * rng.uniform(0.0, 1.0, (16, n, N))
    residual = np.abs(tangle(model, check).reshape(16, D) - (check.reshape(16, D) @ matrix.T + offset)).max()
    if residual > 1e-10:
        raise RuntimeError(
            f"the tangle map of model {model.name!r} is not affine (residual {residual:.3g} m); "
            "planner.trajectory plans in actuator coordinates and relies on it"
        )
    inverse = np.linalg.inv(matrix)
    residual = None
    if N > 3:
        blocks = [np.eye(N) - (1.0 + 2.0 * np.cos(s.psi[:, None] - s.psi[None, :])) / N for s in model.sections]
        residual = np.zeros((D, D))
        for j, block in enumerate(blocks):
            residual[j * N : (j + 1) * N, j * N : (j + 1) * N] = block
        residual.setflags(write=False)
    for arr in (matrix, offset, inverse):
        arr.setflags(write=False)
    return ActuatorMap(matrix=matrix, offset=offset, inverse=inverse, shape=(n, N), residual=residual)


# ---------------------------------------------------------------------------
# Piecewise constant-jerk profiles
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TrajectoryState:
    """The commanded state at one time (for preemption / splicing).

    Attributes
    ----------
    t : float
        Time (s) from the start of the trajectory.
    section_lengths, section_velocity, section_acceleration : ndarray, shape (n_sections, N)
        Per-section lengths (m), their rates (m/s, m/s^2).
    cable_lengths, cable_velocity, cable_acceleration : ndarray, shape (n_sections, N)
        The same in actuator (tangled) coordinates.
    """

    t: float
    section_lengths: np.ndarray
    section_velocity: np.ndarray
    section_acceleration: np.ndarray
    cable_lengths: np.ndarray
    cable_velocity: np.ndarray
    cable_acceleration: np.ndarray


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A checked, sampled jerk-limited trajectory.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times (s): ``k / rate_hz`` and, last, exactly ``duration``.
    section_lengths : ndarray, shape (K, n_sections, N)
        Per-section (untangled) lengths (m); exact waypoint values at both ends.
    config : ndarray, shape (K, n_sections, 3)
        (s [m], kappa [1/m], phi [rad]) per section.
    cable_lengths : ndarray, shape (K, n_sections, N)
        Actuator setpoints ``planner.tangle(section_lengths)`` (m).
    tip_position : ndarray, shape (K, 3)
        Tip position (m).
    section_velocity, section_acceleration : ndarray, shape (K, n_sections, N)
        Rates of the section lengths (m/s, m/s^2).
    cable_velocity, cable_acceleration : ndarray, shape (K, n_sections, N)
        Rates of the cable setpoints (m/s, m/s^2).
    duration : float
        Total time (s), ``t[-1]``.
    limits : MotionLimits
        Actuator limits (per DOF) the setpoints were checked against.
    rate_hz : float
        Sample rate (Hz).
    retime_factor : float
        1.0, or the factor the Ruckig limits were scaled by after the sampled
        check failed (velocity * f, acceleration * f^2, jerk * f^3).
    waypoint_times : ndarray, shape (W,)
        Time (s) at which each waypoint is reached (the arrival, before a dwell).
    rest_at : ndarray of bool, shape (W,)
        Whether the trajectory is at rest at each waypoint.
    model_name : str
        Name of the model it was planned for.
    """

    t: np.ndarray
    section_lengths: np.ndarray
    config: np.ndarray
    cable_lengths: np.ndarray
    tip_position: np.ndarray
    section_velocity: np.ndarray
    section_acceleration: np.ndarray
    cable_velocity: np.ndarray
    cable_acceleration: np.ndarray
    duration: float
    limits: MotionLimits
    rate_hz: float
    retime_factor: float = 1.0
    waypoint_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rest_at: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    model_name: str = ""
    profile: PiecewiseCubic | None = field(default=None, repr=False)
    actuators: ActuatorMap | None = field(default=None, repr=False)

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.t.size)

    def state_at(self, time_s: float) -> TrajectoryState:
        """Exact commanded state at any time (s), not interpolated from samples.

        Times before 0 give the start state, times at or after ``duration``
        the final (rest) state.
        """
        time_s = float(time_s)
        if not math.isfinite(time_s):
            raise InvalidInputError(f"time: must be finite, got {time_s!r}")
        if time_s <= 0.0 or time_s >= self.duration or self.profile is None:
            k = 0 if time_s <= 0.0 else -1
            return TrajectoryState(
                t=min(max(time_s, 0.0), self.duration),
                section_lengths=self.section_lengths[k].copy(),
                section_velocity=self.section_velocity[k].copy(),
                section_acceleration=self.section_acceleration[k].copy(),
                cable_lengths=self.cable_lengths[k].copy(),
                cable_velocity=self.cable_velocity[k].copy(),
                cable_acceleration=self.cable_acceleration[k].copy(),
            )
        shape = self.section_lengths.shape[1:]
        pos, vel, acc = (x[0].reshape(shape) for x in self.profile.evaluate([time_s]))
        amap = self.actuators
        return TrajectoryState(
            t=time_s,
            section_lengths=amap.sections(pos),
            section_velocity=amap.section_rates(vel),
            section_acceleration=amap.section_rates(acc),
            cable_lengths=pos,
            cable_velocity=vel,
            cable_acceleration=acc,
        )


# ---------------------------------------------------------------------------
# Checks
# ---------------------------------------------------------------------------


def rate_violations(t, cable_lengths, limits: MotionLimits, model: RobotModel) -> list[str]:
    """Velocity, acceleration and jerk violations of sampled setpoints (finite differences).

    Parameters
    ----------
    t : array_like, shape (K,)
        Increasing sample times (s).
    cable_lengths : array_like, shape (K, n_sections, N)
        Tangled setpoints (m).
    limits : MotionLimits
        Actuator limits.
    model : RobotModel

    Returns
    -------
    violations : list of str
        Empty when ``k! * (k-th divided difference)`` stays within the k-th
        limit for k = 1, 2, 3, with the slack described at :data:`RATE_TOLERANCE`.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(cable_lengths, dtype=float).reshape(t.size, -1)
    if t.size < 2:
        return []
    bounds = limits.flat(model)
    h_min = float(np.min(np.diff(t)))
    if h_min <= 0:
        return ["sample times are not increasing"]
    delta = 16.0 * np.finfo(float).eps * float(np.max(np.abs(x)))
    out = []
    dd = x
    for k, (what, unit, bound) in enumerate(
        zip(("velocity", "acceleration", "jerk"), ("m/s", "m/s^2", "m/s^3"), bounds), start=1
    ):
        if t.size <= k:
            break
        dd = np.diff(dd, axis=0) / (t[k:] - t[:-k])[:, None]
        estimate = math.factorial(k) * dd
        slack = RATE_TOLERANCE * bound + 2.0**k * delta / h_min**k
        excess = np.abs(estimate) - (bound + slack)
        if np.any(excess > 0):
            i, d = np.unravel_index(int(np.argmax(excess)), excess.shape)
            sec, cab = divmod(int(d), model.n_cables)
            out.append(
                f"section {sec + 1} actuator {cab + 1} {what} {estimate[i, d]:.6g} {unit} exceeds limit "
                f"{bound[d]:.6g} {unit} near t = {t[i]:.4f} s"
            )
    return out


def _box_mask(model: RobotModel, section_lengths: np.ndarray, cable_lengths: np.ndarray) -> np.ndarray:
    """Per-sample True where any length or travel limit is broken or the lengths are no arc, shape (K,)."""
    tol = LIMIT_TOLERANCE
    lo = model.length_min[:, None] - tol
    hi = model.length_max[:, None] + tol
    bad = np.any((section_lengths < lo) | (section_lengths > hi), axis=(-2, -1))
    for j, section in enumerate(model.sections):
        if section.actuator_min is not None:
            bad |= np.any(cable_lengths[:, j, :] < section.actuator_min - tol, axis=-1)
        if section.actuator_max is not None:
            bad |= np.any(cable_lengths[:, j, :] > section.actuator_max + tol, axis=-1)
    if model.n_cables > 3:
        bad |= actuator_map(model).inconsistency(section_lengths) > CONSISTENCY_TOLERANCE
    return bad


# ---------------------------------------------------------------------------
# Ruckig segments
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Segment:
    """One chained piece of motion (internal)."""

    leg: int  # index i of the leg points[i] -> points[i + 1]
    kind: str  # "line", "move", "brake", "stop" or "dwell"
    duration: float
    starts: np.ndarray  # (D, 9), relative to the segment start
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    end: tuple[np.ndarray, np.ndarray, np.ndarray]


def _ruckig(p0, v0, a0, p1, v1, a1, vmax, amax, jmax, *, velocity_interface=False, independent=False):
    """Solve one segment: phase synchronisation, else time (or none: every DOF on its own)."""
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
    raise TrajectoryError("ruckig", f"Ruckig could not compute a segment: {last}")


def _pieces(traj: ruckig.Trajectory, D: int):
    starts = np.zeros((D, _PIECES))
    p = np.zeros((D, _PIECES))
    v = np.zeros((D, _PIECES))
    a = np.zeros((D, _PIECES))
    j = np.zeros((D, _PIECES))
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


def _line_limits(delta, vmax, amax, jmax):
    """Per-DOF limits proportional to the move: phase synchronisation always succeeds."""
    mag = np.abs(delta)
    moving = mag > 0
    out = []
    for lim in (vmax, amax, jmax):
        scale = np.min(lim[moving] / mag[moving])
        out.append(np.where(moving, mag * scale, lim))
    return out


def _collinear(direction, *vectors) -> bool:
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


def _segment(leg, kind, p0, v0, a0, p1, v1, vmax, amax, jmax) -> _Segment | None:
    D = p0.size
    zero = np.zeros(D)
    if kind == "line":
        delta = p1 - p0
        if not np.any(delta):
            return None
        limits = _line_limits(delta, vmax, amax, jmax)
        traj = _ruckig(p0, zero, zero, p1, zero, zero, *limits)
    elif kind == "brake":
        # synchronised: a straight stop when velocity and acceleration are collinear
        direction = v0 if np.any(v0) else a0
        limits = _line_limits(direction, vmax, amax, jmax) if _collinear(direction, v0, a0) else (vmax, amax, jmax)
        traj = _ruckig(p0, v0, a0, p0, zero, zero, *limits, velocity_interface=True)
    elif kind == "stop":
        # every actuator stops as fast as it can: the shortest excursion of each
        traj = _ruckig(p0, v0, a0, p0, zero, zero, vmax, amax, jmax, velocity_interface=True, independent=True)
    else:
        # States collinear with the move (preempting a straight leg along its own line, passing
        # collinear waypoints): proportional limits keep it an exact straight line; the boundary
        # states are within them whenever they are within the actuator limits.
        delta = p1 - p0
        if _collinear(delta, v0, a0, v1):
            traj = _ruckig(p0, v0, a0, p1, v1, zero, *_line_limits(delta, vmax, amax, jmax))
        else:
            traj = _ruckig(p0, v0, a0, p1, v1, zero, vmax, amax, jmax)
    duration = float(traj.duration)
    starts, p, v, a, j = _pieces(traj, D)
    if kind == "line":
        end = (p1.copy(), zero, zero)  # exact to round-off for phase-synchronised lines
    else:
        # Where Ruckig's profile really ends: its step 2 meets target positions only to
        # ~1e-8 m. Chaining from the true end keeps the trajectory exactly C2.
        profiles = traj.profiles[0]
        end = tuple(np.array([getattr(prof, f)[7] for prof in profiles]) for f in ("p", "v", "a"))
        if kind in ("brake", "stop"):
            end = (end[0], zero, zero)
    return _Segment(leg, kind, duration, starts, p, v, a, j, end)


def _dwell(leg, pos, seconds) -> _Segment:
    D = pos.size
    z = np.zeros((D, _PIECES))
    p = np.broadcast_to(pos[:, None], (D, _PIECES)).copy()
    zero = np.zeros(D)
    return _Segment(leg, "dwell", float(seconds), z.copy(), p, z.copy(), z.copy(), z.copy(), (pos.copy(), zero, zero))


# ---------------------------------------------------------------------------
# Planning
# ---------------------------------------------------------------------------


def _to_lengths(model: RobotModel, value, kind: str, name: str) -> np.ndarray:
    """(..., n, 3) configs or (..., n, N) lengths -> (..., n, N) section lengths."""
    if kind == "config":
        arr = as_finite_array(value, name, last_dims=(model.n_sections, 3))
        return section_lengths_from_configs(model, arr)
    arr = as_finite_array(value, name, last_dims=(model.n_sections, model.n_cables))
    return arr.copy()


def _resolve_kind(model: RobotModel, arr: np.ndarray, kind: str | None) -> str:
    if kind is not None:
        if kind not in WAYPOINT_KINDS:
            raise InvalidInputError(f"kind: must be one of {WAYPOINT_KINDS}, got {kind!r}")
        return kind
    last = arr.shape[-1] if arr.ndim else None
    if last == 3:
        return "config"
    if last == model.n_cables:
        return "lengths"
    raise InvalidInputError(
        f"waypoints: expected configurations (W, {model.n_sections}, 3) or lengths "
        f"(W, {model.n_sections}, {model.n_cables}), got shape {arr.shape}"
    )


def _check_inside(model: RobotModel, lengths: np.ndarray, name: str) -> np.ndarray:
    """Raise InvalidInputError naming the first shape (..., n, N) outside the model's limits."""
    batch = lengths.reshape(-1, model.n_sections, model.n_cables)
    if np.any(batch <= 0):
        raise InvalidInputError(f"{name}: every length must be > 0 m, got min {batch.min():g}")
    if model.n_cables > 3:
        off = actuator_map(model).inconsistency(batch)
        if np.any(off > LIMIT_TOLERANCE):
            i = int(np.argmax(off > LIMIT_TOLERANCE))
            where = f"{name}[{i}]" if lengths.ndim == 3 else name
            raise InvalidInputError(
                f"{where}: the lengths of some section are not those of any constant-curvature arc "
                f"(off by {off[i]:.3g} m); with {model.n_cables} cables per section they must satisfy "
                f"{model.n_cables - 3} linear condition(s), e.g. l1 + l3 = l2 + l4 for four cables"
            )
    cables = tangle(model, batch)
    if not np.any(_box_mask(model, batch, cables)):
        return cables.reshape(lengths.shape)
    for i in range(batch.shape[0]):
        problems = limit_violations(model, cables[i])
        if problems:
            where = f"{name}[{i}]" if lengths.ndim == 3 else name
            raise InvalidInputError(f"{where}: outside the model's limits: {'; '.join(problems)}")


def _pass_velocity(points, durations, vmax):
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


def plan_trajectory(
    model: RobotModel,
    waypoints,
    *,
    start=None,
    start_velocity=None,
    start_acceleration=None,
    rate_hz: float = 500.0,
    limits: MotionLimits | None = None,
    pass_through: bool = False,
    kind: str | None = None,
    dwell=None,
) -> Trajectory:
    """Jerk-limited, time-synchronised trajectory through a sequence of shapes.

    Parameters
    ----------
    model : RobotModel
    waypoints : array_like, shape (W, n_sections, 3) or (W, n_sections, N)
        Section configurations (s [m], kappa [1/m], phi [rad]) or per-section
        lengths (m), in order; a single waypoint (2-D) is accepted. Every
        waypoint must be inside the model's limits.
    start : array_like, shape (n_sections, 3) or (n_sections, N), optional
        Start shape, of the same kind as the waypoints. Default: the first
        waypoint (the trajectory then starts there).
    start_velocity, start_acceleration : array_like, shape (n_sections, N), optional
        Rates of the per-section lengths at the start (m/s, m/s^2), e.g. the
        commanded state of a running trajectory being preempted. Default 0.
        Their tangled values must be within the actuator limits.
    rate_hz : float
        Sample rate (Hz), > 0.
    limits : MotionLimits, optional
        Actuator limits; default :func:`limits_from_model`. They may only
        tighten the model's limits.
    pass_through : bool
        False (default): stop at every waypoint (rest-to-rest straight lines).
        True: pass interior waypoints with a heuristic velocity (per actuator:
        the smaller of the neighbouring legs' mean speeds, 0 where the motion
        reverses); any leg that leaves a box falls back to rest at its ends.
    kind : {"config", "lengths"}, optional
        How to read ``waypoints`` and ``start``. By default from the shape;
        when N == 3 the shapes coincide and they are read as configurations.
    dwell : array_like, shape (W,), optional
        Seconds to hold still at each waypoint after reaching it (>= 0). A
        waypoint with a dwell is a rest point.

    Returns
    -------
    Trajectory
        Sampled, tangled and checked: every sample is finite and inside every
        box (:func:`planner.safety.limit_violations` is empty) and the
        finite-difference rates of the cable setpoints are within the limits.

    Raises
    ------
    InvalidInputError
        Bad input (shapes, non-finite values, waypoints outside the limits,
        start rates beyond the actuator limits, ...).
    TrajectoryError
        Valid input that yielded no acceptable trajectory (see its ``status``).
    """
    t_begin = time.perf_counter()
    if not isinstance(model, RobotModel):
        raise InvalidInputError(f"model: expected a RobotModel, got {type(model).__name__}")
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.floating, np.integer)):
        raise InvalidInputError(f"rate_hz: must be a number, got {type(rate_hz).__name__}")
    rate_hz = float(rate_hz)
    if not math.isfinite(rate_hz) or rate_hz <= 0 or rate_hz > 1e6:
        raise InvalidInputError(f"rate_hz: must be > 0 Hz and <= 1 MHz, got {rate_hz!r}")
    n, N = model.n_sections, model.n_cables
    D = n * N

    raw = as_finite_array(waypoints, "waypoints")
    if raw.ndim == 2:
        raw = raw[None]
    if raw.ndim != 3 or raw.shape[0] < 1:
        raise InvalidInputError(
            f"waypoints: expected shape (W, {n}, 3) or (W, {n}, {N}) with W >= 1, got {np.shape(waypoints)}"
        )
    kind = _resolve_kind(model, raw, kind)
    wp_lengths = _to_lengths(model, raw, kind, "waypoints")
    wp_cables = _check_inside(model, wp_lengths, "waypoints")
    W = wp_lengths.shape[0]

    if start is None:
        start_lengths = wp_lengths[0].copy()
        points_l = wp_lengths
        points_c = wp_cables
        wp_offset = 0  # waypoint w is point w
    else:
        start_lengths = _to_lengths(model, start, kind, "start")
        if start_lengths.shape != (n, N):
            raise InvalidInputError(f"start: expected one shape, got {np.shape(start)}")
        start_cables = _check_inside(model, start_lengths, "start")
        points_l = np.concatenate([start_lengths[None], wp_lengths])
        points_c = np.concatenate([start_cables[None], wp_cables])
        wp_offset = 1

    if dwell is None:
        dwell_w = np.zeros(W)
    else:
        dwell_w = as_finite_array(dwell, "dwell")
        if dwell_w.shape != (W,):
            raise InvalidInputError(f"dwell: expected one value per waypoint, shape ({W},), got {dwell_w.shape}")
        if np.any(dwell_w < 0):
            raise InvalidInputError(f"dwell: must be >= 0 s, got min {dwell_w.min():g}")

    limits = _checked_limits(model, limits)
    amap = actuator_map(model)
    v0_s, a0_s, v0, a0 = _start_rates(model, amap, limits, start_velocity, start_acceleration)
    moving_start = bool(np.any(v0) or np.any(a0))
    if moving_start and dwell_w[0] > 0 and start is None:
        raise InvalidInputError("dwell: the first waypoint is the moving start, it cannot dwell there (dwell[0] > 0)")
    if moving_start and points_l.shape[0] == 1:  # a moving start must come back to its only waypoint
        points_l = np.concatenate([points_l, points_l])
        points_c = np.concatenate([points_c, points_c])
        wp_offset = 1

    points = points_c.reshape(-1, D)  # (P, D) actuator coordinates
    P = points.shape[0]
    point_dwell = np.zeros(P)
    point_dwell[wp_offset:] = dwell_w
    rest = np.ones(P, dtype=bool)
    pass_v = np.zeros_like(points)
    if pass_through and P > 2:
        vmax, amax, jmax = limits.flat(model)
        legs = [_segment(i, "line", points[i], None, None, points[i + 1], None, vmax, amax, jmax) for i in range(P - 1)]
        pass_v = _pass_velocity(points, np.array([0.0 if s is None else s.duration for s in legs]), vmax)
        rest[1:-1] = ~np.any(pass_v[1:-1] != 0, axis=1) | (point_dwell[1:-1] > 0)

    factor = 1.0
    brake = None  # how a moving start first comes to rest, once needed: "brake", then "stop"
    while True:
        used = limits if factor == 1.0 else limits.scaled(factor)
        segments, arrival = _plan_segments(points, pass_v * factor, rest, point_dwell, v0, a0, brake, used, model)
        sampled = _sample(segments, points, v0, a0, rate_hz, amap, model, start_lengths, points_l[-1], v0_s, a0_s)
        bad = _box_mask(model, sampled["section_lengths"], sampled["cable_lengths"])
        if np.any(bad):
            legs_bad = sorted({(segments[s].leg, segments[s].kind) for s in sampled["segment_of"][bad]})
            brake, fixed = _fix_legs(legs_bad, rest, brake, moving_start)
            if fixed:
                log.info("trajectory leaves a limit box; fixing legs %s", sorted({leg for leg, _ in legs_bad}))
                continue
            raise TrajectoryError("limits", _limits_message(model, amap, sampled, int(np.argmax(bad)), moving_start))
        rates = rate_violations(sampled["t"], sampled["cable_lengths"], limits, model)
        if rates:
            if factor > _RETIME_FACTOR**_MAX_RETIME:
                factor *= _RETIME_FACTOR
                log.warning("sampled setpoints exceed a rate limit (%s); re-timing with factor %.4f", rates[0], factor)
                continue
            raise TrajectoryError("rates", f"setpoints exceed a rate limit after re-timing: {rates[0]}")
        break

    traj = _finish(model, sampled, limits, rate_hz, factor, arrival, rest, wp_offset, amap)
    log.debug(
        "planned %d waypoints: %.3f s, %d samples in %.2f ms",
        W,
        traj.duration,
        traj.n_samples,
        1e3 * (time.perf_counter() - t_begin),
    )
    return traj


def _checked_limits(model: RobotModel, limits) -> MotionLimits:
    """Per-DOF limits for a plan: the model's, or tighter ones given by the caller."""
    base = limits_from_model(model)
    if limits is None:
        return base
    if not isinstance(limits, MotionLimits):
        raise InvalidInputError(f"limits: expected a MotionLimits, got {type(limits).__name__}")
    limits = limits.per_dof(model)
    for name in ("velocity", "acceleration", "jerk"):
        mine, allowed = getattr(limits, name), getattr(base, name)
        over = mine > allowed * (1 + 1e-12)
        if np.any(over):
            raise InvalidInputError(
                f"limits.{name}: may only tighten the model's actuator limits, got {mine[over].max():g} "
                f"> {allowed[over].min():g}"
            )
    return limits


def _start_rates(model: RobotModel, amap: ActuatorMap, limits: MotionLimits, start_velocity, start_acceleration):
    """Validated start rates: (section velocity, section acceleration) (n, N) and the cable ones (D,)."""
    n, N = model.n_sections, model.n_cables
    vmax, amax, jmax = limits.flat(model)
    v0_s = np.zeros((n, N)) if start_velocity is None else _rates(model, start_velocity, "start_velocity")
    a0_s = np.zeros((n, N)) if start_acceleration is None else _rates(model, start_acceleration, "start_acceleration")
    v0 = amap.cable_rates(v0_s).ravel()
    a0 = amap.cable_rates(a0_s).ravel()
    for name, value, bound in (("start_velocity", v0, vmax), ("start_acceleration", a0, amax)):
        over = np.abs(value) - bound * (1 + RATE_TOLERANCE) - 1e-12
        if np.any(over > 0):
            d = int(np.argmax(over))
            raise InvalidInputError(
                f"{name}: the tangled rate of section {d // N + 1} actuator {d % N + 1} is {value[d]:.6g}, "
                f"beyond its limit {bound[d]:.6g}"
            )
    # With finite jerk the acceleration takes |a|/j to vanish, meanwhile the velocity
    # still changes by a|a|/(2j): a start that would overshoot the velocity limit
    # that way cannot be continued within the limits (a Ruckig trajectory never has one).
    coast = v0 + a0 * np.abs(a0) / (2.0 * jmax)
    over = np.abs(coast) - vmax * (1 + RATE_TOLERANCE) - 1e-12
    if np.any(over > 0):
        d = int(np.argmax(over))
        raise InvalidInputError(
            f"start_acceleration: section {d // N + 1} actuator {d % N + 1} moves at {v0[d]:.6g} m/s and "
            f"accelerates at {a0[d]:.6g} m/s^2: with jerk limit {jmax[d]:.6g} m/s^3 its velocity reaches "
            f"{coast[d]:.6g} m/s, beyond the limit {vmax[d]:.6g} m/s"
        )
    if amap.residual is not None:
        for name, value in (("start_velocity", v0_s), ("start_acceleration", a0_s)):
            off = float(amap.inconsistency(value))
            if off > 1e-9 * max(1.0, float(np.abs(value).max())):
                raise InvalidInputError(
                    f"{name}: the rates of some section do not keep its lengths on a constant-curvature arc "
                    f"(off by {off:.3g}); with {N} cables they must satisfy the same linear conditions as the lengths"
                )
    if not (np.any(np.abs(v0) > _REST_EPS) or np.any(np.abs(a0) > _REST_EPS)):
        v0 = np.zeros_like(v0)
        a0 = np.zeros_like(a0)
    return v0_s, a0_s, v0, a0


def _fix_legs(legs_bad, rest, brake, moving_start):
    """Fix the legs whose samples leave a box: rest at their pass-through points, brake a moving start.

    Straight lines and dwells cannot leave the (convex) boxes, so only "move" legs (and a
    brake that is not straight) can be at fault. Returns (brake, whether anything changed);
    ``rest`` is updated in place.
    """
    P = rest.size
    changed = False
    for leg, kind in legs_bad:
        fixed = False
        if kind == "move":
            for end in (leg, leg + 1):
                if 0 < end < P - 1 and not rest[end]:
                    rest[end] = True
                    fixed = True
            if not fixed and leg == 0 and moving_start and brake is None:
                brake, fixed = "brake", True
        elif kind == "brake":
            brake, fixed = "stop", True
        changed |= fixed
    return brake, changed


def _limits_message(model, amap, sampled, k, moving_start) -> str:
    problems = limit_violations(model, sampled["cable_lengths"][k : k + 1])
    if not problems:
        off = float(amap.inconsistency(sampled["section_lengths"][k]))
        problems = [f"the section lengths are {off:.3g} m off any constant-curvature arc"]
    hint = ""
    if moving_start:
        hint = (
            "; the start state moves too fast to stop inside the limits"
            if model.n_cables == 3
            else f"; with {model.n_cables} cables per section a moving start must move along a straight line "
            "(as every rest-to-rest leg does) and stop inside the limits"
        )
    return f"cannot keep the trajectory inside the limits at t = {sampled['t'][k]:.4f} s ({'; '.join(problems)}){hint}"


def _rates(model: RobotModel, value, name: str) -> np.ndarray:
    arr = as_finite_array(value, name, last_dims=(model.n_sections, model.n_cables))
    if arr.shape != (model.n_sections, model.n_cables):
        raise InvalidInputError(f"{name}: expected shape ({model.n_sections}, {model.n_cables}), got {arr.shape}")
    return arr


def _plan_segments(points, pass_v, rest, point_dwell, v0, a0, brake, limits, model):
    """Chain the segments through ``points`` (P, D); returns (segments, arrival time of every point)."""
    vmax, amax, jmax = limits.flat(model)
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
        add(_dwell(0, pos, point_dwell[0]))
    for i in range(P - 1):
        target_v = zero if rest[i + 1] else pass_v[i + 1]
        if i == 0 and brake is not None:
            seg = _segment(0, brake, pos, vel, acc, None, None, vmax, amax, jmax)
            add(seg)
            pos, vel, acc = seg.end
        if not np.any(vel) and not np.any(acc) and not np.any(target_v):
            add(_segment(i, "line", pos, None, None, points[i + 1], None, vmax, amax, jmax))
            pos, vel, acc = points[i + 1], zero, zero
        else:
            seg = _segment(i, "move", pos, vel, acc, points[i + 1], target_v, vmax, amax, jmax)
            add(seg)
            if np.any(target_v):
                pos, vel, acc = seg.end  # pass through within Ruckig's precision
            else:
                # rest point: creep the last <= 1e-8 m in a straight line, so rest points are exact
                add(_segment(i, "line", seg.end[0], None, None, points[i + 1], None, vmax, amax, jmax))
                pos, vel, acc = points[i + 1], zero, zero
        arrival[i + 1] = clock
        if point_dwell[i + 1] > 0:
            add(_dwell(i, pos, point_dwell[i + 1]))
    return segments, arrival


def _time_grid(duration: float, rate_hz: float) -> np.ndarray:
    if duration <= 0.0:
        return np.zeros(1)
    k = np.arange(math.ceil(duration * rate_hz) + 1)
    t = k / rate_hz
    t = t[t < duration - END_GAP / rate_hz]
    if t.size == 0:
        t = np.zeros(1)
    return np.append(t, duration)


def _sample(segments, points, v0, a0, rate_hz, amap, model, start_lengths, goal_lengths, v0_s, a0_s):
    D = points.shape[1]
    n, N = amap.shape
    offsets = np.cumsum([0.0] + [s.duration for s in segments])
    duration = float(offsets[-1])
    if segments:
        starts = np.concatenate([s.starts + off for s, off in zip(segments, offsets)], axis=1)
        cat = [np.concatenate([getattr(s, f) for s in segments], axis=1) for f in ("p", "v", "a", "j")]
    else:
        starts = np.zeros((D, 0))
        cat = [np.zeros((D, 0))] * 4
    final = points[-1]
    starts = np.maximum.accumulate(np.concatenate([starts, np.full((D, 1), duration)], axis=1), axis=1)
    p = np.concatenate([cat[0], final[:, None]], axis=1)
    v = np.concatenate([cat[1], np.zeros((D, 1))], axis=1)
    a = np.concatenate([cat[2], np.zeros((D, 1))], axis=1)
    j = np.concatenate([cat[3], np.zeros((D, 1))], axis=1)
    for arr in (starts, p, v, a, j):
        arr.setflags(write=False)
    profile = PiecewiseCubic(starts=starts, p=p, v=v, a=a, j=j)
    t = _time_grid(duration, rate_hz)
    pos, vel, acc = profile.evaluate(t)
    K = t.size
    cpos = pos.reshape(K, n, N)
    cvel = vel.reshape(K, n, N)
    cacc = acc.reshape(K, n, N)
    lengths = amap.sections(cpos)
    svel = amap.section_rates(cvel)
    sacc = amap.section_rates(cacc)
    # exact end points
    lengths[0] = start_lengths
    svel[0] = v0_s
    sacc[0] = a0_s
    cvel[0] = v0.reshape(n, N)
    cacc[0] = a0.reshape(n, N)
    if K > 1:
        lengths[-1] = goal_lengths
        svel[-1] = 0.0
        sacc[-1] = 0.0
        cvel[-1] = 0.0
        cacc[-1] = 0.0
    cables = tangle(model, lengths)
    segment_of = np.clip(np.searchsorted(offsets, t, side="right") - 1, 0, max(len(segments) - 1, 0))
    return {
        "t": t,
        "duration": duration,
        "section_lengths": lengths,
        "section_velocity": svel,
        "section_acceleration": sacc,
        "cable_lengths": cables,
        "cable_velocity": cvel,
        "cable_acceleration": cacc,
        "profile": profile,
        "offsets": offsets,
        "segment_of": segment_of,
    }


def _finish(model, sampled, limits, rate_hz, factor, arrival, rest, wp_offset, amap) -> Trajectory:
    lengths = sampled["section_lengths"]
    config = configs_from_section_lengths(model, lengths)
    tip = tip_position(model, config)
    arrays = {
        "t": sampled["t"],
        "section_lengths": lengths,
        "config": config,
        "cable_lengths": sampled["cable_lengths"],
        "tip_position": tip,
        "section_velocity": sampled["section_velocity"],
        "section_acceleration": sampled["section_acceleration"],
        "cable_velocity": sampled["cable_velocity"],
        "cable_acceleration": sampled["cable_acceleration"],
    }
    for name, arr in arrays.items():
        if not np.all(np.isfinite(arr)):
            raise TrajectoryError("safety", f"non-finite {name} in the sampled trajectory")
        arr.setflags(write=False)
    problems = limit_violations(model, arrays["cable_lengths"])
    if problems:
        raise TrajectoryError("safety", f"sampled setpoints failed the safety check: {'; '.join(problems)}")
    arrival = arrival[wp_offset:].copy()
    rest_w = rest[wp_offset:].copy()
    for extra in (arrival, rest_w):
        extra.setflags(write=False)
    return Trajectory(
        **arrays,
        duration=float(sampled["duration"]),
        limits=limits,
        rate_hz=rate_hz,
        retime_factor=factor,
        waypoint_times=arrival,
        rest_at=rest_w,
        model_name=model.name,
        profile=sampled["profile"],
        actuators=amap,
    )
