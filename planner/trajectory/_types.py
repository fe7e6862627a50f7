"""Typed inputs and results of trajectory planning: waypoints, motion states, trajectories."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidInputError, check_array, check_shape, readonly_array
from planner.feasibility import limit_report
from planner.kinematics import check_config, section_lengths_from_configs
from planner.robot import ActuatorMap, Robot, as_robot
from planner.tangle import check_positive_lengths, tangle
from planner.trajectory._limits import MotionLimits
from planner.trajectory._profile import PiecewiseCubic


def check_shapes_inside(robot: Robot, lengths: np.ndarray, name: str) -> np.ndarray:
    """Tangled lengths of shapes (..., n, N) (m), after refusing any outside the limits (naming the first)."""
    batch = lengths.reshape(-1, robot.n_sections, robot.n_cables)
    cables = tangle(robot, check_positive_lengths(robot, batch, name))
    report = limit_report(robot, batch, cables)
    if not report.ok.all():
        i = int(np.argmin(report.ok))
        where = f"{name}[{i}]" if lengths.ndim == 3 else name
        one = limit_report(robot, batch[i], cables[i])
        raise InvalidInputError(f"{where}: outside the model's limits: {'; '.join(one.messages(robot))}")
    return cables.reshape(lengths.shape)


@dataclass(frozen=True, eq=False)
class Waypoints:
    """Shapes a trajectory runs through, checked inside every limit; build with a ``from_*`` method.

    The two constructors say what the numbers are, so nothing is read from the
    shape of an array (for three cables per section a configuration and a set
    of section lengths have the same shape).

    Attributes
    ----------
    section_lengths : ndarray, shape (W, n_sections, N)
        Per-section lengths (m), read-only.
    cable_lengths : ndarray, shape (W, n_sections, N)
        Their tangled lengths (m).
    robot_name : str
        The robot they were checked for.
    """

    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    robot_name: str

    @classmethod
    def from_configs(cls, robot, configs) -> Waypoints:
        """Waypoints from configurations, shape (W, n_sections, 3) or one (n_sections, 3), (s [m], kappa [1/m],
        phi [rad]); a phi of more than a full turn is refused (almost always degrees: ``np.radians``)."""
        robot = as_robot(robot)
        configs = check_config(configs, robot.n_sections, "waypoints")
        return cls._checked(robot, section_lengths_from_configs(robot, configs))

    @classmethod
    def from_section_lengths(cls, robot, section_lengths) -> Waypoints:
        """Waypoints from per-section (untangled) lengths, shape (W, n_sections, N) or one (n_sections, N), m."""
        robot = as_robot(robot)
        lengths = check_array(section_lengths, "waypoints", last_dims=(robot.n_sections, robot.n_cables))
        return cls._checked(robot, lengths)

    @classmethod
    def _checked(cls, robot: Robot, lengths: np.ndarray) -> Waypoints:
        if lengths.ndim == 2:
            lengths = lengths[None]
        if lengths.ndim != 3 or lengths.shape[0] < 1:
            raise InvalidInputError(
                f"waypoints: expected shape (W, {robot.n_sections}, {robot.n_cables}) with W >= 1, got {lengths.shape}"
            )
        cables = check_shapes_inside(robot, lengths, "waypoints")
        return cls(readonly_array(lengths), readonly_array(cables), robot.name)

    def __len__(self) -> int:
        return int(self.section_lengths.shape[0])


@dataclass(frozen=True, eq=False)
class MotionState:
    """A commanded state: per-section lengths and their rates (the start of a trajectory).

    Attributes
    ----------
    section_lengths : ndarray, shape (n_sections, N)
        m.
    section_velocity, section_acceleration : ndarray, shape (n_sections, N)
        m/s, m/s^2.
    """

    section_lengths: np.ndarray
    section_velocity: np.ndarray
    section_acceleration: np.ndarray

    def __post_init__(self):
        lengths = check_array(self.section_lengths, "start.section_lengths")
        if lengths.ndim != 2:
            raise InvalidInputError(f"start.section_lengths: expected shape (n_sections, N), got {lengths.shape}")
        for name in ("section_lengths", "section_velocity", "section_acceleration"):
            object.__setattr__(
                self, name, readonly_array(check_shape(getattr(self, name), f"start.{name}", lengths.shape))
            )

    @classmethod
    def at_rest(cls, section_lengths) -> MotionState:
        """At rest at per-section lengths (n_sections, N) (m)."""
        lengths = check_array(section_lengths, "start.section_lengths")
        return cls(lengths, np.zeros_like(lengths), np.zeros_like(lengths))

    @classmethod
    def at_rest_config(cls, robot, config) -> MotionState:
        """At rest at a configuration (n_sections, 3) of (s [m], kappa [1/m], phi [rad])."""
        robot = as_robot(robot)
        config = check_config(config, robot.n_sections, "start")
        if config.ndim != 2:
            raise InvalidInputError(f"start: expected shape ({robot.n_sections}, 3), got {config.shape}")
        return cls.at_rest(section_lengths_from_configs(robot, config))

    @property
    def moving(self) -> bool:
        """True when any rate is non-zero."""
        return bool(np.any(self.section_velocity) or np.any(self.section_acceleration))


@dataclass(frozen=True, eq=False)
class TrajectoryState(MotionState):
    """The exact commanded state of a trajectory at one time.

    Attributes
    ----------
    t : float
        Time (s) from the start of the trajectory.
    cable_lengths, cable_velocity, cable_acceleration : ndarray, shape (n_sections, N)
        The same state in actuator (tangled) coordinates.
    """

    t: float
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
    waypoint_dwell : ndarray, shape (W,)
        How long the trajectory holds still at each waypoint (s).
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
    waypoint_dwell: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rest_at: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    model_name: str = ""
    profile: PiecewiseCubic | None = field(default=None, repr=False)
    actuators: ActuatorMap | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        return (
            f"Trajectory({self.model_name!r}: {self.duration:.3f} s, {self.n_samples} samples at {self.rate_hz:g} Hz, "
            f"{len(self.waypoint_times)} waypoint{'' if len(self.waypoint_times) == 1 else 's'}, "
            f"retime factor {self.retime_factor:g})"
        )

    @property
    def n_samples(self) -> int:
        """Number of samples K."""
        return int(self.t.size)

    def waypoint_index(self, t) -> np.ndarray:
        """0-based index of the waypoint each time ``t`` (s) moves towards or holds at, shape of ``t``.

        A time belongs to waypoint w from the departure from waypoint w - 1 (its arrival plus its
        dwell) to the departure from w; times after the end belong to the last waypoint.
        """
        departure = np.asarray(self.waypoint_times) + np.asarray(self.waypoint_dwell)
        if departure.size == 0:
            return np.zeros(np.shape(t), dtype=int)
        index = np.searchsorted(departure, np.asarray(t, dtype=float), side="left")
        return np.minimum(index, departure.size - 1)

    @property
    def final_state(self) -> TrajectoryState:
        """The state at the end (at rest)."""
        return self.state_at(self.duration)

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
                section_lengths=self.section_lengths[k],
                section_velocity=self.section_velocity[k],
                section_acceleration=self.section_acceleration[k],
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

    def state_at_sample(self, index: int) -> TrajectoryState:
        """The commanded state of sample ``index`` (what was published with it)."""
        return TrajectoryState(
            t=float(self.t[index]),
            section_lengths=self.section_lengths[index],
            section_velocity=self.section_velocity[index],
            section_acceleration=self.section_acceleration[index],
            cable_lengths=self.cable_lengths[index],
            cable_velocity=self.cable_velocity[index],
            cable_acceleration=self.cable_acceleration[index],
        )
