"""The motion API: from a start state through goals to one checked trajectory.

:class:`MotionPlanner` is what every user of the planner calls -- the zenoh
service for each request, offline generation from a goals file, the command
line and the demo -- so they share one policy:

1. the start is a :class:`planner.MotionState` (at rest, moving, or projected
   from measured cable lengths with :func:`start_from_measured`);
2. each goal is reach-planned from the previous solution (the first from the
   start), and planning stops at the first goal that is not solved;
3. one jerk-limited trajectory runs from the start through every solved goal
   (rest-to-rest, or passing through with ``pass_through``), holding each
   goal's dwell; with ``allow_partial`` it runs through the goals solved before
   the first failure, otherwise there is no trajectory unless every goal is
   solved.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.clearance import clearances, least_clearances, near_environment
from planner.deadlines import check_deadline, passed
from planner.environment import Environment
from planner.errors import InvalidInputError, check_array, check_bool, check_number
from planner.feasibility import limit_report
from planner.goals import Goal
from planner.reach import ReachPlanner, ReachResult, ReachStatus, TipGoal, check_environment
from planner.roadmap import clear_route
from planner.robot import Robot, as_robot
from planner.tangle import tangle, untangle
from planner.trajectory import (
    MotionLimits,
    MotionState,
    Trajectory,
    TrajectoryError,
    TrajectoryStatus,
    Waypoints,
    plan_trajectory,
)

log = logging.getLogger("planner.motion")

#: Most legs routed around obstacles in one trajectory before giving up.
MAX_ROUNDS = 4


@dataclass(frozen=True, eq=False)
class MotionPlan:
    """Outcome of :meth:`MotionPlanner.plan`.

    Attributes
    ----------
    status : ReachStatus
        ``"solved"``: every goal reached and the trajectory planned; otherwise the
        reach status of the first goal that was not solved (``"unreachable"`` or
        ``"failed"``), ``"failed"`` when the trajectory could not be generated, or
        ``"timeout"``: abandoned, the deadline passed before the plan was done
        (no trajectory, whatever ``allow_partial`` says).
    trajectory : Trajectory or None
        From the start through every solved goal (see the module docstring).
    reaches : tuple of ReachResult
        One per goal attempted, in order.
    reached : int
        Number of goals the trajectory covers (0 without one).
    message : str
        Human-readable summary naming any goal that was not reached.
    start : MotionState
        Where the plan starts.
    trajectory_status : TrajectoryStatus or None
        Why the trajectory failed, when it did.
    via : int
        Collision-free intermediate shapes inserted where a straight leg would have passed through an
        obstacle (they are rest points of the trajectory, not goals).
    clearance : float
        Least clearance (m) of any trajectory sample from the environment (``inf`` without one).
    """

    status: ReachStatus
    trajectory: Trajectory | None
    reaches: tuple[ReachResult, ...]
    reached: int
    message: str
    start: MotionState
    trajectory_status: TrajectoryStatus | None = None
    via: int = 0
    clearance: float = float("inf")


class MotionPlanner:
    """Plans motions for one robot; build once (it owns a :class:`planner.ReachPlanner`), plan often.

    Parameters
    ----------
    robot : Robot or RobotModel
    rate_hz : float
        Sample rate of the trajectories (Hz).
    limits : MotionLimits, optional
        Actuator limits (may only tighten the robot's).
    reach : ReachPlanner, optional
        The reach planner to use (default: a new one with ``reach_options``).
    **reach_options
        Options of the new reach planner (:class:`planner.ReachOptions`).
    """

    def __init__(
        self,
        robot,
        *,
        rate_hz: float = 500.0,
        limits: MotionLimits | None = None,
        reach: ReachPlanner | None = None,
        **reach_options,
    ):
        self.robot = as_robot(robot)
        self.rate_hz = check_number(rate_hz, "rate_hz", low=0.0, high=1e6, unit="Hz")
        if limits is not None and not isinstance(limits, MotionLimits):
            raise InvalidInputError(f"limits: expected a MotionLimits, got {type(limits).__name__}")
        self.limits = limits
        if reach is not None and reach_options:
            raise InvalidInputError("reach: give a ReachPlanner or reach options, not both")
        if reach is not None and reach.robot.name != self.robot.name:
            raise InvalidInputError(f"reach: the planner is for {reach.robot.name!r}, not {self.robot.name!r}")
        self.reach = reach if reach is not None else ReachPlanner(self.robot, **reach_options)

    def plan(
        self,
        start: MotionState | None,
        goals: Sequence[Goal | TipGoal],
        *,
        pass_through: bool = False,
        allow_partial: bool = False,
        reach_only: bool = False,
        on_goal: Callable[[int, ReachResult], None] | None = None,
        environment: Environment | None = None,
        deadline: float | None = None,
    ) -> MotionPlan:
        """Reach-plan every goal in turn, then one trajectory from ``start`` through all of them.

        Parameters
        ----------
        start : MotionState or None
            Where the motion starts; ``None``: at rest in the robot's straight
            mid-length pose.
        goals : sequence of Goal or TipGoal
            In order; a bare :class:`TipGoal` is a goal without dwell.
        pass_through : bool
            Pass intermediate goals without stopping (see :func:`planner.plan_trajectory`).
        allow_partial : bool
            When a goal is not solved, still plan through the goals before it.
        reach_only : bool
            Solve the goals but plan no trajectory (``trajectory`` is None): a plan-only
            request that will not be executed.
        on_goal : callable, optional
            Called as ``on_goal(index, reach_result)`` after every reach solve (progress).
        environment : Environment, optional
            What the trunk keeps clear of (default: the reach planner's). Every goal's shape and every
            trajectory sample are checked; a leg that would pass through an obstacle goes around it
            through collision-free shapes of a roadmap (:func:`planner.roadmap.clear_route`; rest to rest),
            or there is no trajectory.
        deadline : float, optional
            An instant on :func:`time.monotonic` (s) at which planning is abandoned (``"timeout"``, no
            trajectory): every reach solve and route search is given it, and no trajectory is planned
            after it. A plan-only request (``reach_only``) whose goals were all reached is solved.

        Returns
        -------
        MotionPlan

        Raises
        ------
        InvalidInputError
            Bad input (a start outside the limits, no goals, ...).
        """
        robot = self.robot
        start = MotionState.at_rest(robot.straight_lengths) if start is None else start
        if not isinstance(start, MotionState):
            raise InvalidInputError(f"start: expected a planner.MotionState or None, got {type(start).__name__}")
        goals = tuple(g if isinstance(g, Goal) else Goal(g) for g in goals)
        if not goals:
            raise InvalidInputError("goals: need at least one goal")
        pass_through = check_bool(pass_through, "pass_through")
        allow_partial = check_bool(allow_partial, "allow_partial")
        reach_only = check_bool(reach_only, "reach_only")
        deadline = check_deadline(deadline)
        env = self.reach.environment if environment is None else check_environment(environment)
        reaches: list[ReachResult] = []
        solved_lengths = []
        failure = None
        previous = {"start_lengths": np.array(start.section_lengths)}
        for i, goal in enumerate(goals):
            result = self.reach.solve(goal.target, **previous, environment=env, deadline=deadline)
            reaches.append(result)
            if on_goal is not None:
                on_goal(i, result)
            if result.status != ReachStatus.SOLVED:
                failure = (i, goal, result)
                break
            log.info("%s solved: tip error %.3g m", goal.label(i), result.position_error)
            solved_lengths.append(np.asarray(result.section_lengths))
            previous = {"start": np.asarray(result.config)}
        reached = len(solved_lengths)
        if failure is not None and failure[2].status == ReachStatus.TIMEOUT:
            i, goal, _ = failure
            message = (
                f"abandoned: the deadline passed while planning {goal.label(i)} (goals[{i}]); {reached} of "
                f"{len(goals)} goals reached"
            )
            return MotionPlan(ReachStatus.TIMEOUT, None, tuple(reaches), 0, message, start)
        if failure is not None:
            i, goal, result = failure
            status = result.status
            message = (
                f"{goal.label(i)} (goals[{i}], position {list(goal.target.position)} m) is {status}: "
                f"{result.message}; {reached} of {len(goals)} goals reached"
            )
            if not allow_partial or reached == 0:
                return MotionPlan(status, None, tuple(reaches), 0, message, start)
        else:
            status = ReachStatus.SOLVED
            message = f"all {len(goals)} goals reached" if len(goals) > 1 else reaches[0].message
        if reach_only:
            return MotionPlan(status, None, tuple(reaches), reached, message, start)
        shapes = [np.asarray(x) for x in solved_lengths]
        dwell = [g.dwell for g in goals[:reached]]
        env = near_environment(robot, env)
        via = rounds = 0
        while True:
            if passed(deadline):
                return _abandoned(reaches, len(goals), start, via, "planning the trajectory")
            try:
                traj = plan_trajectory(
                    robot,
                    Waypoints.from_section_lengths(robot, np.stack(shapes)),
                    start=start,
                    dwell=np.array(dwell),
                    rate_hz=self.rate_hz,
                    limits=self.limits,
                    pass_through=pass_through,
                )
            except TrajectoryError as exc:
                return MotionPlan(
                    ReachStatus.FAILED,
                    None,
                    tuple(reaches),
                    0,
                    f"no trajectory to the solution ({exc.status}): {exc}",
                    start,
                    exc.status,
                )
            hit, clearance = first_collision(robot, env, traj.config)
            if hit is None:
                if via:
                    message += f"; around the obstacles through {via} intermediate shape{'s' * (via > 1)}"
                return MotionPlan(status, traj, tuple(reaches), reached, message, start, via=via, clearance=clearance)
            k, label, depth = hit
            leg = int(np.searchsorted(traj.waypoint_times, traj.t[k], side="left"))
            where = f"at t = {traj.t[k]:.3f} s the trunk comes {depth * 1e3:.1f} mm inside {label}"
            if k == 0:
                where = f"at the start the trunk is {depth * 1e3:.1f} mm inside {label}"
            rounds += 1
            if k == 0 or rounds > MAX_ROUNDS:
                reason = "the start itself collides" if k == 0 else f"still colliding after {MAX_ROUNDS} routes"
                return MotionPlan(
                    ReachStatus.FAILED,
                    None,
                    tuple(reaches),
                    0,
                    f"no trajectory clear of the environment: {where}; {reason}",
                    start,
                    TrajectoryStatus.COLLISION,
                    via=via,
                )
            before = np.asarray(start.section_lengths) if leg == 0 else shapes[leg - 1]
            route = clear_route(robot, env, before, shapes[leg], deadline=deadline)
            if route.status == ReachStatus.TIMEOUT:
                return _abandoned(reaches, len(goals), start, via, f"searching for a route ({where})")
            if route.status != ReachStatus.SOLVED or not route.shapes:
                why = (
                    "no collision-free route found between the leg's ends"
                    if route.status != ReachStatus.SOLVED
                    else ("the leg's straight segment checks clear but its samples do not")
                )
                return MotionPlan(
                    ReachStatus.FAILED,
                    None,
                    tuple(reaches),
                    0,
                    f"no trajectory clear of the environment: {where}; {why}",
                    start,
                    TrajectoryStatus.COLLISION,
                    via=via,
                )
            log.info("%s; going around through %d collision-free shapes", where, len(route.shapes))
            shapes[leg:leg] = route.shapes
            dwell[leg:leg] = [0.0] * len(route.shapes)
            via += len(route.shapes)
            pass_through = False  # a route's legs are straight in length space only from rest to rest


def _abandoned(reaches, goals: int, start: MotionState, via: int, doing: str) -> MotionPlan:
    """The plan abandoned at its deadline while ``doing`` something after its goals were reach-planned."""
    solved = sum(r.status == ReachStatus.SOLVED for r in reaches)
    message = f"abandoned: the deadline passed {doing}; {solved} of {goals} goals reached, no trajectory"
    return MotionPlan(ReachStatus.TIMEOUT, None, tuple(reaches), 0, message, start, via=via)


def first_collision(robot, environment: Environment, configs) -> tuple[tuple[int, str, float] | None, float]:
    """Where a motion first enters the environment: the check of every planned motion (goal requests' trajectories,
    teleop's targets and the way to them).

    Parameters
    ----------
    robot : Robot
    environment : Environment
    configs : ndarray, shape (K, n_sections, 3)
        The motion's shapes, in order.

    Returns
    -------
    hit : tuple or None
        ``(index, obstacle label, depth m)`` of the deepest shape of the first stretch of shapes inside the
        environment ("the mount plane" for the mount); None when the motion stays clear.
    clearance : float
        The least clearance over the motion (m; inf without obstacles or mount).
    """
    if environment.mount is None and not environment.obstacles:
        return None, float("inf")
    configs = np.asarray(configs, dtype=float)
    least = least_clearances(robot, environment, configs)
    bad = np.flatnonzero(least < 0.0)
    if not bad.size:
        return None, float(least.min())
    # the deepest sample of the first colliding stretch (pushing out where it enters only moves the entry)
    first = int(bad[0])
    stretch = first + int(np.argmax(least[first:] >= 0.0)) if np.any(least[first:] >= 0.0) else len(least)
    k = first + int(np.argmin(least[first:stretch]))
    values = clearances(robot, environment, configs[k])
    label = min(values, key=lambda key: float(values[key]))
    name = "the mount plane" if label == "mount" else label
    return (k, name, float(-values[label])), float(least.min())


def plan_motion(robot, start: MotionState | None, goals: Sequence[Goal | TipGoal], **options) -> MotionPlan:
    """One-shot convenience: ``MotionPlanner(robot, ...).plan(start, goals, ...)``.

    ``options`` are split between the planner (``rate_hz``, ``limits``, reach
    options) and :meth:`MotionPlanner.plan` (``pass_through``, ``allow_partial``,
    ``reach_only``, ``on_goal``, ``deadline``). The reach NLP is not compiled to C unless ``jit=True`` is given
    (compilation pays off only over many solves).
    """
    plan_keys = ("pass_through", "allow_partial", "reach_only", "on_goal", "deadline")
    plan_options = {k: options.pop(k) for k in plan_keys if k in options}
    options.setdefault("jit", False)
    return MotionPlanner(robot, **options).plan(start, goals, **plan_options)


def start_from_measured(robot, cable_lengths, *, tolerance: float | None = None) -> MotionState:
    """A rest state from measured tangled cable lengths, projected into the limits.

    Untangles the measurement, clips every section length into its box and, with
    more than three cables, projects each section onto the nearest arc. Measured
    noise of a controller holding a limit is thereby absorbed; a measurement that
    is still outside a limit after that (an actuator beyond its travel) is refused.

    Parameters
    ----------
    robot : Robot or RobotModel
    cable_lengths : array_like, shape (n_sections, N)
        Measured tangled lengths (m).
    tolerance : float, optional
        Farthest (m) the projection may move any tangled cable length: a state farther outside the
        limits is refused, so that a motion started from the projection starts within ``tolerance``
        of where the robot is. ``None``: any distance.

    Returns
    -------
    MotionState
        At rest at the projected lengths.

    Raises
    ------
    InvalidInputError
        If the lengths do not untangle, the projected shape breaks a limit, or the projection moved
        a cable farther than ``tolerance``.
    """
    robot = as_robot(robot)
    measured = check_array(cable_lengths, "cable_lengths", last_dims=(robot.n_sections, robot.n_cables))
    lengths = untangle(robot, measured)
    lengths = np.clip(lengths, robot.length_min[:, None], robot.length_max[:, None])
    lengths = robot.actuators.project(lengths)
    cables = tangle(robot, lengths)
    report = limit_report(robot, lengths, cables)
    if not report.ok:
        raise InvalidInputError(
            f"measured state: outside the limits after projection: {'; '.join(report.messages(robot))}"
        )
    if tolerance is not None:
        moved = np.abs(cables - measured)
        j, i = np.unravel_index(int(np.argmax(moved)), moved.shape)
        if moved[j, i] > check_number(tolerance, "tolerance", low=0.0, strict=False, unit="m"):
            raise InvalidInputError(
                f"measured state: {moved[j, i] * 1e3:.2f} mm outside the limits (cable {i + 1} of section {j + 1}); "
                f"at most {tolerance * 1e3:g} mm is absorbed: bring the robot inside its limits"
            )
    return MotionState.at_rest(lengths)


def choose_start(robot: Robot, commanded: MotionState, measured_cables=None) -> tuple[MotionState, str]:
    """Where the next plan starts when the robot is not executing: the measured state, else the commanded one.

    Parameters
    ----------
    robot : Robot
    commanded : MotionState
        The last commanded state (at rest when idle).
    measured_cables : ndarray, shape (n_sections, N), optional
        The controller's latest measured cable lengths, if fresh enough to use.

    Returns
    -------
    start : MotionState
    source : {"measured", "commanded"}
    """
    if measured_cables is not None:
        try:
            return start_from_measured(robot, measured_cables), "measured"
        except InvalidInputError as exc:
            log.warning("measured state not usable (%s); starting from the commanded state", exc)
    return commanded, "commanded"
