"""plan_trajectory: validate, chain Ruckig segments in actuator space, sample, check, fix, return."""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from planner.errors import InvalidInputError, check_number
from planner.feasibility import limit_report
from planner.kinematics import configs_from_section_lengths, tip_position
from planner.robot import Robot, as_robot
from planner.safety import limit_violations
from planner.tangle import tangle
from planner.trajectory._limits import MotionLimits, checked_limits
from planner.trajectory._profile import PiecewiseCubic, TrajectoryError, TrajectoryStatus
from planner.trajectory._request import check_dwell, check_request, through_points
from planner.trajectory._segments import Motion, chain_segments, fix_legs, make_segment, pass_velocity
from planner.trajectory._types import MotionState, Trajectory, Waypoints, check_shapes_inside

log = logging.getLogger("planner.trajectory")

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

_RETIME_FACTOR = 0.97
_MAX_RETIME = 10
_REST_EPS = 1e-12  # |v| (m/s) and |a| (m/s^2) below this count as rest


def plan_trajectory(
    robot,
    waypoints: Waypoints,
    *,
    start: MotionState | None = None,
    dwell=None,
    rate_hz: float = 500.0,
    limits: MotionLimits | None = None,
    pass_through: bool = False,
) -> Trajectory:
    """Jerk-limited, time-synchronised trajectory through a sequence of shapes.

    Parameters
    ----------
    robot : Robot or RobotModel
    waypoints : Waypoints
        The shapes, in order: :meth:`Waypoints.from_configs` or
        :meth:`Waypoints.from_section_lengths` (a bare array is refused: with three
        cables a configuration and a set of lengths have the same shape).
    start : MotionState, optional
        Where the trajectory starts: :meth:`MotionState.at_rest`,
        :meth:`MotionState.at_rest_config`, or a moving commanded state (for
        example ``Trajectory.state_at(t)`` of a trajectory being preempted).
        Its tangled rates must be within the actuator limits. Default: at rest
        at the first waypoint.
    dwell : array_like, shape (W,), optional
        Seconds to hold still at each waypoint after reaching it (>= 0). A
        waypoint with a dwell is a rest point.
    rate_hz : float
        Sample rate (Hz), > 0.
    limits : MotionLimits, optional
        Actuator limits; default the robot's. They may only tighten them.
    pass_through : bool
        False (default): stop at every waypoint (rest-to-rest straight lines).
        True: pass interior waypoints with a heuristic velocity (per actuator:
        the smaller of the neighbouring legs' mean speeds, 0 where the motion
        reverses); any leg that leaves a box falls back to rest at its ends.

    Returns
    -------
    Trajectory
        Sampled, tangled and checked: every sample is finite and inside every
        box (:func:`planner.safety.limit_violations` is empty) and the
        finite-difference rates of the cable setpoints are within the limits.

    Raises
    ------
    InvalidInputError
        Bad input (untyped waypoints, waypoints for another robot, a start
        outside the limits, start rates beyond the actuator limits, ...).
    TrajectoryError
        Valid input that yielded no acceptable trajectory (see its ``status``).
    """
    t_begin = time.perf_counter()
    robot = as_robot(robot)
    rate_hz, pass_through = check_request(robot, waypoints, start, rate_hz, pass_through)
    D = robot.n_sections * robot.n_cables
    W = waypoints.section_lengths.shape[0]
    start, points_l, points_c, wp_offset = through_points(robot, waypoints, start)
    start_lengths = np.array(start.section_lengths)

    dwell_w = check_dwell(dwell, W)
    limits = checked_limits(robot, limits)
    start_rates = _start_rates(robot, limits, start)

    points = points_c.reshape(-1, D)  # (P, D) actuator coordinates
    P = points.shape[0]
    point_dwell = np.zeros(P)
    point_dwell[wp_offset:] = dwell_w
    rest, pass_v = _passing(robot, limits, points, point_dwell, pass_through)
    sampled, factor, arrival = _sample_inside_limits(
        robot, limits, rate_hz, points, pass_v, rest, point_dwell, start_rates, start_lengths, points_l[-1]
    )
    traj = _finish(robot, sampled, limits, rate_hz, factor, arrival, rest, point_dwell, wp_offset)
    log.debug(
        "planned %d waypoints: %.3f s, %d samples in %.2f ms",
        W,
        traj.duration,
        traj.n_samples,
        1e3 * (time.perf_counter() - t_begin),
    )
    return traj


def _passing(robot: Robot, limits: MotionLimits, points, point_dwell, pass_through: bool):
    """Which points the trajectory rests at, and the velocity it passes the others with.

    Every point is a rest point unless ``pass_through``: then an interior point without a dwell is passed
    with the heuristic velocity of :func:`pass_velocity` (a rest point where that is zero).

    Returns
    -------
    rest : ndarray of bool, shape (P,)
    pass_v : ndarray, shape (P, D)
    """
    P = points.shape[0]
    rest = np.ones(P, dtype=bool)
    pass_v = np.zeros_like(points)
    vmax, amax, jmax = limits.flat(robot)
    if pass_through and P > 2:
        legs = [
            make_segment(i, Motion.LINE, points[i], None, None, points[i + 1], None, vmax, amax, jmax)
            for i in range(P - 1)
        ]
        pass_v = pass_velocity(points, np.array([0.0 if s is None else s.duration for s in legs]), vmax)
        rest[1:-1] = ~np.any(pass_v[1:-1] != 0, axis=1) | (point_dwell[1:-1] > 0)
    return rest, pass_v


def _sample_inside_limits(
    robot: Robot,
    limits: MotionLimits,
    rate_hz,
    points,
    pass_v,
    rest,
    point_dwell,
    start_rates,
    start_lengths,
    end_lengths,
):
    """Chain the segments through ``points`` and sample them until every sample keeps every limit.

    Legs whose samples leave a box are fixed (:func:`fix_legs`: rest at their pass-through points, ``rest``
    updated in place; a moving start brakes first); samples that exceed a rate limit are re-timed with the
    limits scaled down by ``_RETIME_FACTOR`` (at most ``_MAX_RETIME`` times).

    Parameters
    ----------
    start_rates : tuple
        :func:`_start_rates` of the start.
    start_lengths, end_lengths : ndarray, shape (n, N)
        The section lengths of the first and the last point.

    Returns
    -------
    sampled : dict
        :func:`_sample`'s samples.
    factor : float
        The scale of the limits the samples keep (1.0 unless re-timed).
    arrival
        :func:`chain_segments`'s arrival times.

    Raises
    ------
    TrajectoryError
        A box left where no leg can be fixed (``LIMITS``), or a rate limit exceeded after re-timing (``RATES``).
    """
    v0_s, a0_s, v0, a0 = start_rates
    moving_start = bool(np.any(v0) or np.any(a0))
    factor = 1.0
    brake = None  # how a moving start first comes to rest, once needed: BRAKE, then STOP
    while True:
        used = limits if factor == 1.0 else limits.scaled(factor)
        segments, arrival = chain_segments(points, pass_v * factor, rest, point_dwell, v0, a0, brake, *used.flat(robot))
        sampled = _sample(segments, points, v0, a0, rate_hz, robot, start_lengths, end_lengths, v0_s, a0_s)
        report = limit_report(robot, sampled["section_lengths"], sampled["cable_lengths"])
        bad = ~report.ok
        if np.any(bad):
            legs_bad = sorted({(segments[s].leg, segments[s].motion) for s in sampled["segment_of"][bad]})
            brake, fixed = fix_legs(legs_bad, rest, brake, moving_start)
            if fixed:
                log.info("trajectory leaves a limit box; fixing legs %s", sorted({leg for leg, _ in legs_bad}))
                continue
            raise TrajectoryError(
                TrajectoryStatus.LIMITS, _limits_message(robot, sampled, int(np.argmax(bad)), moving_start)
            )
        rates = rate_violations(sampled["t"], sampled["cable_lengths"], limits, robot)
        if rates:
            if factor > _RETIME_FACTOR**_MAX_RETIME:
                factor *= _RETIME_FACTOR
                log.warning("sampled setpoints exceed a rate limit (%s); re-timing with factor %.4f", rates[0], factor)
                continue
            raise TrajectoryError(TrajectoryStatus.RATES, f"setpoints exceed a rate limit after re-timing: {rates[0]}")
        return sampled, factor, arrival


def plan_stop(robot, start: MotionState, *, rate_hz: float = 500.0, limits: MotionLimits | None = None) -> Trajectory:
    """Brake a moving state to rest as fast as the actuator limits allow, where it comes to rest.

    The actuators decelerate together (a straight stop in actuator space when the velocity and
    acceleration are collinear, as along any rest-to-rest leg); if that would leave a box, every
    actuator stops on its own as fast as it can (the shortest excursion). A state at rest gives a
    one-sample trajectory.

    Parameters
    ----------
    robot : Robot or RobotModel
    start : MotionState
        The commanded state to stop from (for example ``Trajectory.state_at(t)``).
    rate_hz : float
        Sample rate (Hz).
    limits : MotionLimits, optional
        Actuator limits (may only tighten the robot's).

    Returns
    -------
    Trajectory
        Checked like every trajectory; its one waypoint is where it comes to rest.

    Raises
    ------
    InvalidInputError
        Bad input (see :func:`plan_trajectory`).
    TrajectoryError
        ``"limits"`` when no stop stays inside every limit.
    """
    robot = as_robot(robot)
    if not isinstance(start, MotionState):
        raise InvalidInputError(f"start: expected a planner.MotionState, got {type(start).__name__}")
    rate_hz = check_number(rate_hz, "rate_hz", low=0.0, high=1e6, unit="Hz")
    limits = checked_limits(robot, limits)
    start_lengths = np.array(start.section_lengths)
    p0 = check_shapes_inside(robot, start_lengths, "start").ravel()
    v0_s, a0_s, v0, a0 = _start_rates(robot, limits, start)
    vmax, amax, jmax = limits.flat(robot)
    last = None
    for motion in (Motion.BRAKE, Motion.STOP):
        segments = (
            []
            if not (np.any(v0) or np.any(a0))
            else [make_segment(0, motion, p0, v0, a0, None, None, vmax, amax, jmax)]
        )
        end = segments[0].end[0] if segments else p0
        points = np.stack([p0, end])
        goal = robot.actuators.sections(end.reshape(robot.n_sections, robot.n_cables))
        sampled = _sample(segments, points, v0, a0, rate_hz, robot, start_lengths, goal, v0_s, a0_s)
        report = limit_report(robot, sampled["section_lengths"], sampled["cable_lengths"])
        if np.all(report.ok):
            break
        last = _limits_message(robot, sampled, int(np.argmin(report.ok)), True)
    else:
        raise TrajectoryError(TrajectoryStatus.LIMITS, last)
    duration = sampled["duration"]
    return _finish(
        robot, sampled, limits, rate_hz, 1.0, np.array([0.0, duration]), np.ones(2, dtype=bool), np.zeros(2), 1
    )


def rate_violations(t, cable_lengths, limits: MotionLimits, robot) -> list[str]:
    """Velocity, acceleration and jerk violations of sampled setpoints (finite differences).

    Parameters
    ----------
    t : array_like, shape (K,)
        Increasing sample times (s).
    cable_lengths : array_like, shape (K, n_sections, N)
        Tangled setpoints (m).
    limits : MotionLimits
        Actuator limits.
    robot : Robot or RobotModel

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
    bounds = limits.flat(robot)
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
            sec, cab = divmod(int(d), robot.n_cables)
            out.append(
                f"section {sec + 1} actuator {cab + 1} {what} {estimate[i, d]:.6g} {unit} exceeds limit "
                f"{bound[d]:.6g} {unit} near t = {t[i]:.4f} s"
            )
    return out


def _start_rates(robot: Robot, limits: MotionLimits, start: MotionState):
    """Validated start rates: (section velocity, section acceleration) (n, N) and the cable ones (D,)."""
    N = robot.n_cables
    amap = robot.actuators
    vmax, amax, jmax = limits.flat(robot)
    v0_s = np.array(start.section_velocity)
    a0_s = np.array(start.section_acceleration)
    v0 = amap.cable_rates(v0_s).ravel()
    a0 = amap.cable_rates(a0_s).ravel()
    for name, value, bound in (("start.section_velocity", v0, vmax), ("start.section_acceleration", a0, amax)):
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
            f"start.section_acceleration: section {d // N + 1} actuator {d % N + 1} moves at {v0[d]:.6g} m/s and "
            f"accelerates at {a0[d]:.6g} m/s^2: with jerk limit {jmax[d]:.6g} m/s^3 its velocity reaches "
            f"{coast[d]:.6g} m/s, beyond the limit {vmax[d]:.6g} m/s"
        )
    if amap.residual is not None:
        for name, value in (("start.section_velocity", v0_s), ("start.section_acceleration", a0_s)):
            off = float(amap.off_arc(value))
            if off > 1e-9 * max(1.0, float(np.abs(value).max())):
                raise InvalidInputError(
                    f"{name}: the rates of some section do not keep its lengths on a constant-curvature arc "
                    f"(off by {off:.3g}); with {N} cables they must satisfy the same linear conditions as the lengths"
                )
    if not (np.any(np.abs(v0) > _REST_EPS) or np.any(np.abs(a0) > _REST_EPS)):
        v0 = np.zeros_like(v0)
        a0 = np.zeros_like(a0)
    return v0_s, a0_s, v0, a0


def _limits_message(robot: Robot, sampled, k, moving_start) -> str:
    problems = limit_violations(robot, sampled["cable_lengths"][k : k + 1])
    if not problems:
        off = float(robot.actuators.off_arc(sampled["section_lengths"][k]))
        problems = [f"the section lengths are {off:.3g} m off any constant-curvature arc"]
    hint = ""
    if moving_start:
        hint = (
            "; the start state moves too fast to stop inside the limits"
            if robot.n_cables == 3
            else f"; with {robot.n_cables} cables per section a moving start must move along a straight line "
            "(as every rest-to-rest leg does) and stop inside the limits"
        )
    return f"cannot keep the trajectory inside the limits at t = {sampled['t'][k]:.4f} s ({'; '.join(problems)}){hint}"


def time_grid(duration: float, rate_hz: float) -> np.ndarray:
    """Sample times (s) of a trajectory of ``duration``: ``k / rate_hz``, then exactly ``duration`` (see END_GAP)."""
    if duration <= 0.0:
        return np.zeros(1)
    k = np.arange(math.ceil(duration * rate_hz) + 1)
    t = k / rate_hz
    t = t[t < duration - END_GAP / rate_hz]
    if t.size == 0:
        t = np.zeros(1)
    return np.append(t, duration)


def _sample(segments, points, v0, a0, rate_hz, robot: Robot, start_lengths, goal_lengths, v0_s, a0_s):
    D = points.shape[1]
    n, N = robot.n_sections, robot.n_cables
    amap = robot.actuators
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
    t = time_grid(duration, rate_hz)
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
    cables = tangle(robot, lengths)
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
        "segment_of": segment_of,
    }


def _finish(robot: Robot, sampled, limits, rate_hz, factor, arrival, rest, point_dwell, wp_offset) -> Trajectory:
    lengths = sampled["section_lengths"]
    config = configs_from_section_lengths(robot, lengths)
    tip = tip_position(robot, config)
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
            raise TrajectoryError(TrajectoryStatus.SAFETY, f"non-finite {name} in the sampled trajectory")
        arr.setflags(write=False)
    problems = limit_violations(robot, arrays["cable_lengths"])
    if problems:
        raise TrajectoryError(
            TrajectoryStatus.SAFETY, f"sampled setpoints failed the safety check: {'; '.join(problems)}"
        )
    arrival = arrival[wp_offset:].copy()
    rest_w = rest[wp_offset:].copy()
    dwell_w = np.asarray(point_dwell, dtype=float)[wp_offset:].copy()
    for extra in (arrival, rest_w, dwell_w):
        extra.setflags(write=False)
    return Trajectory(
        **arrays,
        duration=float(sampled["duration"]),
        limits=limits,
        rate_hz=rate_hz,
        retime_factor=factor,
        waypoint_times=arrival,
        waypoint_dwell=dwell_w,
        rest_at=rest_w,
        model_name=robot.name,
        profile=sampled["profile"],
        actuators=robot.actuators,
    )
