"""Per-tick tracking: Ruckig's online interface, one control tick at a time, never out of a box.

A :class:`Tracker` holds the commanded state (tangled cable lengths, their velocity and acceleration)
and moves it one control tick towards a target each :meth:`Tracker.step`: the target (a shape, and the
cable velocity it moves with) may change every tick, and the motion is jerk-limited from whatever
state the tracker is in, so an operator's new command is answered on the next tick and the stream
never stops between commands.

How it stays inside the boxes
-----------------------------
Ruckig's community edition has no position limits, and tracking a moving target from a moving state
can overshoot it. Every tick therefore keeps one invariant: *from the commanded state, a brake exists
that stays inside the actuator travel box and the section-length box*. The brake is the common-time
cubic one (:func:`brake_duration`): every coordinate's velocity ``v(t) = v0 h00(t/T) + a0 T h10(t/T)``
with the cubic Hermite basis, all of them coming to rest at the same time T (the shortest on a grid that
keeps every velocity, acceleration and jerk limit, checked at their exact extremes). It is linear in the
state, so every box row ``r . q`` moves by ``(r . v0) A(t) + (r . a0) B(t)`` and its largest value has a
closed form: the check is exact, and a trunk sliding along a boundary (``r . v0 = r . a0 = 0``) stays on
it while it brakes. A tracking step whose new state breaks the invariant is replaced by the next state of
the brake last found to keep it (the rest of a cubic brake is the cubic brake of the rest), so by
induction no state ever leaves a box. Near a boundary the trunk therefore slows down and creeps onto a
target at the boundary.

With more than three cables per section the lengths must also stay on constant-curvature arcs (N - 3
linear conditions per section). There the tracker moves three arc coordinates per section instead
(``l_i = q_0 + q_1 cos psi_i + q_2 sin psi_i``), so every state is on its arcs by construction; the
limits Ruckig sees are scaled down so that any motion within them keeps every actuator's limits
(``|M| lim_q <= lim`` row by row, ``M`` the map to the tangled lengths), and the same bound holds. With
three cables the coordinates are the tangled lengths themselves and the limits are the actuators' own.
With arcs a cubic brake that the scaled-down limits refuse is also judged in the actuators' own limits
(the brake is linear, so mapped to the cables it is the cubic brake of their rates), and a start that moves
within those is taken over: a running trajectory at full cable speed can be braked from the next tick.
The coordinates and the targets are built in :mod:`planner.trajectory._coordinates`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import ruckig

from planner.errors import InvalidInputError, check_number
from planner.robot import Robot
from planner.trajectory._brake import brake_duration, brake_excess
from planner.trajectory._continuations import CubicBrake, LineMotion, RuckigBrake, reach_of_brakes
from planner.trajectory._coordinates import TrackingCoordinates, TrackTarget
from planner.trajectory._types import MotionState, check_shapes_inside

#: |v| (m/s) and |a| (m/s^2) below this count as rest.
REST = 1e-9
#: Relative excess of the peak speed over the velocity limit taken as rounding (a trajectory that accelerates
#: to its cruise speed peaks at the limit exactly, give or take a few ulps).
PEAK_TOLERANCE = 1e-12
#: How far (m) a state may be off the straight line to its target and still follow that line.
LINE_TOLERANCE = 1e-12


class TrackStatus(enum.StrEnum):
    """What the last :meth:`Tracker.step` did."""

    TRACKING = "tracking"  # moving towards the target
    ARRIVED = "arrived"  # in the target state (at rest at a shape, or moving with a moving target)
    LIMITED = "limited"  # following the target would leave a box before the trunk could stop: braking instead
    BRAKING = "braking"  # braking to rest, as asked
    AT_REST = "at_rest"  # braked to rest


@dataclass(frozen=True, eq=False)
class TrackStep:
    """One tick of a :class:`Tracker`.

    Attributes
    ----------
    cable_lengths, cable_velocity, cable_acceleration : ndarray, shape (n_sections, N)
        The new commanded state (m, m/s, m/s^2).
    status : TrackStatus
    limit : str or None
        With :attr:`TrackStatus.LIMITED`: the box that would have been left.
    """

    cable_lengths: np.ndarray
    cable_velocity: np.ndarray
    cable_acceleration: np.ndarray
    status: TrackStatus
    limit: str | None = None


class Tracker:
    """Moves a commanded state one control tick at a time towards a target that may change every tick.

    Parameters
    ----------
    coordinates : TrackingCoordinates
        Of the robot and its limits (:meth:`TrackingCoordinates.of`).
    start : MotionState
        The commanded state to start from (at rest, or the state of the last setpoint of a stream).
    rate_hz : float
        Control rate (Hz): one :meth:`step` per tick.

    Raises
    ------
    InvalidInputError
        A start outside a box, or one from which braking would leave a box (it cannot be followed safely).
    """

    def __init__(self, coordinates: TrackingCoordinates, start: MotionState, *, rate_hz: float):
        if not isinstance(coordinates, TrackingCoordinates):
            raise InvalidInputError(
                f"coordinates: expected planner.TrackingCoordinates (TrackingCoordinates.of(robot)), got "
                f"{type(coordinates).__name__}"
            )
        if not isinstance(start, MotionState):
            raise InvalidInputError(f"start: expected a planner.MotionState, got {type(start).__name__}")
        self.coordinates = coords = coordinates
        robot = coords.robot
        self.robot: Robot = robot
        self.limits = coords.limits
        self.rate_hz = check_number(rate_hz, "rate_hz", low=0.0, high=1e6, unit="Hz")
        self.dt = 1.0 / self.rate_hz
        Q = coords.matrix.shape[1]
        self._shape = (robot.n_sections, robot.n_cables)
        self._rows, self._bounds, self._what = coords.rows, coords.bounds, coords.what

        self._online = ruckig.Ruckig(Q, self.dt)
        self._inp = ruckig.InputParameter(Q)
        self._out = ruckig.OutputParameter(Q)
        self._inp.max_velocity = coords.tracking_velocity.tolist()
        self._inp.max_acceleration = coords.acceleration.tolist()
        self._inp.max_jerk = coords.jerk.tolist()
        # straight lines where Ruckig can (from rest to a shape at rest: a target on a boundary is reached
        # along it, not over it)
        self._inp.synchronization = ruckig.Synchronization.Phase
        self._vmax = coords.velocity
        self._vtrack = coords.tracking_velocity
        self._amax = coords.acceleration
        self._jmax = coords.jerk
        # with arcs the limits above are a conservative share of the actuators' own: a cubic brake is judged in
        # those too (it is linear, so the same brake mapped to the cables), and a state moving within them is
        # taken over (a running trajectory's, at full cable speed)
        self._arcs = coords.matrix.shape[0] != coords.matrix.shape[1]
        self._cable_limits = coords.limits.flat(robot) if self._arcs else None
        self._abs_rows = np.abs(self._rows)
        self._last_target: TrackTarget | None = None
        self._continues = False
        self._inp.target_position = self._inp.target_velocity = [0.0] * Q
        self._inp.target_acceleration = [0.0] * Q
        # straight lines onto a fixed target: one coordinate along the line, offline (the whole rest is checked)
        self._line = ruckig.Ruckig(1)
        self._line_inp = ruckig.InputParameter(1)
        self._line_inp.target_position = self._line_inp.target_velocity = self._line_inp.target_acceleration = [0.0]
        #: The continuation last found to keep every box, followed when a tick's own motion is not:
        #: (planner.trajectory._continuations), and how far into it (s) the trunk is.
        self._plan: CubicBrake | LineMotion | RuckigBrake | None = None
        self._elapsed = 0.0
        self._on_plan = False  # whether the last step was the plan's own next state
        self.reset(start)

    def reset(self, start: MotionState) -> None:
        """Start again from ``start`` (a tracker is reused: building one takes longer than a control tick).

        Raises
        ------
        InvalidInputError
            A start outside a box, or one from which braking would leave a box.
        """
        if not isinstance(start, MotionState):
            raise InvalidInputError(f"start: expected a planner.MotionState, got {type(start).__name__}")
        robot, coords, amap = self.robot, self.coordinates, self.robot.actuators
        lengths = np.array(start.section_lengths, dtype=float)
        cables = check_shapes_inside(robot, lengths, "start").ravel()
        v = amap.cable_rates(np.asarray(start.section_velocity, dtype=float)).ravel()
        a = amap.cable_rates(np.asarray(start.section_acceleration, dtype=float)).ravel()
        q, qv, qa = coords.inverse @ (cables - coords.offset), coords.inverse @ v, coords.inverse @ a
        if np.any(np.abs(qv) > self._vmax * (1 + 1e-9)) and not self._within_cable_speeds(qv):
            raise InvalidInputError("start: it moves faster than the tracker's velocity limits")
        why, plan = self._brake_violation(q, qv, qa)
        if why is not None:
            raise InvalidInputError(f"start: braking from it would leave a box ({why}); it cannot be followed")
        self._p, self._v, self._a = q, qv, qa
        self._plan, self._elapsed = plan, 0.0
        self._last_target = None
        self._continues = False
        self._on_plan = False
        self.status = TrackStatus.AT_REST if not self.moving else TrackStatus.TRACKING

    # ------------------------------------------------------------------ state

    @property
    def moving(self) -> bool:
        """Whether any cable moves or accelerates."""
        return bool(np.max(np.abs(self._v)) > REST or np.max(np.abs(self._a)) > REST)

    def cable_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lengths, velocity, acceleration) of the commanded cables, each (n_sections, N) (m, m/s, m/s^2)."""
        c = self.coordinates
        return c.cables(self._p).reshape(self._shape), *(c.rates(x).reshape(self._shape) for x in (self._v, self._a))

    def state(self) -> MotionState:
        """The commanded state in per-section coordinates."""
        amap = self.robot.actuators
        p, v, a = self.cable_state()
        return MotionState(amap.sections(p), amap.section_rates(v), amap.section_rates(a))

    def time_to_rest(self) -> float:
        """How long (s) braking from the commanded state takes (:meth:`step` with ``None`` from now on); 0 at
        rest."""
        if not self.moving:
            return 0.0
        plan, elapsed = self._braking_plan()
        return max(0.0, float(plan.duration) - elapsed)

    def rest_position(self) -> np.ndarray:
        """Where braking now would come to rest: tangled lengths (n_sections, N) (m)."""
        q = self._braking_plan()[0].end if self.moving else self._p
        return self.coordinates.cables(q).reshape(self._shape)

    # ------------------------------------------------------------------ one tick

    def step(self, target: TrackTarget | None) -> TrackStep:
        """Advance one tick towards ``target`` (``None``: brake to rest).

        Returns
        -------
        TrackStep
            The new commanded state, inside every box; also kept as the tracker's state.
        """
        if target is None:
            self._plan, self._elapsed = self._braking_plan()
            return self._follow_plan(TrackStatus.BRAKING)
        if not isinstance(target, TrackTarget):
            raise InvalidInputError(f"target: expected a planner.TrackTarget, got {type(target).__name__}")
        if target.coordinates is not self.coordinates:
            raise InvalidInputError("target: built with other tracking coordinates (another robot or other limits)")
        if not target.moving:
            line = self._line_to(target)
            if line is not None:
                return line
        # Ruckig in the frame that moves with the target (Ruckig targets a state, not a moving one): there the
        # target is at rest at 0 and the velocity limits are shifted by its velocity, so the trunk intercepts
        # it time-optimally instead of lagging behind (a target moving at constant velocity is met exactly).
        vt = target.velocity
        inp = self._inp
        if target is self._last_target and not target.moving and self._continues:
            self._out.pass_to_input(inp)  # the same fixed target: Ruckig goes on along its own trajectory, exactly
        else:
            before = target.position - vt * self.dt  # where the target is at the current state's time
            # (lists: pybind11 converts them ten times faster than arrays)
            inp.current_position = (self._p - before).tolist()
            inp.current_velocity = (self._v - vt).tolist()
            inp.current_acceleration = self._a.tolist()
            inp.max_velocity = (self._vtrack - vt).tolist()
            inp.min_velocity = (-self._vtrack - vt).tolist()
        self._last_target = target
        try:
            result = self._online.update(inp, self._out)
        except ruckig.RuckigError as exc:  # (a target built for other limits)
            return self._follow_plan(TrackStatus.LIMITED, f"no tracking motion (Ruckig: {str(exc).strip()})")
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return self._follow_plan(TrackStatus.LIMITED, f"no tracking motion (Ruckig: {result.name})")
        out = self._out
        p = target.position + np.asarray(out.new_position, dtype=float)
        v = vt + np.asarray(out.new_velocity, dtype=float)
        a = np.asarray(out.new_acceleration, dtype=float)
        why, plan = self._brake_violation(p, v, a)
        if why is not None:
            return self._follow_plan(TrackStatus.LIMITED, why)
        self._plan, self._elapsed = plan, 0.0
        self._continues = True
        status = TrackStatus.ARRIVED if result == ruckig.Result.Finished else TrackStatus.TRACKING
        return self._take(p, v, a, status)

    def _braking_plan(self) -> tuple[CubicBrake | LineMotion | RuckigBrake, float]:
        """What braking follows, and how far into it the trunk is: a brake from here when one is proved to keep
        every box, else the continuation in hand (which does)."""
        if isinstance(self._plan, (CubicBrake, RuckigBrake)) and self._on_plan:
            return self._plan, self._elapsed
        why, plan = self._brake_violation(self._p, self._v, self._a)
        return (self._plan, self._elapsed) if why is not None else (plan, 0.0)

    def _line_to(self, target: TrackTarget) -> TrackStep | None:
        """A tick along the straight line to a fixed target, when the state is on it (position, velocity and
        acceleration along one direction, as from rest): the whole rest of the motion is on the segment that
        the time-optimal motion along the line sweeps, so it is checked exactly at that segment's two ends.
        None when the state is off the line, or that motion is not inside every box."""
        if isinstance(self._plan, LineMotion) and self._plan.target is target and self._on_plan:
            return self._follow_plan(TrackStatus.TRACKING, arrived=True)  # (on its way: on along it, exactly)
        rel = self._p - target.position
        size = float(np.linalg.norm(rel))
        if size > LINE_TOLERANCE:
            direction = rel / size
        else:
            speed = float(np.linalg.norm(self._v))
            if speed <= REST:
                return None  # (at the target: Ruckig says it has arrived)
            direction = self._v / speed
        u, du, ddu = float(rel @ direction), float(self._v @ direction), float(self._a @ direction)
        off = max(
            float(np.abs(rel - u * direction).max()),
            float(np.abs(self._v - du * direction).max()) * self.dt,
            float(np.abs(self._a - ddu * direction).max()) * self.dt * self.dt,
        )
        if off > LINE_TOLERANCE:
            return None
        weight = np.abs(direction)
        moving = weight > 0.0
        inp = self._line_inp
        inp.max_velocity = [float(np.min(self._vtrack[moving] / weight[moving]))]
        inp.max_acceleration = [float(np.min(self._amax[moving] / weight[moving]))]
        inp.max_jerk = [float(np.min(self._jmax[moving] / weight[moving]))]
        inp.current_position, inp.current_velocity, inp.current_acceleration = [u], [du], [ddu]
        trajectory = ruckig.Trajectory(1)
        try:
            result = self._line.calculate(inp, trajectory)
        except ruckig.RuckigError:
            return None
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            return None
        extrema = trajectory.position_extrema[0]
        ends = np.array([extrema.min, extrema.max])
        values = (self._rows @ target.position)[:, None] + np.outer(self._rows @ direction, ends)
        if np.any(values.max(axis=1) > self._bounds):
            return None
        self._plan, self._elapsed = LineMotion(target.position, direction, trajectory, target), 0.0
        self._last_target, self._continues = None, False
        return self._follow_plan(TrackStatus.TRACKING, arrived=True)

    def _follow_plan(self, status: TrackStatus, why: str | None = None, arrived: bool = False) -> TrackStep:
        """One tick further along the continuation last found to keep every box (``arrived``: say ARRIVED when
        it ends at its target, at rest)."""
        self._elapsed += self.dt
        p, v, a = self._plan.state_at(self._elapsed)
        if arrived and self._elapsed >= self._plan.duration:
            status = TrackStatus.ARRIVED
        return self._take(p, v, a, status, why, on_plan=True)

    def _take(self, p, v, a, status: TrackStatus, why: str | None = None, on_plan: bool = False) -> TrackStep:
        self._on_plan = on_plan  # (whether this is the next state of the continuation in hand)
        if status not in (TrackStatus.TRACKING, TrackStatus.ARRIVED):
            self._continues = False  # braked: Ruckig's trajectory is not where the trunk is
        self._p, self._v, self._a = p, v, a
        if status == TrackStatus.BRAKING and not self.moving:
            status = TrackStatus.AT_REST
        self.status = status
        c = self.coordinates
        return TrackStep(
            c.cables(p).reshape(self._shape),
            c.rates(v).reshape(self._shape),
            c.rates(a).reshape(self._shape),
            status,
            why,
        )

    # ------------------------------------------------------------------ the invariant

    def _brake_violation(self, p, v, a) -> tuple[str | None, CubicBrake | RuckigBrake | None]:
        """Which box braking from (p, v, a) can leave (None when a brake is proved to stay inside every one), and
        that brake: every coordinate on its own when even the box of all the places that can reach is inside
        (cheap: states far from every boundary) or, nearer one, when its exact extremes are (one Ruckig solve),
        else the cubic brake, whose check is exact (:func:`planner.trajectory.brake_excess`); with arcs, that
        brake judged in the actuators' own limits when the scaled-down ones refuse it."""
        if np.max(np.abs(v)) <= REST and np.max(np.abs(a)) <= REST:
            duration = 0.0
        else:
            peak = np.abs(v) + a * a / (2.0 * self._jmax)  # (the speed an acceleration pushes it to)
            if np.all(peak <= self._vmax * (1.0 + PEAK_TOLERANCE)):
                reach = reach_of_brakes(v, a, self._amax, self._jmax)
                brake = RuckigBrake(p, v, a, self._amax, self._jmax)
                if np.all(self._rows @ p + self._abs_rows @ reach <= self._bounds):
                    return None, brake
                # near a boundary: the brake's own extremes, coordinate by coordinate (exact for a row of one
                # coordinate, a bound for a row of several)
                low, high = brake.excursion()
                if np.all(self._rows @ p + np.maximum(self._rows * low, self._rows * high).sum(axis=1) <= self._bounds):
                    return None, brake
            duration = brake_duration(v, a, self._vmax, self._amax, self._jmax)
        excess = (
            brake_excess(self._rows, p, v, a, duration) - self._bounds
            if np.isfinite(duration)
            else np.full(len(self._bounds), np.inf)
        )
        if excess.max() <= 0.0:
            return None, CubicBrake(p, v, a, duration)
        if self._arcs and duration > 0.0:  # (the same brake judged in the actuators' own limits)
            rates = self.coordinates.rates
            cable_duration = brake_duration(rates(v), rates(a), *self._cable_limits)
            if np.isfinite(cable_duration):
                cable_excess = brake_excess(self._rows, p, v, a, cable_duration) - self._bounds
                if cable_excess.max() <= 0.0:
                    return None, CubicBrake(p, v, a, cable_duration)
                if not np.isfinite(duration):  # (the box this brake would leave)
                    return self._what[int(np.argmax(cable_excess))], None
        if not np.isfinite(duration):
            return "no brake within the velocity, acceleration and jerk limits from here", None
        return self._what[int(np.argmax(excess))], None

    def _within_cable_speeds(self, qv: np.ndarray) -> bool:
        """With arcs: whether coordinate rates ``qv`` move every actuator within its own velocity limit."""
        return self._arcs and bool(np.all(np.abs(self.coordinates.rates(qv)) <= self._cable_limits[0] * (1 + 1e-9)))
