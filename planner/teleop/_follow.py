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

import dataclasses
import itertools
import math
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
#: A rate command's target velocity is taken from a step of at least this long (s); a shorter one (an update
#: right after the command arrived) is probed this far ahead for it.
VELOCITY_STEP = 0.002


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
        self._rate: tuple[TeleopCommand, float, float] | None = None  # the rate command integrated last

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
        self._rate = None

    def update(
        self, command: TeleopCommand, received_at: float, now: float, environment: Environment, between=()
    ) -> TeleopTarget:
        """The target after ``command`` (received at ``received_at``) is held until ``now`` (both s, one clock).

        A rate command holds from when it was received until the next one was (each for at most
        :data:`planner.teleop.MAX_STEP` s): an update with a new command first moves the target by the ones
        held before it -- the command of the last update and ``between``, the ``(received_at, command)``
        pairs that arrived since, oldest first (a worker that fell behind saw only the newest) -- up to the
        new one's arrival, and then by the new one, so the target's travel is the time integral of the
        commands as they were received, whenever the updates run.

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
        received_at = check_number(received_at, "received_at", unit="s")
        before = self._config
        if command.mode in ("velocity", "tip"):
            shape, lengths, target, limited_by = self._rate_step(command, received_at, now, between)
        else:
            self._rate = None
            shape, limited = self.teleop.shape(command, before, 0.0)
            limited_by = _limit_name(command, limited)
            lengths = section_lengths_from_configs(self.robot, np.stack([before, shape]))
            target = TrackTarget.from_section_lengths(self.coordinates, lengths[1])
        self._time = max(self._time, now)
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

    def _held_before(self, command: TeleopCommand, received_at: float, between) -> tuple[TeleopCommand, float] | None:
        """The commands held since the last update until ``command`` arrived, as one: their time-weighted mean
        deflection (the rate modes are linear in it) and their total time (s); None when there was none."""
        chain = [] if self._rate is None else [(self._rate[1], self._rate[0])]
        chain += [(check_number(r, "received_at", unit="s"), c) for r, c in between if r > self._time]
        chain.append((received_at, command))
        total, weighted = 0.0, np.zeros(3)
        for (held_at, held), (next_at, _) in itertools.pairwise(chain):
            if not isinstance(held, TeleopCommand) or not held.same_axes(command):
                continue
            duration = min(next_at, held_at + MAX_STEP) - max(self._time, held_at)
            if duration > 0.0:
                total += duration
                weighted += duration * np.array([held.x, held.y, held.z or 0.0])
        if total <= 0.0:
            return None
        x, y, z = weighted / total
        return dataclasses.replace(command, x=x, y=y, z=z if command.mode == "tip" else None), total

    def _rate_step(self, command: TeleopCommand, received_at: float, now: float, between):
        """A rate command's update: the shape it moves the target to, the section lengths (2, n_sections, N) of
        the update's way (from the last target to it), the moving target, and what limited it."""
        start = self._time
        shape = before = self._config
        held = self._held_before(command, received_at, between) if received_at > start else None
        if held is not None:  # held from the last update until this one arrived (in steps of at most MAX_STEP)
            scale = 1.0 if self._rate is None else self._rate[2]
            steps = math.ceil(held[1] / MAX_STEP - 1e-9)
            for _ in range(steps):
                shape, _ = self.teleop.shape(held[0], shape, held[1] * scale / steps)
        begin, expires = max(start, received_at), received_at + MAX_STEP
        dt = max(0.0, min(now, expires) - begin)
        moved, limited = self.teleop.shape(command, shape, dt)
        limited_by = _limit_name(command, limited)
        lengths = section_lengths_from_configs(self.robot, np.stack([shape, moved]))
        velocity = None  # (a command past MAX_STEP leaves its target at rest)
        if now >= expires:
            pass
        elif dt >= VELOCITY_STEP:
            velocity = (lengths[1] - lengths[0]) / dt
        elif command.deflected:  # (too short a step to tell the velocity from: a probe of VELOCITY_STEP)
            probe, _ = self.teleop.shape(command, shape, VELOCITY_STEP)
            velocity = (section_lengths_from_configs(self.robot, probe) - lengths[0]) / VELOCITY_STEP
        target = TrackTarget.from_section_lengths(self.coordinates, lengths[1], velocity)
        scale = 1.0
        if target.speed_scale < 1.0 and velocity is not None:  # faster than the actuators go: as far as they can
            scale = target.speed_scale
            moved, limited = self.teleop.shape(command, shape, dt * scale)
            lengths[1] = section_lengths_from_configs(self.robot, moved)
            target = TrackTarget.from_section_lengths(self.coordinates, lengths[1], velocity * scale)
            limited_by = limited_by or "the actuators' velocity limits"
        self._rate = (command, received_at, scale)
        way = lengths if shape is before else np.stack([section_lengths_from_configs(self.robot, before), lengths[1]])
        return moved, way, target, limited_by

    def tip(self) -> np.ndarray | None:
        """Tip position (3,) of the target shape (m)."""
        return None if self._config is None else tip_position(self.robot, self._config)


def _limit_name(command: TeleopCommand, limited: bool) -> str | None:
    if not limited:
        return None
    if command.mode == "tip":
        return "the workspace edge or a limit of the robot (the tip goal is out of reach)"
    return f"a limit of the robot beyond section {command.section + 1}'s own (its curvature was reduced)"
