"""The coordinates a :class:`planner.trajectory.Tracker` moves, and the targets it moves to.

:class:`TrackingCoordinates` are built once per robot and limits: with three cables per section the tangled
cable lengths themselves, with more three arc coordinates per section mapped through the tangle (so every
state is on its arcs by construction), with the limits scaled so that any motion within them keeps every
actuator's, and the boxes (section lengths, actuator travel) as linear rows in those coordinates.
:class:`TrackTarget` is a shape and the velocity it moves with, checked once when built (a tracker trusts
it every tick).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_array
from planner.robot import Robot, as_robot
from planner.tolerances import LENGTH_TOLERANCE
from planner.trajectory._brake import brakeable_share
from planner.trajectory._limits import MotionLimits, checked_limits
from planner.trajectory._types import check_shapes_inside

#: Target velocities are scaled into this fraction of the velocity limit (Ruckig needs some headroom to
#: catch up with a target that moves).
TARGET_SPEED_SHARE = 0.9


@dataclass(frozen=True, eq=False)
class TrackingCoordinates:
    """The coordinates a :class:`Tracker` moves: ``cables = matrix @ q + offset`` (flattened, m).

    Three cables per section: the tangled lengths (``matrix`` = I, ``offset`` = 0). More: three arc
    coordinates per section, mapped through the tangle.

    Attributes
    ----------
    matrix : ndarray, shape (D, Q)
    inverse : ndarray, shape (Q, D)
        Left inverse of ``matrix`` (exact on arcs).
    offset : ndarray, shape (D,)
    velocity, acceleration, jerk : ndarray, shape (Q,)
        Limits in these coordinates that keep every actuator's limits.
    tracking_velocity : ndarray, shape (Q,)
        The velocity limit a tracker moves within (a share of ``velocity``, :func:`brakeable_share`): from every
        state of such a motion the cubic brake keeps every limit.
    robot, limits : Robot, MotionLimits
        What they were built for.
    rows, bounds, what
        The boxes as ``rows @ q <= bounds`` for coordinates q, and what each row is.
    """

    matrix: np.ndarray
    inverse: np.ndarray
    offset: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    tracking_velocity: np.ndarray | None = None
    robot: Robot | None = None
    limits: MotionLimits | None = None
    rows: np.ndarray | None = None
    bounds: np.ndarray | None = None
    what: tuple[str, ...] = ()

    @classmethod
    def of(cls, robot, limits: MotionLimits | None = None) -> TrackingCoordinates:
        """The coordinates of ``robot`` (Robot or RobotModel) and their limits under ``limits`` (default the
        robot's; they may only tighten them). Build once per robot: trackers and targets share it."""
        robot = as_robot(robot)
        limits = checked_limits(robot, limits)
        coords = cls._of(robot, limits)
        rows, bounds, what = _box_rows(robot, coords)
        share = {}
        for limit in zip(coords.velocity, coords.acceleration, coords.jerk, strict=True):
            if limit not in share:
                share[limit] = brakeable_share(*limit)
        limits_of = zip(coords.velocity, coords.acceleration, coords.jerk, strict=True)
        tracking = np.array([x[0] * share[x] for x in limits_of])
        return dataclasses.replace(
            coords,
            tracking_velocity=tracking,
            robot=robot,
            limits=limits,
            rows=rows,
            bounds=bounds,
            what=tuple(what),
        )

    @classmethod
    def _of(cls, robot: Robot, limits: MotionLimits) -> TrackingCoordinates:
        amap = robot.actuators
        D = amap.matrix.shape[0]
        flat = limits.flat(robot)
        if amap.residual is None:
            return cls(np.eye(D), np.eye(D), np.zeros(D), *flat)
        arcs = np.zeros((D, 3 * robot.n_sections))
        for j, section in enumerate(robot.sections):
            rows = slice(j * robot.n_cables, (j + 1) * robot.n_cables)
            arcs[rows, 3 * j : 3 * j + 3] = np.stack(
                [np.ones_like(section.psi), np.cos(section.psi), np.sin(section.psi)], 1
            )
        matrix = amap.matrix @ arcs
        spread = np.abs(matrix) @ np.ones(matrix.shape[1])
        scaled = tuple(np.full(matrix.shape[1], float(np.min(lim / spread))) for lim in flat)
        return cls(matrix, np.linalg.pinv(matrix), np.array(amap.offset), *scaled)

    def cables(self, q: np.ndarray) -> np.ndarray:
        """Tangled lengths (D,) of coordinates (Q,)."""
        return self.matrix @ q + self.offset

    def rates(self, q_rate: np.ndarray) -> np.ndarray:
        """Cable rates (D,) of coordinate rates (Q,)."""
        return self.matrix @ q_rate


@dataclass(frozen=True, eq=False)
class TrackTarget:
    """Where a :class:`Tracker` goes: a shape, and the cable velocity it moves with (zero: come to rest there).

    Build it with :meth:`from_section_lengths`, which checks it once (the tracker trusts it every tick).

    Attributes
    ----------
    cable_lengths : ndarray, shape (n_sections * N,)
        Tangled lengths (m), inside every box: where the target is at the time of the setpoint the
        :meth:`Tracker.step` it is given produces.
    cable_velocity : ndarray, shape (n_sections * N,)
        m/s, within :data:`TARGET_SPEED_SHARE` of the velocity limits.
    speed_scale : float
        1.0, or the factor the requested velocity was scaled down by to fit the limits.
    position, velocity : ndarray, shape (Q,)
        The same in the tracker's coordinates (:class:`TrackingCoordinates`).
    """

    cable_lengths: np.ndarray
    cable_velocity: np.ndarray
    speed_scale: float
    position: np.ndarray
    velocity: np.ndarray
    coordinates: TrackingCoordinates = dataclasses.field(repr=False, default=None)

    def stopped(self) -> TrackTarget:
        """The same shape, at rest."""
        zero = np.zeros_like(self.velocity)
        return dataclasses.replace(self, velocity=zero, cable_velocity=np.zeros_like(self.cable_velocity))

    def advanced(self, seconds: float) -> TrackTarget:
        """The same target ``seconds`` later: moved on with its velocity (no check: a tracker never leaves a
        box whatever its target)."""
        return dataclasses.replace(
            self,
            position=self.position + self.velocity * seconds,
            cable_lengths=self.cable_lengths + self.cable_velocity * seconds,
        )

    @property
    def moving(self) -> bool:
        """Whether the target moves."""
        return bool(np.any(self.velocity))

    @classmethod
    def from_section_lengths(
        cls, coordinates: TrackingCoordinates, section_lengths, section_velocity=None
    ) -> TrackTarget:
        """A target shape (n_sections, N) of per-section lengths (m), moving with ``section_velocity`` (m/s).

        Raises
        ------
        InvalidInputError
            A shape outside a box or off its arcs, or a velocity that is not finite or not of the shape.
        """
        if not isinstance(coordinates, TrackingCoordinates):
            raise InvalidInputError(
                f"coordinates: expected planner.TrackingCoordinates (TrackingCoordinates.of(robot)), got "
                f"{type(coordinates).__name__}"
            )
        coords, robot = coordinates, coordinates.robot
        lengths = check_array(section_lengths, "target.section_lengths")
        if lengths.shape != (robot.n_sections, robot.n_cables):
            raise InvalidInputError(
                f"target.section_lengths: expected shape ({robot.n_sections}, {robot.n_cables}), got {lengths.shape}"
            )
        cables = check_shapes_inside(robot, lengths, "target").ravel()
        velocity = np.zeros(coords.matrix.shape[1])
        scale = 1.0
        if section_velocity is not None:
            rates = check_array(section_velocity, "target.section_velocity")
            if rates.shape != lengths.shape:
                raise InvalidInputError(f"target.section_velocity: expected shape {lengths.shape}, got {rates.shape}")
            velocity = coords.inverse @ robot.actuators.cable_rates(rates).ravel()
            peak = float(np.max(np.abs(velocity) / coords.tracking_velocity))
            if peak > TARGET_SPEED_SHARE:
                scale = TARGET_SPEED_SHARE / peak
                velocity = velocity * scale
        position = coords.inverse @ (cables - coords.offset)
        return cls(coords.cables(position), coords.rates(velocity), scale, position, velocity, coords)


def _box_rows(robot: Robot, coords: TrackingCoordinates) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The boxes as ``rows @ q <= bounds`` for coordinates q: every section length and (with travel limits) every
    tangled length, from above and from below, with what each row is."""
    amap = robot.actuators
    n = robot.n_cables
    names = [f"section {j + 1} cable {i + 1}" for j in range(robot.n_sections) for i in range(n)]
    maps = [  # (matrix, offset, low, high, what) of each linear function of the coordinates
        (
            amap.inverse @ coords.matrix,
            amap.inverse @ (coords.offset - amap.offset),
            np.repeat(robot.length_min, n),
            np.repeat(robot.length_max, n),
            "length limit of",
        )
    ]
    if robot.has_actuator_limits:
        maps.append(
            (
                coords.matrix,
                coords.offset,
                np.repeat(robot.actuator_min, n),
                np.repeat(robot.actuator_max, n),
                "actuator travel of",
            )
        )
    rows, bounds, what = [], [], []
    for matrix, offset, low, high, label in maps:
        rows += [matrix, -matrix]
        bounds += [high - offset + LENGTH_TOLERANCE, -(low - offset) + LENGTH_TOLERANCE]  # (the gate's slack)
        what += [f"{label} {x}" for x in names] * 2
    rows, bounds = np.concatenate(rows), np.concatenate(bounds)
    keep = np.isfinite(bounds)
    return rows[keep], bounds[keep], [w for w, k in zip(what, keep, strict=True) if k]
