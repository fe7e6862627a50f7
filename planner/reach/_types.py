"""Goal, options, status and result of the reach planner."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_direction, check_int, check_number, check_vector3

#: Goals farther from the base than this many times the robot's reach are refused as input errors
#: (almost always millimetres typed into an SI goal, or a goal in another frame).
FARTHEST_GOAL = 10.0


class ReachStatus(enum.StrEnum):
    """Outcome of a reach solve (compares equal to its string value).

    Attributes
    ----------
    SOLVED : "solved"
        The tip reaches the goal within its tolerances.
    UNREACHABLE : "unreachable"
        The solver converged but the goal is out of reach within the limits;
        the result is the closest feasible configuration found.
    FAILED : "failed"
        No solve converged; the result is the best feasible configuration seen
        (at worst the start).
    TIMEOUT : "timeout"
        Abandoned: the deadline passed before the goal was reached or proved out
        of reach; the result is the best feasible configuration seen (at worst
        the start).
    """

    SOLVED = "solved"
    UNREACHABLE = "unreachable"
    FAILED = "failed"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class TipGoal:
    """Where the tip should go.

    Parameters
    ----------
    position : array_like, shape (3,)
        Tip position in the base frame (m). Stored as a tuple of floats.
    direction : array_like, shape (3,), optional
        Wanted tip tangent (backbone direction at the tip) in the base frame;
        normalised on construction. ``None`` (default): position only.
    position_tolerance : float
        Largest acceptable tip position error (m), > 0. Default 1e-4 (0.1 mm).
    direction_tolerance : float
        Largest acceptable angle between the tip tangent and ``direction``
        (rad), > 0. Default 1e-3 (0.057 deg). Ignored without a direction.
    direction_weight : float
        Weight of the direction error against the position error, > 0: an
        angle of ``a`` rad costs as much as a position error of
        ``sqrt(direction_weight) * a * L`` with ``L`` the robot's longest reach.
        Default 1.

    Raises
    ------
    InvalidInputError
        On a non-finite or wrongly shaped vector, a zero direction, or a
        non-positive tolerance or weight.
    """

    position: tuple[float, float, float]
    direction: tuple[float, float, float] | None = None
    position_tolerance: float = 1e-4
    direction_tolerance: float = 1e-3
    direction_weight: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "position", tuple(float(v) for v in check_vector3(self.position, "position")))
        if self.direction is not None:
            object.__setattr__(self, "direction", tuple(float(v) for v in check_direction(self.direction, "direction")))
        for key, unit in (("position_tolerance", "m"), ("direction_tolerance", "rad"), ("direction_weight", "")):
            object.__setattr__(self, key, check_number(getattr(self, key), key, low=0.0, unit=unit))


#: The units a goal far out of reach in metres is read in, to say which of them would put it within reach.
SLIP_UNITS = ((1e2, "centimetres"), (1e3, "millimetres"))


def check_goal_range(goal: TipGoal, reach: float, *, within=None) -> None:
    """Refuse a goal more than :data:`FARTHEST_GOAL` reaches from the base, saying in which unit it is within reach.

    Parameters
    ----------
    goal : TipGoal
    reach : float
        The robot's longest reach (m).
    within : callable, optional
        ``within(point) -> bool``: whether the tip could reach ``point`` (3,) (m), to judge the goal read
        in centimetres and in millimetres; default: within ``reach`` of the base.

    Raises
    ------
    InvalidInputError
        See :func:`check_goal_distance`.
    """
    position = np.asarray(goal.position)
    scaled = None if within is None else (lambda factor: within(position / factor))
    check_goal_distance(math.hypot(*goal.position), reach, name="position", within=scaled)


def check_goal_distance(
    distance: float,
    reach: float,
    *,
    name: str,
    what: str = "the goal",
    subject: str = "the goal",
    within=None,
) -> None:
    """Refuse a goal more than :data:`FARTHEST_GOAL` reaches from the base: a unit slip, or another frame.

    The message reads the goal in centimetres and in millimetres (:data:`SLIP_UNITS`) and says which
    of them would put it within the robot's reach, or that both would, or neither: following a hint
    that names one unit when the other was meant would give a wrong goal. Shared by every goal kind
    (the reach planner's tip goals, the grasp planner's objects).

    Parameters
    ----------
    distance : float
        How far the goal is from the base, read in metres (m).
    reach : float
        The robot's longest reach (m), > 0.
    name : str
        The field the message names (``"position"``, ``"center"``).
    what, subject : str
        What is ``distance`` from the base (``"the goal"``, ``"the object's surface"``), and what to give
        in metres.
    within : callable, optional
        ``within(factor) -> bool``: whether the goal read in units of 1/factor m (factor 100: cm) is within
        reach; default: ``distance / factor <= reach``.

    Raises
    ------
    InvalidInputError
        When ``distance > FARTHEST_GOAL * reach``.
    """
    if distance <= FARTHEST_GOAL * reach:
        return
    if within is None:

        def within(factor):
            return distance / factor <= reach

    readings = [(unit, distance / factor, bool(within(factor))) for factor, unit in SLIP_UNITS]
    fits = [unit for unit, _, ok in readings if ok]
    head = (
        f"{name}: {what} is {distance:.4g} m from the base, {distance / reach:.0f} times the robot's reach "
        f"({reach:.4g} m)"
    )
    if not fits:
        (unit_a, d_a, _), (unit_b, d_b, _) = readings
        raise InvalidInputError(
            f"{head}; in {unit_a} it would be {d_a:.4g} m from the base and in {unit_b} {d_b:.4g} m, neither "
            f"within reach; give {subject} in the robot's base frame, in metres"
        )
    if len(fits) == len(readings):
        (unit_a, d_a, _), (unit_b, d_b, _) = readings
        raise InvalidInputError(
            f"{head}; it looks like {unit_a} or {unit_b}: in {unit_a} it is {d_a:.4g} m from the base and in "
            f"{unit_b} {d_b:.4g} m, both within reach; give {subject} in metres"
        )
    (unit_a, d_a, _), (unit_b, d_b, _) = sorted(readings, key=lambda r: not r[2])
    raise InvalidInputError(
        f"{head}; it looks like {unit_a}: in {unit_a} it is {d_a:.4g} m from the base, within reach; in {unit_b} "
        f"{d_b:.4g} m, out of reach; give {subject} in metres"
    )


@dataclass(frozen=True)
class ReachOptions:
    """Options of :class:`planner.ReachPlanner` (all keyword arguments of its constructor).

    Parameters
    ----------
    tol : float
        IPOPT convergence tolerance on the scaled problem. Default 1e-6, which
        puts the tip within a few micrometres of a reachable goal (median
        about 0.1 um); goals on the workspace boundary are polished further.
    max_iter : int
        IPOPT iteration limit per seed. Default 100.
    max_seeds : int
        Extra seeds tried after the start when it does not reach the goal
        (0: only the start). Default 6.
    table_size : int
        Feasible poses sampled (with a fixed seed) for the seed table. Default 20000.
    seed_spread : float
        Fallback seeds closer than this (Euclidean, in the solver's scaled
        coordinates) to a seed already tried or to a point a solve ended at are
        skipped. Default 0.5.
    regularization : float
        Weight ``eps`` of the least-motion term. Its bias on the tip position is
        proportional to it and to the distance from the start: well below
        1 um at the default 1e-6 (1e-4 gave up to 20 um). Default 1e-6.
    margin : float
        Every length constraint is tightened by this much (m) so that the
        returned point is strictly inside the limits. Default 1e-9.
    jit : bool or None
        Compile the NLP functions to C: ``True`` always (falls back to the
        virtual machine with a warning when compilation fails), ``False`` never,
        ``None`` (default) when a C compiler is found.
    time_budget : float or None
        Wall-clock budget (s) of a :meth:`ReachPlanner.solve` or ``track`` call
        given no ``deadline``: its deadline is then the call's start plus the
        budget (an IPOPT run is stopped at it, no new seed is started, and a goal
        not reached by then is answered ``"timeout"``). ``None`` (default): no
        budget.
    reachability : bool
        Test every goal position first with a
        :class:`planner.workspace.ReachabilityMap` (built with the planner, about
        20 ms): a goal proved out of reach is answered ``"unreachable"`` after one
        solve from the map's nearest sampled shape instead of every seed. The proof
        never rejects a reachable goal. Default True.
    ipopt_options : mapping or None
        Extra IPOPT options (expert use), overriding the planner's own; stored
        as a sorted tuple of ``(name, value)`` pairs.
    fast : bool
        Solve with the compiled barrier Gauss-Newton fast path
        (:class:`planner.nlp.FastSolver`) first, from every seed, and with IPOPT
        only when no fast solve reaches the goal (IPOPT decides what the fast
        path could not). ``False``: IPOPT only. Default True.
    fast_max_iter : int
        Iterations per fast solve before it counts as not converged. Default 60. The best fast solve that
        runs out of them is run on once, from where it stopped, for 7 times as many before IPOPT is asked.
    """

    tol: float = 1e-6
    max_iter: int = 100
    max_seeds: int = 6
    table_size: int = 20000
    seed_spread: float = 0.5
    regularization: float = 1e-6
    margin: float = 1e-9
    jit: bool | None = None
    time_budget: float | None = None
    reachability: bool = True
    ipopt_options: tuple = ()
    fast: bool = True
    fast_max_iter: int = 60

    def __post_init__(self):
        check_number(self.tol, "tol", low=0.0)
        for key in ("regularization", "margin", "seed_spread"):
            check_number(getattr(self, key), key, low=0.0, strict=False)
        check_int(self.max_iter, "max_iter", low=1)
        check_int(self.max_seeds, "max_seeds", low=0)
        check_int(self.table_size, "table_size", low=0)
        if self.jit is not None and not isinstance(self.jit, bool):
            raise InvalidInputError(f"jit: must be True, False or None, got {self.jit!r}")
        for key in ("reachability", "fast"):
            if not isinstance(getattr(self, key), bool):
                raise InvalidInputError(f"{key}: must be True or False, got {getattr(self, key)!r}")
        check_int(self.fast_max_iter, "fast_max_iter", low=1)
        if self.time_budget is not None:
            check_number(self.time_budget, "time_budget", low=0.0, unit="s")
        extra = self.ipopt_options
        if extra is None:
            extra = ()
        elif isinstance(extra, dict):
            extra = tuple(sorted(extra.items()))
        if not isinstance(extra, tuple) or not all(
            isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str) for item in extra
        ):
            raise InvalidInputError(f"ipopt_options: expected a dict of IPOPT options, got {self.ipopt_options!r}")
        object.__setattr__(self, "ipopt_options", tuple(sorted(extra)))


@dataclass(frozen=True, eq=False)
class ReachResult:
    """Answer of :meth:`planner.ReachPlanner.solve`. Arrays are read-only.

    Attributes
    ----------
    status : ReachStatus
        ``"solved"``, ``"unreachable"``, ``"failed"`` or ``"timeout"`` (see :class:`ReachStatus`).
    config : ndarray, shape (n_sections, 3)
        ``(s [m], kappa [1/m], phi [rad])`` per section, base first; ``kappa >= 0``,
        ``phi`` in (-pi, pi], ``phi = 0`` where ``kappa = 0``. Always inside every
        limit, whatever the status.
    section_lengths : ndarray, shape (n_sections, N)
        Untangled length of every cable through its own section (m).
    cable_lengths : ndarray, shape (n_sections, N)
        Tangled cable lengths at the actuators (m), :func:`planner.tangle`.
    position_error : float
        Distance from the tip to the goal position (m).
    direction_error : float or None
        Angle between the tip tangent and the goal direction (rad); ``None``
        when the goal has no direction.
    tip_position : ndarray, shape (3,)
        Tip position of ``config`` (m).
    tip_direction : ndarray, shape (3,)
        Unit tip tangent of ``config``.
    solve_time : float
        Wall-clock time of the whole solve, all seeds and checks included (s).
    iterations : int
        Solver iterations (fast path and IPOPT) summed over all seeds.
    attempts : int
        Solves run (fast path, IPOPT, polishing); 0 when the start already
        reaches the goal, when the goal is proved out of reach without a solve
        (under the mount plane, inside an obstacle) and when the deadline had
        passed at the call.
    message : str
        Human-readable summary.
    clearance : float
        Least clearance (m) of the shape from the environment it was planned in (its obstacles' margins
        included; ``inf`` without obstacles or mount). Never negative unless the status is ``"failed"``, or
        ``"timeout"`` with a start that itself collides.
    solver : str
        What produced ``config``: ``"fast"`` (the compiled fast path), ``"ipopt"``, or ``"start"`` (no
        solve improved on the start).
    """

    status: ReachStatus
    config: np.ndarray
    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    position_error: float
    direction_error: float | None
    tip_position: np.ndarray
    tip_direction: np.ndarray
    solve_time: float
    iterations: int
    attempts: int
    message: str
    clearance: float = math.inf
    solver: str = "start"

    @property
    def success(self) -> bool:
        """True when ``status`` is ``"solved"``."""
        return self.status == ReachStatus.SOLVED
