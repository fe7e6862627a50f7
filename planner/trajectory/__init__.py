"""Jerk-limited trajectories between shapes, with tangled cable setpoints.

A trajectory runs through a sequence of typed waypoints (:class:`Waypoints`,
built from configurations or from per-section lengths), is generated with
Ruckig (community edition: chained state-to-state segments, no intermediate
waypoints, no position limits), is sampled at a fixed rate, and every sample is
tangled into the actuator (cable) setpoints a controller receives.

How the actuator limits are guaranteed
--------------------------------------
The motion limits of a section belong to its actuators, i.e. to the *tangled*
cable lengths. For equally spaced cables the tangle map is exactly affine in the
per-section lengths (:class:`planner.robot.ActuatorMap`), so Ruckig runs over the
n_sections * N lengths expressed in actuator coordinates: Ruckig's own guarantee
is the guarantee on the tangled setpoints, and straight rest-to-rest legs stay
inside both convex boxes (section lengths and actuator travel). Every sample is
still checked (the feasibility contract, finite differences of the rates, and at
the end :func:`planner.safety.limit_violations`); segments that can overshoot
(moving starts, pass-through waypoints) are fixed or refused
(:mod:`planner.trajectory._segments`). With more than three cables per section
the lengths must also stay on constant-curvature arcs; straight legs between
arcs do, and a preemption is "brake along the old line, then go" when needed.

Failures
--------
Bad input raises :class:`~planner.errors.InvalidInputError`. Solver outcomes
raise :class:`TrajectoryError`, whose ``status`` is a :class:`TrajectoryStatus`
like Ruckig's result codes. Nothing is ever returned that is not finite or that
:func:`planner.safety.limit_violations` rejects.
"""

from planner.trajectory._brake import brake_duration, brake_excess, brake_state, brakeable_share
from planner.trajectory._coordinates import TARGET_SPEED_SHARE, TrackingCoordinates, TrackTarget
from planner.trajectory._limits import MotionLimits, limits_from_robot
from planner.trajectory._plan import END_GAP, RATE_TOLERANCE, plan_stop, plan_trajectory, rate_violations, time_grid
from planner.trajectory._profile import (
    PiecewiseCubic,
    TrajectoryError,
    TrajectoryStatus,
    line_limits,
    profile_pieces,
    solve_ruckig,
)
from planner.trajectory._segments import Motion, Segment, make_segment
from planner.trajectory._tracking import Tracker, TrackStatus, TrackStep
from planner.trajectory._types import MotionState, Trajectory, TrajectoryState, Waypoints

__all__ = [
    "END_GAP",
    "RATE_TOLERANCE",
    "TARGET_SPEED_SHARE",
    "Motion",
    "MotionLimits",
    "MotionState",
    "PiecewiseCubic",
    "Segment",
    "TrackStatus",
    "TrackStep",
    "TrackTarget",
    "Tracker",
    "TrackingCoordinates",
    "Trajectory",
    "TrajectoryError",
    "TrajectoryState",
    "TrajectoryStatus",
    "Waypoints",
    "brake_duration",
    "brake_excess",
    "brake_state",
    "brakeable_share",
    "limits_from_robot",
    "line_limits",
    "make_segment",
    "plan_stop",
    "plan_trajectory",
    "profile_pieces",
    "rate_violations",
    "solve_ruckig",
    "time_grid",
]
