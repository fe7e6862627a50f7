"""The target an operator's held command moves: one update per teleop step, tracked every control tick.

:class:`TeleopFollower` keeps the shape the operator commands (the *target*, not where the trunk is: a
velocity command integrates on the target, so nothing the trunk lags by is lost) and turns the held
command into the next target at every update: position and grasp modes give a shape at rest, velocity
and tip modes move the target at the commanded rate (for at most :data:`planner.teleop.MAX_STEP` s after
the command arrived: a stick whose messages stop does not keep the trunk going). Each target is checked
as every planned motion is (:func:`planner.motion.first_collision`, the target and the straight way to
it); a target that would enter the environment is refused and the previous one held. The tracker
(:class:`planner.Tracker`) follows the target every tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.environment import Environment
from planner.errors import InvalidInputError, check_number
from planner.kinematics import check_config, configs_from_section_lengths, section_lengths_from_configs, tip_position
from planner.motion import MotionPlanner, first_collision
from planner.teleop._modes import MAX_STEP, TIP_SPEED, Teleop, TeleopCommand
from planner.trajectory import TrackingCoordinates, TrackTarget

#: Points on the straight way (in length space) from one target to the next that are checked against the
#: environment, besides the new target.
PATH_CHECKS = 1


@dataclass(frozen=True, eq=False)
class TeleopTarget:
    """One update of a :class:`TeleopFollower`.

    Attributes
    ----------
    config : ndarray, shape (n_sections, 3)
        The target shape (s [m], kappa [1/m], phi [rad]), inside every limit.
    target : TrackTarget
        The same, with the velocity it moves at, for a :class:`planner.Tracker`.
    limited_by : str or None
        What kept the target from the command: a limit of the robot, the workspace edge, the environment,
        the actuators' velocity limits; None when the command was followed in full.
    commanded_tip_speed : float or None
        Tip mode: the speed the command asks of the tip (m/s).
    refused : str or None
        Why the new target was refused and the previous one held (the environment); None otherwise.
    """

    config: np.ndarray
    target: TrackTarget
    limited_by: str | None
    commanded_tip_speed: float | None = None
    refused: str | None = None


class TeleopFollower:
    """The operator's target for one engagement of teleop: :meth:`engage` at the commanded shape, then
    :meth:`update` with the held command at every teleop step.

    Parameters
    ----------
    motion : MotionPlanner
        Its robot and reach planner (tip mode) and its check of motions against the environment.
    coordinates : TrackingCoordinates
        Of the same robot (the tracker's).
    """

    def __init__(self, motion: MotionPlanner, coordinates: TrackingCoordinates):
        if not isinstance(motion, MotionPlanner):
            raise InvalidInputError(f"motion: expected a planner.MotionPlanner, got {type(motion).__name__}")
        if not isinstance(coordinates, TrackingCoordinates) or coordinates.robot.model != motion.robot.model:
            raise InvalidInputError("coordinates: expected the TrackingCoordinates of the motion planner's robot")
        self.motion = motion
        self.robot = motion.robot
        self.coordinates = coordinates
        self.teleop = Teleop(self.robot, reach=motion.reach)
        self._config: np.ndarray | None = None
        self._time: float | None = None

    @property
    def config(self) -> np.ndarray | None:
        """The current target shape (None before :meth:`engage`)."""
        return None if self._config is None else self._config.copy()

    def engage(self, config, now: float) -> None:
        """Start from the shape ``config`` (n_sections, 3) (the commanded one) at time ``now`` (s)."""
        config = check_config(config, self.robot.n_sections, "config")
        if config.ndim != 2:
            raise InvalidInputError(f"config: expected shape ({self.robot.n_sections}, 3), got {config.shape}")
        self._config = np.array(config, dtype=float)
        self._time = check_number(now, "now", unit="s")

    def update(self, command: TeleopCommand, received_at: float, now: float, environment: Environment) -> TeleopTarget:
        """The target after ``command`` (received at ``received_at``) is held until ``now`` (both s, one clock).

        Raises
        ------
        InvalidInputError
            Before :meth:`engage`, or bad input (see :meth:`planner.Teleop.shape`).
        """
        if self._config is None:
            raise InvalidInputError("engage the follower at the commanded shape before updating it")
        if not isinstance(command, TeleopCommand):
            raise InvalidInputError(f"command: expected a planner.TeleopCommand, got {type(command).__name__}")
        now = check_number(now, "now", unit="s")
        rate_mode = command.mode in ("velocity", "tip")
        # a rate command moves the target from the last update until now, but not beyond MAX_STEP after it came
        until = min(now, check_number(received_at, "received_at", unit="s") + MAX_STEP)
        dt = max(0.0, min(until - self._time, MAX_STEP)) if rate_mode else 0.0
        self._time = max(self._time, now)
        before = self._config
        shape, limited = self.teleop.shape(command, before, dt)
        limited_by = _limit_name(command, limited)
        lengths = section_lengths_from_configs(self.robot, np.stack([before, shape]))
        velocity = (lengths[1] - lengths[0]) / dt if dt > 0.0 else None
        target = TrackTarget.from_section_lengths(self.coordinates, lengths[1], velocity)
        if target.speed_scale < 1.0 and dt > 0.0:  # faster than the actuators go: move as far as they can
            shape, limited = self.teleop.shape(command, before, dt * target.speed_scale)
            lengths = section_lengths_from_configs(self.robot, np.stack([before, shape]))
            target = TrackTarget.from_section_lengths(self.coordinates, lengths[1], (lengths[1] - lengths[0]) / dt)
            limited_by = limited_by or "the actuators' velocity limits"
        tip_speed = (
            TIP_SPEED * float(np.linalg.norm([command.x, command.y, command.z])) if command.mode == "tip" else None
        )
        share = np.linspace(0.0, 1.0, PATH_CHECKS + 2)[1:, None, None]
        way = configs_from_section_lengths(self.robot, lengths[0] + share * (lengths[1] - lengths[0]))
        way[-1] = shape
        hit, _ = first_collision(self.robot, environment, way)
        if hit is not None:
            _, label, depth = hit
            why = f"the commanded shape would enter the environment ({label}, {depth * 1e3:.1f} mm deep)"
            held = TrackTarget.from_section_lengths(self.coordinates, lengths[0])
            return TeleopTarget(before.copy(), held, f"the environment ({label})", tip_speed, why)
        self._config = shape
        return TeleopTarget(shape.copy(), target, limited_by, tip_speed)

    def tip(self) -> np.ndarray | None:
        """Tip position (3,) of the target shape (m)."""
        return None if self._config is None else tip_position(self.robot, self._config)


def _limit_name(command: TeleopCommand, limited: bool) -> str | None:
    if not limited:
        return None
    if command.mode == "tip":
        return "the workspace edge or a limit of the robot (the tip goal is out of reach)"
    return f"a limit of the robot beyond section {command.section + 1}'s own (its curvature was reduced)"
