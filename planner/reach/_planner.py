"""The reach planner: build once per robot, solve often."""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np

from planner.errors import InvalidInputError, check_shape
from planner.feasibility import config_violations, limit_report
from planner.kinematics import check_config, configs_from_section_lengths, section_lengths_from_configs
from planner.nlp import POLISH_OPTIONS, ShapeSolver, canonical_config, ipopt_options
from planner.reach._problem import reach_parameters, reach_problem
from planner.reach._seeds import Seeds, SeedTable
from planner.reach._types import ReachOptions, ReachResult, ReachStatus, TipGoal, check_goal_range
from planner.reach._verify import Candidate
from planner.robot import as_robot
from planner.tangle import tangle
from planner.workspace import ReachabilityMap

log = logging.getLogger("planner.reach")


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class ReachPlanner:
    """Reach planner for one robot; build once, call :meth:`solve` often.

    Parameters
    ----------
    robot : Robot or RobotModel
    **options
        Fields of :class:`ReachOptions`.

    Raises
    ------
    InvalidInputError
        On an unknown or invalid option, or a model whose limits admit no shape
        (see :class:`planner.Robot`).

    Notes
    -----
    The planner owns its compiled CasADi/IPOPT solver (built in the constructor:
    about 1-2.5 s with C compilation, 0.1-0.3 s without) and its seed table.
    Calls are serialised with a lock, so one planner may be used from several
    threads; it stays usable after any exception.
    """

    def __init__(self, robot, **options):
        robot = as_robot(robot)
        try:
            self.options = ReachOptions(**options)
        except TypeError as exc:
            known = ", ".join(f.name for f in dataclasses.fields(ReachOptions))
            raise InvalidInputError(f"options: {exc}; known options: {known}") from None
        t0 = time.perf_counter()
        self.robot = robot
        problem = reach_problem(robot, self.options)
        self._v = problem.variables
        self._solver = ShapeSolver(
            problem,
            ipopt_options(self.options.tol, self.options.max_iter, dict(self.options.ipopt_options)),
            polish=POLISH_OPTIONS,
            jit=self.options.jit,
            name=f"reach_{robot.name.replace('-', '_').replace('.', '_')}",
        )
        self._table = SeedTable.sample(self._v, self.options.table_size)
        self._straight_lengths = robot.straight_lengths
        self._straight_cables = robot.straight_cables
        self._reach_map = ReachabilityMap.build(robot) if self.options.reachability else None
        log.info(
            "built the %s reach planner (%d variables, %d constraints%s) in %.2f s",
            robot.name,
            3 * robot.n_sections,
            len(problem.constraints),
            ", compiled" if self._solver.compiled else "",
            time.perf_counter() - t0,
        )

    @property
    def variables(self):
        """The NLP's :class:`planner.nlp.ShapeVariables` (scaling, bounds, coordinates)."""
        return self._v

    def solve(self, goal, start=None, *, start_lengths=None) -> ReachResult:
        """Find a configuration whose tip reaches ``goal``.

        Parameters
        ----------
        goal : TipGoal
        start : array_like, shape (n_sections, 3), optional
            Current configuration ``(s, kappa, phi)`` per section: the first
            initial guess and the anchor of the least-motion term. Default: the
            straight mid-length pose.
        start_lengths : array_like, shape (n_sections, N), optional
            The start given instead as untangled per-section lengths (m), for
            example :func:`planner.untangle` of the measured cable lengths.

        Returns
        -------
        result : ReachResult
            Whatever the status, its configuration keeps every limit.

        Raises
        ------
        InvalidInputError
            On a bad goal (including one more than ten times the robot's reach
            from the base: a unit or frame slip), a bad start, or a start that
            breaks the limits.
        """
        t_begin = time.perf_counter()
        if not isinstance(goal, TipGoal):
            raise InvalidInputError(f"goal: expected a planner.TipGoal, got {type(goal).__name__}")
        robot, v = self.robot, self._v
        check_goal_range(goal, robot.reach)
        start_config, start_lengths_arr, start_cables = self._check_start(start, start_lengths)
        params = reach_parameters(goal, start_lengths_arr)
        start_z = v.to_z(start_config)
        start_candidate = Candidate.checked(robot, start_config, start_lengths_arr, start_cables, goal, False)
        if self._reach_map is not None:
            verdict = self._reach_map.check(goal.position, tolerance=goal.position_tolerance)
            if verdict.outside:
                return self._out_of_reach(goal, verdict, params, start_z, start_candidate, t_begin)
        best = start_candidate
        iterations = attempts = 0
        converged_any = polished = False
        seeds = Seeds(v, self._table, goal, start_z, self.options.max_seeds, self.options.seed_spread)
        while not best.reached and (z0 := seeds.next()) is not None:
            outcome = self._solver.solve(z0, params)
            seeds.visit(outcome.z)
            attempts += 1
            iterations += outcome.iterations
            candidate = self._candidate(outcome.z, start_z, start_candidate, goal, outcome.converged)
            self._log_attempt(attempts, outcome, candidate)
            if outcome.converged and not polished and candidate.worth_polishing(goal):
                polished = True
                polish = self._solver.solve(outcome.z, params, warm=outcome.multipliers)
                attempts += 1
                iterations += polish.iterations
                refined = self._candidate(polish.z, start_z, start_candidate, goal, polish.converged)
                self._log_attempt(attempts, polish, refined)
                if refined.better_than(candidate):
                    candidate = dataclasses.replace(refined, converged=True)
            if candidate.better_than(best):
                best = candidate
            converged_any |= outcome.converged
            budget = self.options.time_budget
            if budget is not None and time.perf_counter() - t_begin > budget:
                log.debug("time budget spent after %d attempts", attempts)
                break
        if best.reached:
            status = ReachStatus.SOLVED
        elif converged_any:
            status = ReachStatus.UNREACHABLE
        else:
            status = ReachStatus.FAILED
        return self._result(best, status, time.perf_counter() - t_begin, iterations, attempts)

    # -- internals ----------------------------------------------------------

    def _out_of_reach(self, goal, verdict, params, start_z, start_candidate, t_begin) -> ReachResult:
        """A goal proved out of reach: the closest shape from one solve started at the map's nearest sample."""
        outcome = self._solver.solve(self._v.to_z(verdict.nearest_config), params)
        candidate = self._candidate(outcome.z, start_z, start_candidate, goal, outcome.converged)
        self._log_attempt(1, outcome, candidate)
        best = candidate if candidate.better_than(start_candidate) else start_candidate
        result = self._result(best, ReachStatus.UNREACHABLE, time.perf_counter() - t_begin, outcome.iterations, 1)
        bound = verdict.lower_bound
        proof = f"; proved: every feasible tip is at least {bound * 1e3:.1f} mm from the goal"
        return dataclasses.replace(result, message=result.message + proof)

    def _check_start(self, start, start_lengths) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Validated start configuration (n, 3), its section lengths and its cable lengths (n, N)."""
        robot = self.robot
        if start is not None and start_lengths is not None:
            raise InvalidInputError("start: give start (configuration) or start_lengths, not both")
        if start is None and start_lengths is None:
            return robot.straight_config, self._straight_lengths, self._straight_cables
        if start_lengths is not None:
            lengths = check_shape(start_lengths, "start_lengths", (robot.n_sections, robot.n_cables))
            config = configs_from_section_lengths(robot, lengths)
            name = "start_lengths"
        else:
            config = check_config(start, robot.n_sections, "start")
            if config.ndim != 2:
                raise InvalidInputError(f"start: expected shape ({robot.n_sections}, 3), got {config.shape}")
            name = "start"
        config = canonical_config(config)
        problems = config_violations(robot, config)
        if problems:
            raise InvalidInputError(f"{name}: breaks the limits: {'; '.join(problems)}")
        lengths = section_lengths_from_configs(robot, config)
        return config, lengths, tangle(robot, lengths)

    @staticmethod
    def _log_attempt(attempt: int, outcome, candidate: Candidate) -> None:
        log.debug(
            "solve %d %s after %d iterations, position error %.3g m",
            attempt,
            outcome.status,
            outcome.iterations,
            candidate.position_error,
        )

    def _candidate(self, z, start_z, start_candidate, goal, converged) -> Candidate:
        """Check a solver answer; repair it if it breaks a limit (at worst: the start)."""
        candidate = Candidate.evaluate(self.robot, self._v.to_config(z), goal, converged)
        if candidate is not None:
            return candidate
        repaired = self._repair(z, start_z)
        if repaired is not None:
            candidate = Candidate.evaluate(self.robot, repaired, goal, converged)
        return candidate if candidate is not None else start_candidate

    def _repair(self, z, start_z) -> np.ndarray | None:
        """Feasible point on the segment from the (feasible) start to ``z``, as close to ``z`` as bisection finds.

        ``None`` when no point but the start itself is strictly feasible.
        """
        log.info("solver point breaks a limit; repairing by bisection towards the start")
        lo, hi = 0.0, 1.0
        best = None
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            config = self._v.to_config(start_z + mid * (z - start_z))
            try:
                lengths = section_lengths_from_configs(self.robot, config)
                ok = bool(limit_report(self.robot, lengths, tangle(self.robot, lengths), tolerance=0.0).ok)
            except InvalidInputError:
                ok = False
            if ok:
                lo, best = mid, config
            else:
                hi = mid
        return best

    def _result(self, best: Candidate, status, elapsed, iterations, attempts) -> ReachResult:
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
        return ReachResult(
            status=status,
            config=_readonly(best.config),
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


def plan_reach(robot, goal: TipGoal, start=None, *, start_lengths=None, **options) -> ReachResult:
    """One-shot convenience: ``ReachPlanner(robot, **options).solve(goal, start)``.

    Builds the planner (and its solver) on every call: for repeated solves, keep
    a :class:`ReachPlanner`. Without ``jit`` in ``options`` the NLP is not
    compiled (compilation pays off only over many solves).
    """
    options.setdefault("jit", False)
    return ReachPlanner(robot, **options).solve(goal, start, start_lengths=start_lengths)
