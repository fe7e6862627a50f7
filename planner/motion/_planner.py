"""The motion planner: a start state and goals to one checked trajectory (see :mod:`planner.motion`)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planner.clearance import clearances, least_clearances, near_environment
from planner.deadlines import check_deadline, passed
from planner.environment import Environment
from planner.errors import InvalidInputError, check_bool, check_number
from planner.goals import Goal
from planner.grasp import GraspGoal, GraspPlanner, GraspResult
from planner.motion._types import MotionPlan
from planner.reach import ReachPlanner, ReachResult, ReachStatus, TipGoal, check_environment
from planner.roadmap import clear_route
from planner.robot import as_robot
from planner.trajectory import (
    MotionLimits,
    MotionState,
    TrajectoryError,
    TrajectoryStatus,
    Waypoints,
    plan_trajectory,
)

log = logging.getLogger("planner.motion")

#: Most legs routed around obstacles in one trajectory before giving up.
MAX_ROUNDS = 4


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
        self._grasp: GraspPlanner | None = None
        self._grasp_lock = threading.Lock()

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
        start = self._check_start(start)
        goals = tuple(g if isinstance(g, Goal) else Goal(g) for g in goals)
        if not goals:
            raise InvalidInputError("goals: need at least one goal")
        pass_through = check_bool(pass_through, "pass_through")
        allow_partial = check_bool(allow_partial, "allow_partial")
        reach_only = check_bool(reach_only, "reach_only")
        deadline = check_deadline(deadline)
        env = self.reach.environment if environment is None else check_environment(environment)
        reaches, failure = self._reach_goals(start, goals, env, deadline, on_goal)
        reached = len(reaches) if failure is None else failure  # the goals before the first failure
        status, message, ended = _verdict(reaches, goals, failure, reached, allow_partial, start)
        if ended is not None:
            return ended
        if reach_only:
            return MotionPlan(status, None, tuple(reaches), reached, message, start)
        legs = _Legs(
            shapes=[np.asarray(r.section_lengths) for r in reaches[:reached]],
            dwell=[g.dwell for g in goals[:reached]],
            pass_through=pass_through,
            goals=len(goals),
        )
        return self._trajectory(start, legs, near_environment(self.robot, env), deadline, reaches, (status, message))

    def plan_to(
        self,
        start: MotionState | None,
        goal: Goal | TipGoal | GraspGoal,
        *,
        execute: bool = True,
        environment: Environment | None = None,
        deadline: float | None = None,
    ) -> MotionPlan | GraspResult:
        """The one call from a start state and one goal to a checked motion: what the service plans for every
        goal and grasp request.

        A :class:`Goal` or :class:`TipGoal` is reach-planned and, with ``execute``, joined to the start by a
        trajectory checked against the environment (:meth:`plan`); a :class:`planner.GraspGoal` is wrapped
        by :attr:`grasp` (:meth:`planner.GraspPlanner.solve`, the approach included). Either answer's
        ``executable`` is the trajectory a controller may be given (None unless solved), and
        ``why_not_executed()`` says why not.

        Parameters
        ----------
        start : MotionState or None
            Where the motion starts (:func:`choose_start`); ``None``: at rest, straight, mid-length.
        goal : Goal, TipGoal or GraspGoal
        execute : bool
            Whether a trajectory is wanted (a reach without one is a plan-only answer).
        environment : Environment, optional
        deadline : float, optional
            An instant on :func:`time.monotonic` (s) at which planning is abandoned ("timeout").

        Returns
        -------
        MotionPlan or GraspResult
            The one :meth:`plan` or :meth:`planner.GraspPlanner.solve` gives, by the goal's type.
        """
        execute = check_bool(execute, "execute")
        if isinstance(goal, GraspGoal):
            return self.grasp.solve(goal, self._check_start(start), environment=environment, deadline=deadline)
        if not isinstance(goal, Goal | TipGoal):
            raise InvalidInputError(f"goal: expected a planner.Goal, TipGoal or GraspGoal, got {type(goal).__name__}")
        return self.plan(start, [goal], reach_only=not execute, environment=environment, deadline=deadline)

    @property
    def grasp(self) -> GraspPlanner:
        """The grasp planner of this robot, rate and limits (built on first use, once, whichever thread asks)."""
        with self._grasp_lock:
            if self._grasp is None:
                self._grasp = GraspPlanner(self.robot, rate_hz=self.rate_hz, limits=self.limits)
            return self._grasp

    def _check_start(self, start) -> MotionState:
        if start is None:
            return MotionState.at_rest(self.robot.straight_lengths)
        if not isinstance(start, MotionState):
            raise InvalidInputError(f"start: expected a planner.MotionState or None, got {type(start).__name__}")
        return start

    def _reach_goals(self, start, goals, env, deadline, on_goal) -> tuple[list[ReachResult], int | None]:
        """Reach-plan each goal from the previous solution until one is not solved: (results, its index)."""
        reaches: list[ReachResult] = []
        previous = {"start_lengths": np.array(start.section_lengths)}
        for i, goal in enumerate(goals):
            result = self.reach.solve(goal.target, **previous, environment=env, deadline=deadline)
            reaches.append(result)
            if on_goal is not None:
                on_goal(i, result)
            if result.status != ReachStatus.SOLVED:
                return reaches, i
            log.info("%s solved: tip error %.3g m", goal.label(i), result.position_error)
            previous = {"start": np.asarray(result.config)}
        return reaches, None

    def _trajectory(self, start, legs: _Legs, env, deadline, reaches, verdict) -> MotionPlan:
        """One trajectory through the legs' shapes, going around what it would pass through (up to
        :data:`MAX_ROUNDS` routes), checked sample by sample."""
        robot, (status, message) = self.robot, verdict
        reached = len(legs.shapes)
        for _round in range(MAX_ROUNDS + 1):
            if passed(deadline):
                return _abandoned(reaches, legs.goals, start, legs.via, "planning the trajectory")
            try:
                traj = plan_trajectory(
                    robot,
                    Waypoints.from_section_lengths(robot, np.stack(legs.shapes)),
                    start=start,
                    dwell=np.array(legs.dwell),
                    rate_hz=self.rate_hz,
                    limits=self.limits,
                    pass_through=legs.pass_through,
                )
            except TrajectoryError as exc:
                why = f"no trajectory to the solution ({exc.status}): {exc}"
                return MotionPlan(ReachStatus.FAILED, None, tuple(reaches), 0, why, start, exc.status)
            hit, clearance = first_collision(robot, env, traj.config)
            if hit is None:
                if legs.via:
                    message += f"; around the obstacles through {legs.via} intermediate shape{'s' * (legs.via > 1)}"
                return MotionPlan(
                    status, traj, tuple(reaches), reached, message, start, via=legs.via, clearance=clearance
                )
            failed = self._go_around(start, legs, env, deadline, traj, hit, last=_round == MAX_ROUNDS)
            if failed is not None:
                if failed == "timeout":
                    return _abandoned(
                        reaches, legs.goals, start, legs.via, f"searching for a route ({_where(traj, hit)})"
                    )
                why = f"no trajectory clear of the environment: {_where(traj, hit)}; {failed}"
                return MotionPlan(
                    ReachStatus.FAILED, None, tuple(reaches), 0, why, start, TrajectoryStatus.COLLISION, via=legs.via
                )
        raise AssertionError("unreachable: the last round returns")

    def _go_around(self, start, legs: _Legs, env, deadline, traj, hit, last: bool) -> str | None:
        """Insert a roadmap route around the first collision into its leg: None, or why not ("timeout" when
        the deadline passed)."""
        k = hit[0]
        if k == 0:
            return "the start itself collides"
        if last:
            return f"still colliding after {MAX_ROUNDS} routes"
        leg = int(np.searchsorted(traj.waypoint_times, traj.t[k], side="left"))
        before = np.asarray(start.section_lengths) if leg == 0 else legs.shapes[leg - 1]
        route = clear_route(self.robot, env, before, legs.shapes[leg], deadline=deadline)
        if route.status == ReachStatus.TIMEOUT:
            return "timeout"
        if route.status != ReachStatus.SOLVED:
            return "no collision-free route found between the leg's ends"
        if not route.shapes:
            return "the leg's straight segment checks clear but its samples do not"
        log.info("%s; going around through %d collision-free shapes", _where(traj, hit), len(route.shapes))
        legs.shapes[leg:leg] = route.shapes
        legs.dwell[leg:leg] = [0.0] * len(route.shapes)
        legs.via += len(route.shapes)
        legs.pass_through = False  # a route's legs are straight in length space only from rest to rest
        return None


@dataclass
class _Legs:
    """The shapes a trajectory passes through, as routes are inserted (section lengths, dwell times)."""

    shapes: list
    dwell: list
    pass_through: bool
    goals: int  # how many goals the plan was given (for its messages)
    via: int = 0


def _where(traj, hit) -> str:
    k, label, depth = hit
    if k == 0:
        return f"at the start the trunk is {depth * 1e3:.1f} mm inside {label}"
    return f"at t = {traj.t[k]:.3f} s the trunk comes {depth * 1e3:.1f} mm inside {label}"


def _verdict(reaches, goals, failure, reached, allow_partial, start) -> tuple[ReachStatus, str, MotionPlan | None]:
    """(status, message, the plan when it ends here) after the goals were reach-planned, ``reached`` of them
    solved."""
    if failure is None:
        message = f"all {len(goals)} goals reached" if len(goals) > 1 else reaches[0].message
        return ReachStatus.SOLVED, message, None
    goal, result = goals[failure], reaches[failure]
    if result.status == ReachStatus.TIMEOUT:
        message = (
            f"abandoned: the deadline passed while planning {goal.label(failure)} (goals[{failure}]); {reached} of "
            f"{len(goals)} goals reached"
        )
        return result.status, message, MotionPlan(ReachStatus.TIMEOUT, None, tuple(reaches), 0, message, start)
    message = (
        f"{goal.label(failure)} (goals[{failure}], position {list(goal.target.position)} m) is {result.status}: "
        f"{result.message}; {reached} of {len(goals)} goals reached"
    )
    ended = None if allow_partial and reached else MotionPlan(result.status, None, tuple(reaches), 0, message, start)
    return result.status, message, ended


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
