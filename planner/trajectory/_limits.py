"""Actuator motion limits of a trajectory."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_array
from planner.robot import Robot, as_robot


@dataclass(frozen=True, eq=False)
class MotionLimits:
    """Velocity, acceleration and jerk limits of the actuators (tangled lengths).

    Parameters
    ----------
    velocity, acceleration, jerk : float or array_like
        Limits in m/s, m/s^2, m/s^3, > 0: a scalar (all actuators), one value
        per section, shape (n_sections,), or one per actuator, shape
        (n_sections, N). Stored as read-only float arrays of the given shape;
        :meth:`per_dof` broadcasts them for a robot.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self):
        for name in ("velocity", "acceleration", "jerk"):
            arr = check_array(getattr(self, name), f"limits.{name}")
            if arr.ndim > 2:
                raise InvalidInputError(
                    f"limits.{name}: expected a scalar, (n_sections,) or (n_sections, N), got shape {arr.shape}"
                )
            if np.any(arr <= 0):
                raise InvalidInputError(f"limits.{name}: every limit must be > 0, got min {arr.min():g}")
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def per_dof(self, robot) -> MotionLimits:
        """The same limits broadcast to shape (n_sections, N) for ``robot``."""
        want = (robot.n_sections, robot.n_cables)
        out = {}
        for name in ("velocity", "acceleration", "jerk"):
            arr = getattr(self, name)
            if arr.ndim == 1:
                if arr.shape != (robot.n_sections,):
                    raise InvalidInputError(
                        f"limits.{name}: per-section limits need {robot.n_sections} values for {robot.name}, "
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

    def flat(self, robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(velocity, acceleration, jerk), each flattened to shape (n_sections * N,)."""
        want = (robot.n_sections, robot.n_cables)
        full = self if all(getattr(self, f).shape == want for f in ("velocity", "acceleration", "jerk")) else None
        if full is None:
            full = self.per_dof(robot)
        return full.velocity.ravel(), full.acceleration.ravel(), full.jerk.ravel()


def limits_from_robot(robot) -> MotionLimits:
    """Actuator motion limits of ``robot`` (Robot or RobotModel), shape (n_sections, N) each (m/s, m/s^2, m/s^3)."""
    robot = as_robot(robot)
    return MotionLimits(velocity=robot.velocity_max, acceleration=robot.acceleration_max, jerk=robot.jerk_max)


def checked_limits(robot: Robot, limits) -> MotionLimits:
    """Per-DOF limits for a plan: the robot's, or tighter ones given by the caller."""
    base = limits_from_robot(robot)
    if limits is None:
        return base
    if not isinstance(limits, MotionLimits):
        raise InvalidInputError(f"limits: expected a MotionLimits, got {type(limits).__name__}")
    limits = limits.per_dof(robot)
    for name in ("velocity", "acceleration", "jerk"):
        mine, allowed = getattr(limits, name), getattr(base, name)
        over = mine > allowed * (1 + 1e-12)
        if np.any(over):
            raise InvalidInputError(
                f"limits.{name}: may only tighten the model's actuator limits, got {mine[over].max():g} "
                f"> {allowed[over].min():g}"
            )
    return limits
