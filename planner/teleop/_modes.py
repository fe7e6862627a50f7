"""Operator modes (paper Sec. IV): a joystick deflection to the shape of one section.

Three modes drive one section, as the paper drives its trunks; a fourth moves the tip:

``position``
    The deflection ``(x, y)`` in the unit disc is ``r (cos phi, sin phi)``; ``kappa = c r`` with
    ``c = kappa_max_at(phi)`` (eq. 11, ``scale = "per_direction"``: full deflection is the most the
    section bends that way) or the section's ``kappa_max`` (eq. 3, ``"uniform"``: the same curvature
    for the same deflection in every direction, capped at eq. 11). A given ``s`` is clamped to the
    range of eq. (14) at that curvature; otherwise ``s`` stays as near the current one as that range
    allows.
``velocity``
    ``x`` is the rate of ``kappa`` (full deflection: :data:`KAPPA_RATE` times ``c`` per second) and ``y``
    the rate of ``phi`` (:data:`PHI_RATE` rad/s), integrated over the time between commands; ``kappa``
    is clamped to ``[0, kappa_max_at(phi)]``.
``grasp``
    ``phi`` snaps to the nearest direction where the section bends most (the paper's 30, 150 and 270 deg
    for its intrinsic section), ``kappa = r kappa_max_at(phi)`` and ``s`` is eq. (10)'s, for the
    tightest wrap.

``tip``
    ``(x, y, z)`` in the unit ball is the tip's velocity in the base frame (full deflection: :data:`TIP_SPEED`
    m/s), integrated over the time between commands from the tip of the current shape; every command is
    one warm reach solve (:meth:`planner.ReachPlanner.track`) from the current shape, so the whole trunk
    follows with the least actuator motion. Where the goal is out of reach the trunk takes the closest
    shape within the limits, and the next command starts from its tip (the goal does not run away).

Near ``kappa = 0`` the direction is ill-defined. The paper's trunk took step-like length changes there
because ``s`` followed eq. (10), which jumps between directions; here ``s`` follows eq. (10) only in grasp
mode and otherwise changes only as much as eq. (14) forces, which near the centre is nothing (the range is
the whole length box at ``kappa = 0``), and a centred joystick keeps the previous direction.

Every shape returned keeps every limit of the whole robot (the actuator travel of a tendon section depends
on the sections before it): where the section's own limits allow a curvature the robot's do not, the
curvature is reduced until they hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_number
from planner.feasibility import config_violations
from planner.kinematics import check_config, tip_position
from planner.limits import kappa_max_at, limits_summary, s_at_kappa_max, s_range
from planner.reach import TipGoal
from planner.robot import Robot, as_robot

MODES = ("position", "velocity", "grasp", "tip")
#: The modes that drive one section (``tip`` moves the tip with the whole trunk).
SECTION_MODES = ("position", "velocity", "grasp")
#: Tip mode: full deflection moves the tip this fast (m/s) ...
TIP_SPEED = 0.1
#: ... to within this of the goal each command (m): tighter than a reach goal's default 0.1 mm, so that slow
#: motion is not answered "already there" until the goal has moved 0.1 mm away.
TIP_TOLERANCE = 1e-5
SCALES = ("per_direction", "uniform")
#: Velocity mode: full deflection changes kappa by this fraction of its scale per second ...
KAPPA_RATE = 1.0
#: ... and phi by this many radians per second.
PHI_RATE = math.pi / 2
#: Longest time step (s) a velocity command integrates over (a late command does not jump).
MAX_STEP = 0.1
#: A deflection at most this far outside the unit disc (ball, tip mode) is taken as on its edge (clipped onto it):
#: rounding in a joystick driver or a JSON encoder; farther outside is refused.
DEFLECTION_SLACK = 1e-6
#: Curvatures are kept this fraction inside eq. (11) and lengths 1 nm inside eq. (14): a shape at a limit in
#: exact arithmetic may round outside it.
INSET = 1e-9
#: A curvature reduced by less than this share (rounding at the limit) is not reported as limited.
LIMITED_SHARE = 1e-6
# Bisection steps when the robot's limits cap a section's curvature.
_BISECTIONS = 30


@dataclass(frozen=True)
class TeleopCommand:
    """One operator command for one section.

    Attributes
    ----------
    mode : str
        ``"position"``, ``"velocity"``, ``"grasp"`` or ``"tip"``.
    section : int or None
        0-based section index (the zenoh message and the command line count from 1); ``None`` in tip mode
        (and only there).
    x, y : float
        Joystick deflection, in the unit disc; in tip mode with ``z``, in the unit ball. One at most
        :data:`DEFLECTION_SLACK` outside is clipped onto the edge (scaled to length 1); farther is refused.
    s : float or None
        Trunk length wanted (m; position mode only), clamped to eq. (14); None: keep the current one.
    scale : str
        ``"per_direction"`` (eq. 11) or ``"uniform"`` (eq. 3) for what full deflection means.
    z : float or None
        Tip mode only (and required there): the vertical deflection.
    """

    mode: str
    section: int | None
    x: float
    y: float
    s: float | None = None
    scale: str = "per_direction"
    z: float | None = None

    def __post_init__(self):
        if self.mode not in MODES:
            raise InvalidInputError(f"mode: must be one of {', '.join(MODES)}, got {self.mode!r}")
        tip = self.mode == "tip"
        if tip and self.section is not None:
            raise InvalidInputError("section: tip mode moves the tip with the whole trunk; give no section")
        if not tip and (
            isinstance(self.section, bool) or not isinstance(self.section, (int, np.integer)) or self.section < 0
        ):
            raise InvalidInputError(f"section: expected a section index >= 0, got {self.section!r}")
        if tip and self.z is None:
            raise InvalidInputError("z: tip mode needs the vertical deflection z as well as x and y")
        if not tip and self.z is not None:
            raise InvalidInputError(f"z: only tip mode takes a vertical deflection, not {self.mode} mode")
        x, y = check_number(self.x, "x"), check_number(self.y, "y")
        z = 0.0 if self.z is None else check_number(self.z, "z")
        size = math.hypot(x, y, z)
        if size > 1.0 + DEFLECTION_SLACK:
            where, values = ("ball", f"({x!r}, {y!r}, {z!r})") if tip else ("disc", f"({x!r}, {y!r})")
            raise InvalidInputError(
                f"deflection: must lie in the unit {where} (|deflection| <= 1; up to {DEFLECTION_SLACK:g} beyond "
                f"is clipped onto it), got {values} with |deflection| = {size!r}"
            )
        if size > 1.0:  # onto the edge
            x, y, z = x / size, y / size, z / size
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "y", y)
        if tip:
            object.__setattr__(self, "z", z)
        if self.s is not None:
            if self.mode != "position":
                raise InvalidInputError(f"s: only position mode takes a trunk length, not {self.mode} mode")
            object.__setattr__(self, "s", check_number(self.s, "s", low=0.0, high=100.0, unit="m"))
        if self.scale not in SCALES:
            raise InvalidInputError(f"scale: must be one of {', '.join(SCALES)}, got {self.scale!r}")

    @property
    def deflected(self) -> bool:
        """The stick is off centre (a rate command that moves)."""
        return bool(self.x or self.y or self.z)

    def same_axes(self, other: TeleopCommand) -> bool:
        """``other`` drives the same thing: the same mode and section (a rate command held before it goes on
        into it)."""
        return self.mode == other.mode and self.section == other.section


class Teleop:
    """The operator modes of one robot: build once (the grasp directions of every section are found
    here, a few ms), map commands to shapes with :meth:`shape`.

    Parameters
    ----------
    robot : Robot or RobotModel
    reach : ReachPlanner, optional
        The reach planner tip mode solves with (of the same robot); without one, tip commands are refused.
    """

    def __init__(self, robot, reach=None):
        self.robot: Robot = as_robot(robot)
        if reach is not None and reach.robot.model != self.robot.model:
            raise InvalidInputError("reach: a reach planner of another robot")
        self.reach = reach
        self.grasp_directions = tuple(
            np.array(limits_summary(section)["phi_kappa_max"], dtype=float) for section in self.robot.sections
        )

    def shape(self, command: TeleopCommand, current, dt: float = 0.0) -> tuple[np.ndarray, bool]:
        """The robot's shape after ``command``: ``current`` (n_sections, 3) with the commanded section changed.

        Parameters
        ----------
        command : TeleopCommand
        current : array_like, shape (n_sections, 3)
            The shape commanded so far (its section is where a velocity command integrates from and the
            trunk length a position command keeps).
        dt : float
            Seconds since the previous command (velocity mode; capped at :data:`MAX_STEP`).

        Returns
        -------
        config : ndarray, shape (n_sections, 3)
            Inside every limit of the robot.
        limited : bool
            True when the robot's limits (beyond the section's own eq. 11 / 14) reduced the curvature; in tip
            mode, when the tip could not reach its goal.
        """
        robot = self.robot
        if not isinstance(command, TeleopCommand):
            raise InvalidInputError(f"command: expected a planner.TeleopCommand, got {type(command).__name__}")
        tip = command.mode == "tip"
        if tip and self.reach is None:
            raise InvalidInputError("mode: tip mode needs a reach planner (Teleop(robot, reach=ReachPlanner(...)))")
        if not tip and command.section >= robot.n_sections:
            raise InvalidInputError(
                f"section: {robot.name} has sections 0..{robot.n_sections - 1} (1..{robot.n_sections} on the wire), "
                f"got {command.section}"
            )
        current = check_config(current, robot.n_sections, "current")
        if current.ndim != 2:
            raise InvalidInputError(f"current: expected shape ({robot.n_sections}, 3), got {current.shape}")
        dt = min(check_number(dt, "dt", low=0.0, strict=False, unit="s"), MAX_STEP)
        if tip:
            return self._tip(command, current, dt)
        j = command.section
        section = robot.sections[j]
        s0, k0, phi0 = (float(v) for v in current[j])
        r = math.hypot(command.x, command.y)
        if command.mode == "velocity":
            phi = phi0 + command.y * PHI_RATE * dt
            ceiling = float(kappa_max_at(section, phi))
            scale = ceiling if command.scale == "per_direction" else float(robot.kappa_max[j])
            kappa = float(np.clip(k0 + command.x * KAPPA_RATE * scale * dt, 0.0, ceiling))
            wanted_s = None
        elif r == 0.0:
            phi, kappa, wanted_s = phi0, 0.0, command.s  # a centred stick keeps the direction
        elif command.mode == "position":
            phi = math.atan2(command.y, command.x)
            ceiling = float(kappa_max_at(section, phi))
            scale = ceiling if command.scale == "per_direction" else float(robot.kappa_max[j])
            kappa, wanted_s = min(scale * r, ceiling), command.s
        else:  # grasp
            phi = self.grasp_direction(j, math.atan2(command.y, command.x))
            kappa = r * float(kappa_max_at(section, phi))
            wanted_s = float(s_at_kappa_max(section, phi))
        if command.mode == "grasp" and r == 0.0:
            phi = self.grasp_direction(j, phi0)
        phi = math.remainder(phi, 2.0 * math.pi)
        target = wanted_s if wanted_s is not None else s0
        return self._feasible(current, j, target, kappa * (1.0 - INSET), phi)

    def _tip(self, command: TeleopCommand, current: np.ndarray, dt: float) -> tuple[np.ndarray, bool]:
        """Tip mode: the tip of ``current`` (checked) moved by the commanded velocity times ``dt``, reached warm."""
        tip = tip_position(self.robot, current)
        velocity = TIP_SPEED * np.array([command.x, command.y, command.z])
        result = self.reach.track(TipGoal(tip + velocity * dt, position_tolerance=TIP_TOLERANCE), current)
        return np.array(result.config, dtype=float), not result.success

    def grasp_direction(self, index: int, phi: float) -> float:
        """The direction nearest ``phi`` (rad) in which section ``index`` bends most (eq. 3)."""
        options = self.grasp_directions[index]
        gap = np.abs(np.remainder(options - phi + math.pi, 2.0 * math.pi) - math.pi)
        return float(options[int(np.argmin(gap))])

    def _feasible(self, current, j, target_s, kappa, phi) -> tuple[np.ndarray, bool]:
        """Section ``j`` at (nearest s to target_s in eq. 14's range, kappa, phi), the curvature reduced by
        bisection where the whole robot's limits do not allow it."""
        section = self.robot.sections[j]

        def at(k):
            lo, hi = (float(v) for v in s_range(section, k, phi))
            if hi - lo > 2 * INSET:
                lo, hi = lo + INSET, hi - INSET
            out = np.array(current, dtype=float)
            out[j] = [min(max(target_s, lo), hi), k, phi]
            return out

        def breaks(shape) -> bool:  # strictly: the shape is a setpoint, not a solver's answer
            return bool(config_violations(self.robot, shape, tolerance=0.0))

        candidate = at(kappa)
        if not breaks(candidate):
            return candidate, False
        lo, hi = 0.0, kappa
        best = at(0.0)
        if breaks(best):  # even straight it cannot: hold the current shape
            return np.array(current, dtype=float), True
        for _ in range(_BISECTIONS):
            mid = 0.5 * (lo + hi)
            shape = at(mid)
            if breaks(shape):
                hi = mid
            else:
                lo, best = mid, shape
        return best, lo < kappa * (1.0 - LIMITED_SHARE)  # (a hair less, lost to rounding, is not a limit)
