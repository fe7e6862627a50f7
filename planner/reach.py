"""Reach planner: section configurations that put the tip at a goal, inside every limit.

Given a :class:`TipGoal` (a tip position and, optionally, a tip tangent
direction), :class:`ReachPlanner` solves a small nonlinear program with IPOPT
(through CasADi) for the configuration ``(s, kappa, phi)`` of every section,
with every actuator/cable length -- per section and, for tendon robots, tangled
at the actuator -- inside its limits. The NLP is built once per model (goal and
start are parameters) and reused for every solve.

Formulation
-----------
Decision variables
    Per section ``(s, kx, ky)`` with ``(kx, ky) = kappa (cos phi, sin phi)``: the
    Cartesian form of ``(s, kappa, phi)``. ``phi`` is undefined at ``kappa = 0``
    and, in polar form, the gradient with respect to ``phi`` vanishes there, so
    a solve that starts from the straight pose (the natural cold start) stalls:
    it cannot choose a bending direction. The Cartesian form is analytic
    everywhere (every kinematic formula is written in it, see
    :mod:`planner.kinematics`) and maps one-to-one onto ``(s, kappa >= 0, phi)``.
    Results are reported as ``(s, kappa, phi)``. IPOPT sees O(1) variables:
    ``s`` is normalised by its section's length range and ``(kx, ky)`` by a
    curvature bound that the length limits imply.
Constraints, in length space
    Every cable/actuator length of every section within
    ``[length_min, length_max]``; for tendon robots every tangled actuator length
    within ``[actuator_min, actuator_max]`` where the model gives them (own length
    plus, for every proximal section, that section's length formula at this
    cable's angle plus its connector -- written directly in the configurations,
    no inverse kinematics needed); for tendon sections the arc between two
    guides bends at most 90 deg (``kappa s / (2 n) <= pi / 2``; an explicit
    constraint only where the length limits and the variable box do not imply
    it already, see :func:`_trunk_bounds`). Every
    constraint is tightened by a margin (1e-9 m by default) and IPOPT's bound
    relaxation is switched off, so the returned point lies inside the limits.
    It is then checked again with the numpy functions
    (:func:`planner.lengths_from_config`, :func:`planner.tangle`,
    :func:`planner.safety.limit_violations`) -- the solver is never trusted --
    and, should the check fail, repaired by bisection towards the (feasible)
    start. Whatever the status, the returned configuration satisfies every limit.
Objective, scaled
    ``|p - p_goal|^2 / L^2`` with ``L`` the robot's longest reach, plus
    ``w |t - t_goal|^2`` (``= 2 w (1 - cos angle)``) when a direction is given,
    plus ``eps`` times the mean squared distance from the start in per-section
    length space (each section's lengths divided by its length range): among
    redundant solutions the one with the least actuator motion wins. ``eps`` is
    small enough that the bias it puts on the position error is about a micron
    or less (see :class:`ReachOptions`).
Seeding
    The first solve starts from ``start`` (default: the straight mid-length
    pose). If it does not reach the goal, up to ``max_seeds`` more are tried:
    poses of a table of feasible configurations sampled once per model (lengths
    uniform in each section's box, fixed seed) whose tips (and tangents) lie
    nearest the goal, and, second, a "whole trunk" arc bent towards the goal's
    azimuth (the tip moves towards ``-(cos phi, sin phi)`` when a section bends
    in direction ``phi``). Seeds within ``seed_spread`` of a seed already tried,
    or of a point a solve ended at, are skipped: they lead back into a basin
    already explored. The best feasible answer is kept.
Polishing
    An interior-point method keeps its iterates about ``sqrt(mu / curvature)``
    from an active bound, so goals on the workspace boundary (a fully extended
    trunk) end up to ~0.1 mm short at the main tolerance. A converged answer
    between 0.1 and 20 tolerances from the goal is therefore re-solved once from
    its own primal and dual point with a tiny barrier parameter and a tight
    tolerance (a few iterations); that brings such goals to ~1e-6 m.
IPOPT settings (measured on the shipped models)
    Exact Hessians: limited-memory BFGS needed 200+ iterations (and missed 30 %
    of the goals at that limit) where the exact Hessian needs about 10. The
    adaptive barrier update (probing oracle) halves the iterations of warm
    starts (about 4 instead of 13: the default monotone update first pushes a
    start that nearly solves the problem away from its bounds, and then often
    ends at a different redundant solution, centimetres of actuator motion away).
    The NLP is built in SX and compiled to C when a compiler is found (about
    1-2.5 s per model, once per process; 15-25 % faster solves); compilation
    happens in a temporary directory, never in the source tree, and falls back
    to the CasADi virtual machine when no compiler works.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
import os
import shutil
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner._backend import CA
from planner.errors import InvalidInputError, as_finite_array
from planner.kinematics import (
    arc_entries,
    cable_length_expr,
    check_config,
    config_from_lengths,
    configs_from_section_lengths,
    section_lengths_from_configs,
    tip_transform,
)
from planner.model import RobotModel
from planner.safety import LIMIT_TOLERANCE, configs_within_limits, limit_violations
from planner.tangle import tangle

log = logging.getLogger(__name__)

__all__ = [
    "ReachOptions",
    "ReachPlanner",
    "ReachResult",
    "ReachStatus",
    "TipGoal",
    "plan_reach",
]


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
    """

    SOLVED = "solved"
    UNREACHABLE = "unreachable"
    FAILED = "failed"


# ---------------------------------------------------------------------------
# Goal, options, result
# ---------------------------------------------------------------------------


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
        position = _vector3(self.position, "position")
        object.__setattr__(self, "position", tuple(float(v) for v in position))
        if self.direction is not None:
            direction = _vector3(self.direction, "direction")
            norm = float(np.linalg.norm(direction))
            if not norm > 1e-12 or not math.isfinite(norm):
                raise InvalidInputError(f"direction: must be a non-zero vector, got {direction.tolist()}")
            object.__setattr__(self, "direction", tuple(float(v) for v in direction / norm))
        for key in ("position_tolerance", "direction_tolerance", "direction_weight"):
            value = getattr(self, key)
            if not _is_real(value) or not math.isfinite(value) or value <= 0:
                raise InvalidInputError(f"{key}: must be a finite number > 0, got {value!r}")
            object.__setattr__(self, key, float(value))


@dataclass(frozen=True)
class ReachOptions:
    """Options of :class:`ReachPlanner` (all keyword arguments of its constructor).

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
        Wall-clock budget per :meth:`ReachPlanner.solve` (s): no new seed is
        started once it is spent. ``None`` (default): no budget.
    ipopt_options : mapping or None
        Extra IPOPT options (expert use), overriding the planner's own; stored
        as a sorted tuple of ``(name, value)`` pairs.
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
    ipopt_options: tuple = ()

    def __post_init__(self):
        for key in ("tol", "regularization", "margin", "seed_spread"):
            value = getattr(self, key)
            low_ok = value > 0 if key == "tol" else value >= 0
            if not _is_real(value) or not math.isfinite(value) or not low_ok:
                relation = ">" if key == "tol" else ">="
                raise InvalidInputError(f"{key}: must be a finite number {relation} 0, got {value!r}")
        for key, low in (("max_iter", 1), ("max_seeds", 0), ("table_size", 0)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise InvalidInputError(f"{key}: must be an integer >= {low}, got {value!r}")
        if self.jit is not None and not isinstance(self.jit, bool):
            raise InvalidInputError(f"jit: must be True, False or None, got {self.jit!r}")
        if self.time_budget is not None and (
            not _is_real(self.time_budget) or not math.isfinite(self.time_budget) or self.time_budget <= 0
        ):
            raise InvalidInputError(f"time_budget: must be a finite number > 0 or None, got {self.time_budget!r}")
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
    """Answer of :meth:`ReachPlanner.solve`. Arrays are read-only.

    Attributes
    ----------
    status : ReachStatus
        ``"solved"``, ``"unreachable"`` or ``"failed"`` (see :class:`ReachStatus`).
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
        IPOPT iterations summed over all seeds.
    attempts : int
        IPOPT solves run (seeds and polishing); 0 when the start already
        reaches the goal.
    message : str
        Human-readable summary.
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

    @property
    def success(self) -> bool:
        """True when ``status`` is ``"solved"``."""
        return self.status == ReachStatus.SOLVED


# ---------------------------------------------------------------------------
# The planner
# ---------------------------------------------------------------------------


class ReachPlanner:
    """Reach planner for one robot model; build once, call :meth:`solve` often.

    Parameters
    ----------
    model : RobotModel
    **options
        Fields of :class:`ReachOptions`.

    Raises
    ------
    InvalidInputError
        On an unknown or invalid option, or a model whose straight mid-length
        pose breaks its own actuator limits (the fallback every repair relies on).

    Notes
    -----
    The CasADi/IPOPT solver is built once per (model, options) and shared by all
    planners of the process (a module-level cache); calls are serialised with a
    lock, so one planner may be used from several threads. A planner stays
    usable after any exception.
    """

    def __init__(self, model: RobotModel, **options):
        if not isinstance(model, RobotModel):
            raise InvalidInputError(f"model: expected a RobotModel, got {type(model).__name__}")
        try:
            self.options = ReachOptions(**options)
        except TypeError as exc:
            known = ", ".join(f.name for f in dataclasses.fields(ReachOptions))
            raise InvalidInputError(f"options: {exc}; known options: {known}") from None
        self.model = model
        self._built = _get_built(model, self.options)
        straight = model.straight_config()
        problems = _violations(model, straight)
        if problems:
            raise InvalidInputError(
                f"model {model.name}: the straight mid-length pose breaks the limits ({'; '.join(problems)}); "
                "fix actuator_min/actuator_max"
            )
        self._straight = _readonly(straight)
        self._straight_lengths = _readonly(section_lengths_from_configs(model, straight))
        self._straight_cables = _readonly(tangle(model, self._straight_lengths))
        self._straight_tip = _readonly(tip_transform(model, straight))

    # -- public -------------------------------------------------------------

    def solve(self, goal, start=None, *, start_lengths=None) -> ReachResult:
        """Find a configuration whose tip reaches ``goal``.

        Parameters
        ----------
        goal : TipGoal or array_like, shape (3,)
            The goal; a bare position (m) means ``TipGoal(position)``.
        start : array_like, shape (n_sections, 3), optional
            Current configuration ``(s, kappa, phi)`` per section: the first
            initial guess and the anchor of the least-motion term. Default: the
            straight mid-length pose.
        start_lengths : array_like, shape (n_sections, N), optional
            The start given instead as untangled per-section lengths (m), for
            example :func:`planner.untangle` of the measured cable lengths.
            Converted with :func:`planner.config_from_lengths` (which projects
            lengths of more than three cables onto the nearest arc).

        Returns
        -------
        result : ReachResult

        Raises
        ------
        InvalidInputError
            On a bad goal (including one more than 1000 times the robot's reach
            from the base), a bad start, or a start that breaks the limits.
        """
        t_begin = time.perf_counter()
        goal = goal if isinstance(goal, TipGoal) else TipGoal(goal)
        built = self._built
        distance = math.hypot(*goal.position)
        if distance > _FARTHEST_GOAL * built.reach:
            raise InvalidInputError(
                f"position: the goal is {distance:.4g} m from the base, more than {_FARTHEST_GOAL:g} times the "
                f"robot's reach ({built.reach:.4g} m); give a goal in the robot's frame, in metres"
            )
        start_config, start_lengths_arr, start_cables = self._check_start(start, start_lengths)
        params = built.parameters(goal, start_lengths_arr)
        start_z = built.to_z(start_config)
        start_candidate = self._start_candidate(start_config, start_lengths_arr, start_cables, goal)
        best = start_candidate
        iterations = 0
        attempts = 0
        converged_any = False
        seeds = _Seeds(built, goal, start_z, self.options.max_seeds, self.options.seed_spread)
        polished = False
        while not best.reached and (z0 := seeds.next()) is not None:
            z, stats, multipliers = built.run(z0, params)
            seeds.visit(z)
            attempts += 1
            iterations += int(stats.get("iter_count", 0))
            converged = stats.get("return_status") in _CONVERGED
            candidate = self._candidate(z, start_z, start_candidate, goal, converged)
            self._log_attempt(attempts, stats, candidate)
            if converged and not polished and candidate.worth_polishing(goal):
                polished = True
                zp, stats, _ = built.run(z, params, warm=multipliers)
                attempts += 1
                iterations += int(stats.get("iter_count", 0))
                polish = self._candidate(zp, start_z, start_candidate, goal, stats.get("return_status") in _CONVERGED)
                self._log_attempt(attempts, stats, polish)
                if polish.better_than(candidate):
                    candidate = dataclasses.replace(polish, converged=True)
            if candidate.better_than(best):
                best = candidate
            converged_any |= converged
            budget = self.options.time_budget
            if budget is not None and time.perf_counter() - t_begin > budget:
                log.debug("reach: time budget spent after %d attempts", attempts)
                break
        if best.reached:
            status = ReachStatus.SOLVED
        elif converged_any:
            status = ReachStatus.UNREACHABLE
        else:
            status = ReachStatus.FAILED
        return self._result(best, goal, status, time.perf_counter() - t_begin, iterations, attempts)

    # -- internals ----------------------------------------------------------

    def _check_start(self, start, start_lengths) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validated start configuration (n, 3), its section lengths and its cable lengths (n, N)."""
        model = self.model
        if start is not None and start_lengths is not None:
            raise InvalidInputError("start: give start (configuration) or start_lengths, not both")
        if start is None and start_lengths is None:
            return self._straight, self._straight_lengths, self._straight_cables
        if start_lengths is not None:
            lengths = as_finite_array(start_lengths, "start_lengths", last_dims=(model.n_sections, model.n_cables))
            if lengths.ndim != 2:
                raise InvalidInputError(
                    f"start_lengths: expected shape ({model.n_sections}, {model.n_cables}), got {lengths.shape}"
                )
            config = configs_from_section_lengths(model, lengths)
            name = "start_lengths"
        else:
            config = check_config(start, model.n_sections, "start")
            if config.ndim != 2:
                raise InvalidInputError(f"start: expected shape ({model.n_sections}, 3), got {config.shape}")
            name = "start"
        config = _canonical(config)
        try:
            lengths = section_lengths_from_configs(model, config)
            cables = tangle(model, lengths)
            problems = limit_violations(model, cables)
        except InvalidInputError as exc:
            problems = [str(exc)]
        if problems:
            raise InvalidInputError(f"{name}: breaks the limits: {'; '.join(problems)}")
        return config, lengths, cables

    @staticmethod
    def _log_attempt(attempt: int, stats: dict, candidate: _Candidate) -> None:
        log.debug(
            "reach: solve %d %s after %s iterations, position error %.3g m",
            attempt,
            stats.get("return_status"),
            stats.get("iter_count"),
            candidate.position_error,
        )

    def _start_candidate(self, config, lengths, cables, goal) -> _Candidate:
        """The start (validated by :meth:`_check_start`) as a candidate: it may reach the goal already."""
        T = self._straight_tip if config is self._straight else None
        return _Candidate.checked(self.model, config, lengths, cables, goal, self._built.reach, False, T)

    def _candidate(self, z, start_z, start_candidate, goal, converged) -> _Candidate:
        """Check a solver answer; repair it if it breaks a limit (at worst: the start)."""
        built = self._built
        candidate = _Candidate.evaluate(self.model, built.to_config(z), goal, built.reach, converged)
        if candidate is not None:
            return candidate
        repaired = self._repair(z, start_z)
        if repaired is not None:
            candidate = _Candidate.evaluate(self.model, repaired, goal, built.reach, converged)
        return candidate if candidate is not None else start_candidate

    def _repair(self, z, start_z) -> np.ndarray | None:
        """Feasible point on the segment from the (feasible) start to ``z``, as close to ``z`` as bisection finds.

        ``None`` when no point but the start itself is strictly feasible.
        """
        built = self._built
        log.info("reach: solver point breaks a limit; repairing by bisection towards the start")
        lo, hi = 0.0, 1.0
        best = None
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            config = built.to_config(start_z + mid * (z - start_z))
            if _violations(self.model, config, tolerance=0.0):
                hi = mid
            else:
                lo, best = mid, config
        return best

    def _result(self, best, goal, status, elapsed, iterations, attempts) -> ReachResult:
        if status == ReachStatus.SOLVED and attempts == 0:
            message = "the start already reaches the goal"
        elif status == ReachStatus.SOLVED:
            message = f"reached the goal in {iterations} iterations ({attempts} seed{'s' * (attempts > 1)})"
        elif status == ReachStatus.UNREACHABLE:
            err = best.position_error
            distance = f"{err * 1e3:.3f} mm" if err < 1 else f"{err:.4g} m"
            message = f"goal out of reach within the limits: the closest feasible tip is {distance} from the goal"
            if best.direction_error is not None:
                message += f", {math.degrees(best.direction_error):.3f} deg off the direction"
        else:
            message = f"no solve converged in {attempts} seed(s); returning the best feasible configuration found"
        config = _readonly(best.config)
        return ReachResult(
            status=status,
            config=config,
            section_lengths=_readonly(best.section_lengths),
            cable_lengths=_readonly(best.cable_lengths),
            position_error=best.position_error,
            direction_error=best.direction_error,
            tip_position=_readonly(best.tip_position),
            tip_direction=_readonly(best.tip_direction),
            solve_time=elapsed,
            iterations=iterations,
            attempts=attempts,
            message=message,
        )


def plan_reach(model: RobotModel, goal, start=None, **options) -> ReachResult:
    """One-shot convenience: ``ReachPlanner(model, **options).solve(goal, start)``.

    The solver is cached per model and options, so repeated calls do not
    rebuild it. ``start_lengths`` may be passed among ``options``.
    """
    start_lengths = options.pop("start_lengths", None)
    return ReachPlanner(model, **options).solve(goal, start, start_lengths=start_lengths)


# ---------------------------------------------------------------------------
# Candidates: numpy verification of a solver answer
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Candidate:
    config: np.ndarray
    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    tip_position: np.ndarray
    tip_direction: np.ndarray
    position_error: float
    direction_error: float | None
    cost: float
    reached: bool
    converged: bool

    @classmethod
    def evaluate(cls, model, config, goal: TipGoal, reach: float, converged: bool) -> _Candidate | None:
        """Check ``config`` with the numpy kinematics; ``None`` if it breaks any limit."""
        try:
            lengths = section_lengths_from_configs(model, config)
            cables = tangle(model, lengths)
        except InvalidInputError:
            return None
        # Strict (no slack): the margin keeps solver answers strictly inside, so
        # anything on or beyond a limit goes to the repair.
        if limit_violations(model, cables, tolerance=0.0):
            return None
        return cls.checked(model, config, lengths, cables, goal, reach, converged)

    @classmethod
    def checked(
        cls, model, config, lengths, cables, goal: TipGoal, reach: float, converged: bool, T=None
    ) -> _Candidate:
        """Candidate from a configuration whose limits have been checked already (``T``: its tip frame)."""
        if T is None:
            T = tip_transform(model, config)
        tip, tangent = T[:3, 3], T[:3, 2]
        position_error = float(np.linalg.norm(tip - np.asarray(goal.position)))
        cost = (position_error / reach) ** 2
        direction_error = None
        reached = position_error <= goal.position_tolerance
        if goal.direction is not None:
            d = np.asarray(goal.direction)
            direction_error = float(np.arctan2(np.linalg.norm(np.cross(tangent, d)), tangent @ d))
            cost += goal.direction_weight * float(np.sum((tangent - d) ** 2))
            reached = reached and direction_error <= goal.direction_tolerance
        return cls(config, lengths, cables, tip, tangent, position_error, direction_error, cost, reached, converged)

    def worth_polishing(self, goal: TipGoal) -> bool:
        """Within 20 tolerances of the goal but not within a tenth of one (typically: near a limit)."""
        errors = [(self.position_error, goal.position_tolerance)]
        if goal.direction is not None:
            errors.append((self.direction_error, goal.direction_tolerance))
        near = all(e <= _POLISH_WITHIN * tol for e, tol in errors)
        coarse = any(e > _POLISH_ABOVE * tol for e, tol in errors)
        return near and coarse

    def better_than(self, other: _Candidate | None) -> bool:
        """Reaching the goal beats not reaching it; then lower cost; then convergence."""
        if other is None:
            return True
        return (not self.reached, self.cost, not self.converged) < (not other.reached, other.cost, not other.converged)


# ---------------------------------------------------------------------------
# Seeds
# ---------------------------------------------------------------------------


class _Seeds:
    """Initial guesses in solver coordinates: the start, then fallbacks that explore new ground.

    Fallbacks come from a pool -- the seed-table poses whose tips are nearest the
    goal, with the whole-trunk arc second -- and are taken in that order, skipping
    any within ``spread`` (solver coordinates) of a seed already tried or of a
    point a solve ended at: those lead back into a basin already explored. When
    the pool runs dry the spread is halved.
    """

    def __init__(self, built: _Built, goal: TipGoal, start_z: np.ndarray, max_seeds: int, spread: float):
        self._built = built
        self._goal = goal
        self._first: np.ndarray | None = start_z
        self._left = max_seeds
        self._spread = spread
        self._visited: list[np.ndarray] = []
        self._pool: list[np.ndarray] | None = None  # built on first use: most solves need no fallback

    def _fill_pool(self) -> list[np.ndarray]:
        pool = self._built.nearest_table_entries(self._goal, _POOL_SIZE)
        arc = self._built.arc_seed(self._goal)
        if arc is not None:
            pool.insert(min(1, len(pool)), arc)
        return pool

    def visit(self, z: np.ndarray) -> None:
        """Record a point a solve ended at."""
        self._visited.append(np.asarray(z, dtype=float))

    def next(self) -> np.ndarray | None:
        """The next initial guess, or ``None`` when the seeds are used up."""
        if self._first is not None:
            z, self._first = self._first, None
            self._visited.append(z)
            return z
        if self._left <= 0:
            return None
        if self._pool is None:
            self._pool = self._fill_pool()
        spread = self._spread
        while spread > 1e-3:
            for i, z in enumerate(self._pool):
                if all(np.linalg.norm(z - v) >= spread for v in self._visited):
                    del self._pool[i]
                    self._visited.append(z)
                    self._left -= 1
                    return z
            spread *= 0.5
        return None


# ---------------------------------------------------------------------------
# The built NLP (cached per model and options)
# ---------------------------------------------------------------------------

_POOL_SIZE = 64
# Goals farther than this many times the robot's reach are taken for input errors.
_FARTHEST_GOAL = 1e3
_CONVERGED = frozenset({"Solve_Succeeded", "Solved_To_Acceptable_Level"})
_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()
_TABLE_SEED = 20060101


def _get_built(model: RobotModel, options: ReachOptions) -> _Built:
    # Only the options that shape the NLP and the seed table; the others act per solve.
    key = (
        model,
        options.tol,
        options.max_iter,
        options.table_size,
        options.regularization,
        options.margin,
        options.jit,
        options.ipopt_options,
    )
    with _CACHE_LOCK:
        built = _CACHE.get(key)
        if built is None:
            built = _Built(model, options)
            _CACHE[key] = built
        return built


class _Built:
    """CasADi NLP, IPOPT solver, scaling and seed table of one model."""

    def __init__(self, model: RobotModel, options: ReachOptions):
        t0 = time.perf_counter()
        self.model = model
        self.lock = threading.Lock()
        n, N = model.n_sections, model.n_cables
        self.reach = float(sum(sec.length_max + sec.connector for sec in model.sections))
        self.s_low = np.array([sec.length_min for sec in model.sections])
        self.s_range = np.array([sec.length_max - sec.length_min for sec in model.sections])
        # |kx|, |ky| <= kappa <= (1 - l_min / l_max) / (d cos(pi / N)): the shortest
        # cable is at most l_mean (1 - kappa d cos(pi / N)) and l_mean <= l_max.
        self.k_scale = np.array(
            [(1.0 - sec.length_min / sec.length_max) / (sec.radius * math.cos(math.pi / N)) for sec in model.sections]
        )
        s_high, self.bend_limited = _trunk_bounds(model, self.k_scale)
        self.lbx = np.tile([0.0, -1.0, -1.0], n)
        self.ubx = np.tile([1.0, 1.0, 1.0], n)
        self.ubx[0::3] = (s_high - self.s_low) / self.s_range
        nlp, self.lbg, self.ubg = _nlp(model, self, options)
        # Converted once: saves ~0.1 ms per call.
        self._bounds = {key: ca.DM(getattr(self, key)) for key in ("lbx", "ubx", "lbg", "ubg")}
        self.solver, self.polisher = _solver(nlp, options)
        self.n_params = 7 + n * N
        self._table_z, self._table_tip, self._table_dir = self._table(options.table_size)
        log.info(
            "reach: built the %s planner (%d variables, %d constraints) in %.2f s",
            model.name,
            3 * n,
            self.lbg.size,
            time.perf_counter() - t0,
        )

    # coordinates ------------------------------------------------------------

    def to_z(self, config: np.ndarray) -> np.ndarray:
        """Solver coordinates (3 n,) of a configuration (n, 3)."""
        s, kappa, phi = config[:, 0], config[:, 1], config[:, 2]
        z = np.empty((config.shape[0], 3))
        z[:, 0] = (s - self.s_low) / self.s_range
        z[:, 1] = kappa * np.cos(phi) / self.k_scale
        z[:, 2] = kappa * np.sin(phi) / self.k_scale
        return z.ravel()

    def to_config(self, z: np.ndarray) -> np.ndarray:
        """Configuration (n, 3) of solver coordinates (3 n,), clipped into the variable box."""
        z = np.clip(np.asarray(z, dtype=float).reshape(-1, 3), self.lbx.reshape(-1, 3), self.ubx.reshape(-1, 3))
        s = self.s_low + self.s_range * z[:, 0]
        kx, ky = self.k_scale * z[:, 1], self.k_scale * z[:, 2]
        kappa = np.hypot(kx, ky)
        # Bends below 1e-12 rad are round-off of a straight section: report it straight.
        kappa = np.where(kappa * s < 1e-12, 0.0, kappa)
        return _canonical(np.stack([s, kappa, np.arctan2(ky, kx)], axis=-1))

    def parameters(self, goal: TipGoal, start_lengths: np.ndarray) -> np.ndarray:
        direction = (0.0, 0.0, 1.0) if goal.direction is None else goal.direction
        weight = 0.0 if goal.direction is None else goal.direction_weight
        return np.concatenate([goal.position, direction, [weight], start_lengths.ravel()])

    # solving ----------------------------------------------------------------

    def run(self, z0: np.ndarray, params: np.ndarray, warm: tuple | None = None) -> tuple[np.ndarray, dict, tuple]:
        """One IPOPT solve from ``z0``.

        Parameters
        ----------
        z0 : ndarray, shape (3 n,)
            Initial guess (solver coordinates).
        params : ndarray
            Parameter vector (:meth:`parameters`).
        warm : tuple of (lam_x, lam_g), optional
            Multipliers of a converged solve: polish that point instead.

        Returns
        -------
        z : ndarray, shape (3 n,)
            Final point (``z0`` if IPOPT failed outright).
        stats : dict
            IPOPT's statistics (``return_status``, ``iter_count``, ...).
        multipliers : tuple of (lam_x, lam_g)
        """
        z0 = np.clip(z0, self.lbx, self.ubx)
        args = {"x0": z0, "p": params, **self._bounds}
        solver = self.solver
        if warm is not None:
            solver = self.polisher
            args.update(lam_x0=warm[0], lam_g0=warm[1])
        with self.lock:
            try:
                out = solver(**args)
                stats = solver.stats()
            except RuntimeError as exc:  # evaluation errors surface as RuntimeError
                log.warning("reach: IPOPT raised %s", exc)
                return z0, {"return_status": "Exception", "iter_count": 0}, None
        z = np.asarray(out["x"], dtype=float).ravel()
        if not np.all(np.isfinite(z)):
            return z0, {**stats, "return_status": "NonFinite"}, None
        return z, stats, (np.asarray(out["lam_x"]).ravel(), np.asarray(out["lam_g"]).ravel())

    # seeds ------------------------------------------------------------------

    def _table(self, size: int):
        """Feasible poses sampled uniformly in each section's length box (fixed seed)."""
        model = self.model
        n, N = model.n_sections, model.n_cables
        if size == 0:
            return np.empty((0, 3 * n)), np.empty((0, 3)), np.empty((0, 3))
        rng = np.random.default_rng(_TABLE_SEED)
        configs = []
        have = 0
        for _ in range(50):
            lengths = rng.uniform(self.s_low[:, None], (self.s_low + self.s_range)[:, None], size=(2 * size, n, N))
            config = _configs_from_lengths(model, lengths)
            ok = configs_within_limits(model, config)
            configs.append(config[ok])
            have += int(ok.sum())
            if have >= size:
                break
        config = np.concatenate(configs)[:size]
        T = tip_transform(model, config)
        z = np.stack([self.to_z(c) for c in config])
        return z, T[:, :3, 3], T[:, :3, 2]

    def nearest_table_entries(self, goal: TipGoal, count: int) -> list[np.ndarray]:
        if not len(self._table_z) or count == 0:
            return []
        d = np.sum((self._table_tip - np.asarray(goal.position)) ** 2, axis=1) / self.reach**2
        if goal.direction is not None:
            d = d + goal.direction_weight * np.sum((self._table_dir - np.asarray(goal.direction)) ** 2, axis=1)
        count = min(count, len(d))
        idx = np.argpartition(d, count - 1)[:count]
        idx = idx[np.argsort(d[idx])]
        return [self._table_z[i] for i in idx]

    def arc_seed(self, goal: TipGoal) -> np.ndarray | None:
        """Every section on one circle through the base, tangent to z, through the goal."""
        x, y, zg = goal.position
        r = math.hypot(x, y)
        if r < 1e-9 * self.reach:
            return None
        kappa = 2.0 * r / (r * r + zg * zg)
        theta = math.atan2(2.0 * r * zg, zg * zg - r * r) % (2 * math.pi)
        phi = math.atan2(-y, -x)
        connectors = sum(sec.connector for sec in self.model.sections)
        total = max(theta / kappa - connectors, 1e-9)
        mids = self.s_low + 0.5 * self.s_range
        s = np.clip(mids * total / mids.sum(), self.s_low, self.s_low + self.s_range)
        k = np.minimum(kappa, 0.9 * self.k_scale)
        config = np.stack([s, k, np.full_like(s, phi)], axis=-1)
        return self.to_z(config)


def _trunk_bounds(model: RobotModel, k_scale: np.ndarray) -> tuple[np.ndarray, list[bool]]:
    """Upper bound on every trunk length s (m) and whether the bend limit needs a constraint.

    Intrinsic sections: s is the mean actuator length, so s <= l_max. Tendon
    sections: with x = kappa s / (2 n), the mean cable length is s sinc(x), so
    sin(x) = kappa l_mean / (2 n) <= c = K l_max / (2 n) with K the curvature
    bound. If c < 1, every valid arc (x <= pi / 2) has x <= asin(c) < pi / 2 and
    s <= l_max / sinc(asin(c)); inside that box the bend limit holds by itself.
    Otherwise s <= l_max / sinc(pi / 2) and the limit is an explicit constraint.
    """
    s_high, limited = [], []
    for sec, K in zip(model.sections, k_scale):
        if not sec.is_tendon:
            s_high.append(sec.length_max)
            limited.append(False)
            continue
        c = K * sec.length_max / (2 * sec.guides)
        x_max = math.asin(c) if c < 1 else math.pi / 2
        s_high.append(sec.length_max * x_max / math.sin(x_max))
        limited.append(c >= 1)
    return np.array(s_high), limited


def _nlp(model: RobotModel, built: _Built, options: ReachOptions):
    """The CasADi NLP: expressions over scaled variables z and parameters p."""
    n, N = model.n_sections, model.n_cables
    z = ca.SX.sym("z", 3 * n)
    p = ca.SX.sym("p", 7 + n * N)
    goal_pos, goal_dir, weight, start_lengths = p[0:3], p[3:6], p[6], p[7:]
    margin = options.margin
    g, lbg, ubg = [], [], []
    reg = 0
    sections = []
    for j, sec in enumerate(model.sections):
        s = built.s_low[j] + built.s_range[j] * z[3 * j]
        kx = built.k_scale[j] * z[3 * j + 1]
        ky = built.k_scale[j] * z[3 * j + 2]
        sections.append((s, kx, ky))
        lo, rng = sec.length_min, sec.length_max - sec.length_min
        own = [cable_length_expr(CA, s, kx, ky, sec.radius, psi, sec.guides) for psi in sec.psi]
        for i, length in enumerate(own):
            g.append((length - lo) / rng)
            lbg.append(margin / rng)
            ubg.append(1.0 - margin / rng)
            reg += ((length - start_lengths[j * N + i]) / rng) ** 2
        if built.bend_limited[j]:
            # kappa s / (2 n) <= pi / 2, as (kappa s / (pi n))^2 <= 1 (smooth at kappa = 0).
            g.append((kx * kx + ky * ky) * s * s / (math.pi * sec.guides) ** 2)
            lbg.append(-np.inf)
            ubg.append(1.0 - 1e-9)
        if sec.actuator_min is not None or sec.actuator_max is not None:
            lo_a = sec.actuator_min if sec.actuator_min is not None else sec.actuator_max - rng
            hi_a = sec.actuator_max if sec.actuator_max is not None else sec.actuator_min + rng
            span = hi_a - lo_a
            for i, psi in enumerate(sec.psi):
                total = own[i]
                for jj in range(j):
                    sj, kxj, kyj = sections[jj]
                    prox = model.sections[jj]
                    total = total + cable_length_expr(CA, sj, kxj, kyj, prox.radius, psi, prox.guides) + prox.connector
                g.append((total - lo_a) / span)
                lbg.append(margin / span if sec.actuator_min is not None else -np.inf)
                ubg.append(1.0 - margin / span if sec.actuator_max is not None else np.inf)
    # Tip position and tangent, nested from the distal end (matrix-vector products only).
    pos = ca.SX.zeros(3)
    tangent = ca.SX([0.0, 0.0, 1.0])
    for j in reversed(range(n)):
        s, kx, ky = sections[j]
        rot, arc = arc_entries(CA, s, kx, ky)
        local = pos + ca.SX([0.0, 0.0, model.sections[j].connector])
        pos = ca.vertcat(*[arc[a] + sum(rot[a][b] * local[b] for b in range(3)) for a in range(3)])
        tangent = ca.vertcat(*[sum(rot[a][b] * tangent[b] for b in range(3)) for a in range(3)])
    err = pos - goal_pos
    f = (
        ca.dot(err, err) / built.reach**2
        + 2.0 * weight * (1.0 - ca.dot(tangent, goal_dir))
        + options.regularization * reg / (n * N)
    )
    nlp = {"x": z, "p": p, "f": f, "g": ca.vertcat(*g)}
    return nlp, np.array(lbg, dtype=float), np.array(ubg, dtype=float)


# Polishing: a warm start (primal and dual) from a converged point with a tiny
# barrier parameter and a tight tolerance. An interior-point method keeps its
# iterates about sqrt(mu / curvature) away from an active bound, which leaves
# goals on the workspace boundary (a fully extended trunk, say) ~0.1 mm short at
# the main tolerance; a polish brings that to ~1e-6 m in a few iterations.
_POLISH_OPTIONS = {
    "tol": 1e-12,
    "max_iter": 30,
    "mu_strategy": "monotone",
    "mu_init": 1e-11,
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-12,
    "warm_start_bound_frac": 1e-12,
    "warm_start_slack_bound_push": 1e-12,
    "warm_start_slack_bound_frac": 1e-12,
    "warm_start_mult_bound_push": 1e-12,
}
# A converged answer between these many tolerances from the goal is polished.
_POLISH_WITHIN = 20.0
_POLISH_ABOVE = 0.1


def _ipopt_options(options: ReachOptions) -> dict:
    return {
        "print_time": False,
        "calc_lam_p": False,
        "calc_lam_x": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "hessian_approximation": "exact",
            "bound_relax_factor": 0.0,
            "constr_viol_tol": 1e-10,
            "tol": options.tol,
            "max_iter": options.max_iter,
            # Measured on the shipped models: the adaptive barrier update with the
            # probing oracle halves the iterations of warm starts (about 5 instead
            # of 13: the monotone update first pushes a start that already
            # solves the problem away from its bounds) and saves 10-20 % cold.
            "mu_strategy": "adaptive",
            "mu_oracle": "probing",
            "fast_step_computation": "yes",
            # The variables and constraints are scaled by hand.
            "nlp_scaling_method": "none",
            **dict(options.ipopt_options),
        },
    }


def _solver(nlp: dict, options: ReachOptions) -> tuple:
    """The main IPOPT solver and the polishing one, compiled to C when asked and possible."""
    opts = _ipopt_options(options)
    polish = {**opts, "ipopt": {**opts["ipopt"], **_POLISH_OPTIONS}}
    plain = ca.nlpsol("reach", "ipopt", nlp, {**opts, "expand": True})
    plain_polish = ca.nlpsol("reach_polish", "ipopt", nlp, {**polish, "expand": True})
    use_jit = options.jit
    if use_jit is None:
        use_jit = _compiler() is not None
    if not use_jit:
        return plain, plain_polish
    try:
        return _compiled(plain, (opts, polish))
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        log.warning("reach: could not compile the NLP (%s); using the CasADi virtual machine", exc)
        return plain, plain_polish


_NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
_JIT_FLAGS = "-O1"


def _compiler() -> str | None:
    for name in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _compiled(plain, all_opts: tuple[dict, ...]) -> tuple:
    """Compile the NLP functions of ``plain`` to C in a temporary directory; one solver per options dict."""
    compiler = _compiler()
    if compiler is None:
        raise OSError("no C compiler found (set CC)")
    with tempfile.TemporaryDirectory(prefix="continuum-reach-") as tmp:
        gen = ca.CodeGenerator("reach_nlp.c", {"with_header": False})
        gen.add(plain.oracle())
        for name in _NLP_FUNCTIONS:
            gen.add(plain.get_function(name))
        gen.generate(tmp + os.sep)
        lib = os.path.join(tmp, "reach_nlp.so")
        subprocess.run(
            [compiler, _JIT_FLAGS, "-shared", "-fPIC", os.path.join(tmp, "reach_nlp.c"), "-o", lib, "-lm"],
            check=True,
            capture_output=True,
            timeout=300,
        )
        # The library is loaded (dlopen) here, so the directory can go afterwards.
        solvers = tuple(ca.nlpsol(f"reach_{i}", "ipopt", lib, opts) for i, opts in enumerate(all_opts))
    return solvers


# ---------------------------------------------------------------------------
# numpy helpers
# ---------------------------------------------------------------------------


def _violations(model: RobotModel, config: np.ndarray, tolerance: float = LIMIT_TOLERANCE) -> list[str]:
    """Every limit ``config`` breaks, from the numpy kinematics (the independent check)."""
    try:
        lengths = section_lengths_from_configs(model, config)
        return limit_violations(model, tangle(model, lengths), tolerance=tolerance)
    except InvalidInputError as exc:
        return [str(exc)]


def _configs_from_lengths(model: RobotModel, lengths: np.ndarray) -> np.ndarray:
    """Configurations (M, n, 3) of per-section lengths (M, n, N); NaN rows where no arc fits."""
    out = np.full((*lengths.shape[:-1], 3), np.nan)
    for j, sec in enumerate(model.sections):
        try:
            out[:, j] = config_from_lengths(sec, lengths[:, j])
        except InvalidInputError:
            for m in range(lengths.shape[0]):
                try:
                    out[m, j] = config_from_lengths(sec, lengths[m, j])
                except InvalidInputError:
                    continue
    return out


def _canonical(config: np.ndarray) -> np.ndarray:
    """kappa >= 0, phi in (-pi, pi], phi = 0 where kappa = 0."""
    config = np.array(config, dtype=float)
    phi = np.where(config[..., 1] > 0, config[..., 2], 0.0)
    phi = np.arctan2(np.sin(phi), np.cos(phi))
    config[..., 2] = np.where(phi <= -math.pi, math.pi, phi)
    return config


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _vector3(value, name: str) -> np.ndarray:
    arr = as_finite_array(value, name, last_dims=(3,))
    if arr.shape != (3,):
        raise InvalidInputError(f"{name}: expected 3 numbers (shape (3,)), got shape {arr.shape}")
    return arr


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
