"""The inputs of :func:`planner.trajectory.plan_trajectory`, checked: its waypoints and start, the points they
make, the rate and the dwells."""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInputError, check_array, check_bool, check_number
from planner.robot import Robot
from planner.trajectory._types import MotionState, Waypoints, check_shapes_inside


def check_request(robot: Robot, waypoints, start, rate_hz, pass_through) -> tuple[float, bool]:
    """Refuse waypoints of another type or robot, a start that is not a :class:`MotionState`, a bad rate or
    ``pass_through`` flag (:class:`InvalidInputError`); the rate and the flag, checked."""
    if not isinstance(waypoints, Waypoints):
        raise InvalidInputError(
            f"waypoints: expected planner.Waypoints, got {type(waypoints).__name__}; say what the numbers are with "
            "Waypoints.from_configs(robot, configs) or Waypoints.from_section_lengths(robot, lengths)"
        )
    n, N = robot.n_sections, robot.n_cables
    if waypoints.robot_name != robot.name or waypoints.section_lengths.shape[1:] != (n, N):
        raise InvalidInputError(f"waypoints: built for robot {waypoints.robot_name!r}, not {robot.name!r}")
    if start is not None and not isinstance(start, MotionState):
        raise InvalidInputError(
            f"start: expected a planner.MotionState (MotionState.at_rest(lengths), MotionState.at_rest_config(robot, "
            f"config), or a trajectory's state_at(t)), got {type(start).__name__}"
        )
    rate_hz = check_number(rate_hz, "rate_hz", low=0.0, high=1e6, strict=False, unit="Hz")
    if rate_hz <= 0:
        raise InvalidInputError(f"rate_hz: must be > 0 Hz and <= 1 MHz, got {rate_hz!r}")
    return rate_hz, check_bool(pass_through, "pass_through")


def through_points(robot: Robot, waypoints: Waypoints, start: MotionState | None):
    """The points a trajectory runs through: the start (unless none is given: then at rest at the first
    waypoint, which is the first point), then the waypoints.

    Returns
    -------
    start : MotionState
    points_l, points_c : ndarray, shape (P, n, N)
        Their section lengths and tangled cable lengths.
    wp_offset : int
        Waypoint ``w`` is point ``w + wp_offset``.

    Raises
    ------
    InvalidInputError
        A start of the wrong shape, or outside a box.
    """
    n, N = robot.n_sections, robot.n_cables
    wp_lengths = np.array(waypoints.section_lengths)
    wp_cables = np.array(waypoints.cable_lengths)
    if start is None:
        return MotionState.at_rest(wp_lengths[0]), wp_lengths, wp_cables, 0
    if start.section_lengths.shape != (n, N):
        raise InvalidInputError(f"start: expected lengths of shape ({n}, {N}), got {start.section_lengths.shape}")
    start_cables = check_shapes_inside(robot, np.array(start.section_lengths), "start")
    points_l = np.concatenate([np.array(start.section_lengths)[None], wp_lengths])
    points_c = np.concatenate([start_cables[None], wp_cables])
    return start, points_l, points_c, 1


def check_dwell(dwell, W: int) -> np.ndarray:
    """``dwell`` checked: one time (s, >= 0) per waypoint of ``W``; zeros when ``None``."""
    if dwell is None:
        return np.zeros(W)
    dwell_w = check_array(dwell, "dwell")
    if dwell_w.shape != (W,):
        raise InvalidInputError(f"dwell: expected one value per waypoint, shape ({W},), got {dwell_w.shape}")
    if np.any(dwell_w < 0):
        raise InvalidInputError(f"dwell: must be >= 0 s, got min {dwell_w.min():g}")
    return dwell_w
