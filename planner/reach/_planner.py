"""The reach planner: build once per robot, solve often."""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np

from planner.arcs import chain_frames
from planner.clearance import check_base_clear, environment_clearance, environment_violations, near_environment
from planner.deadlines import Deadline, check_deadline
from planner.environment import Environment
from planner.errors import InvalidInputError, check_shape, readonly_array
from planner.feasibility import limit_report
from planner.kinematics import check_config, configs_from_section_lengths, section_lengths_from_configs, tip_transform
from planner.nlp import (
    MU_COLD,
    POLISH_OPTIONS,
    FastSolver,
    ShapeSolver,
    canonical_config,
    environment_parameters,
    environment_slots,
    ipopt_options,
    layout_of,
)
from planner.reach._problem import fast_parameters, reach_least_squares, reach_parameters, reach_problem
from planner.reach._proof import TipExclusion, unreachable_tip
from planner.reach._seeds import Seeds, SeedTable
from planner.reach._types import ReachOptions, ReachResult, ReachStatus, TipGoal, check_goal_range
from planner.reach._verify import Candidate, lengths_and_cables
from planner.robot import as_robot
from planner.tangle import tangle
from planner.tolerances import LENGTH_TOLERANCE
from planner.workspace import ReachabilityMap

log = logging.getLogger("planner.reach")

#: Re-solves with the NLP's pad raised when the dense numpy check finds the trunk between samples too close.
PAD_ROUNDS = 3
#: A start whose scaled tip-pose error is below WARM_COST (about a tenth of the reach) starts the fast path
#: with barrier parameter WARM_MU instead of MU_COLD: on the redundant solution set a barrier pulls the
#: answer towards the middle of the limits, and only a barrier far below the least-motion term keeps the
#: answer of a start already near the goal near the start.
WARM_COST = 1e-2
WARM_MU = 1e-12
#: Fast-path iterations for a goal proved out of reach (Newton steps; typically 60-110).
FAR_ITERATIONS = 200
#: A start on a limit is moved this far (and then farther) towards the interior anchor for the fast path.
_INWARD = (1e-6, 1e-3, 0.1, 0.5, 1.0)


def default_environment(robot) -> Environment:
    """The environment a planner of ``robot`` uses unless told otherwise: its model's, else the base plane."""
    model_env = robot.model.environment
    return Environment() if model_env is None else model_env


def check_environment(environment) -> Environment:
    """``environment`` if it is a :class:`planner.Environment`; refuse anything else."""
    if not isinstance(environment, Environment):
        raise InvalidInputError(
            f"environment: expected a planner.Environment (Environment.none() for nothing), "
            f"got {type(environment).__name__}"
        )
    return environment


class ReachPlanner:
    """Reach planner for one robot; build once, call :meth:`solve` often.

    Parameters
    ----------
    robot : Robot or RobotModel
    environment : Environment, optional
        What the trunk keeps clear of (default: the model's ``[environment]``, else the base plane as
        mount and no obstacles; :meth:`planner.Environment.none` for nothing). :meth:`solve` may
        replace it per call.
    **options
        Fields of :class:`ReachOptions`.

    Raises
    ------
    InvalidInputError
        On an unknown or invalid option, or a model whose limits admit no shape
        (see :class:`planner.Robot`).

    Notes
    -----
    The planner owns its compiled CasADi/IPOPT solver and its compiled fast path
    (built in the constructor, the two compilers side by side: about 1.7-3 s for
    the shipped models; loaded from the compiled-code cache instead when built
    before for the same code, :func:`planner.nlp.cache_directory`) and its seed table. IPOPT
    calls are serialised with a lock and the fast path keeps its work on the C
    stack, so one planner may be used from several threads; it stays usable after
    any exception.
    """

    def __init__(self, robot, environment: Environment | None = None, **options):
        robot = as_robot(robot)
        try:
            self.options = ReachOptions(**options)
        except TypeError as exc:
            known = ", ".join(f.name for f in dataclasses.fields(ReachOptions))
            raise InvalidInputError(f"options: {exc}; known options: {known}") from None
        t0 = time.perf_counter()
        self.robot = robot
        self.environment = default_environment(robot) if environment is None else check_environment(environment)
        check_base_clear(robot, self.environment)
        # the solvers by obstacle slots: None (no environment rows, compiled) now, and the default
        # environment's (not compiled: its rows make compilation take minutes) now too; others on first need
        self._solvers: dict = {}
        self._fast = None
        if self.options.fast:  # its compiler runs while the IPOPT solvers are built
            self._fast = FastSolver(
                reach_least_squares(robot, self.options),
                max_iter=self.options.fast_max_iter,
                jit=self.options.jit,
                name=f"fast_{layout_of(robot).name}",
            )
        problem = reach_problem(robot, self.options)
        self._v = problem.variables
        self._solvers[None] = self._build_solver(problem, self.options.jit, None)
        self.solver_for(near_environment(robot, self.environment))
        self._anchor = self._v.to_z(robot.straight_config)
        self._table = SeedTable.sample(self._v, self.options.table_size)
        self._straight_lengths = robot.straight_lengths
        self._straight_cables = robot.straight_cables
        straight_T = tip_transform(robot, robot.straight_config)
        self._straight_tip = (straight_T[:3, 3], straight_T[:3, 2])
        self._last: ReachResult | None = None  # the answer returned last (track() takes its checked data)
        self._clearance_cache = None  # ((environment, start z), clearance) of the last start checked
        self._reach_map = ReachabilityMap.build(robot) if self.options.reachability else None
        if self._fast is not None:
            self._fast.wait()
        log.info(
            "built the %s reach planner (%d variables, %d constraints%s%s) in %.2f s",
            robot.name,
            3 * robot.n_sections,
            len(problem.constraints),
            ", compiled" if self._solvers[None].compiled else "",
            "; fast path " + ("compiled" if self._fast.compiled else "interpreted") if self._fast else "",
            time.perf_counter() - t0,
        )

    @property
    def variables(self):
        """The NLP's :class:`planner.nlp.ShapeVariables` (scaling, bounds, coordinates)."""
        return self._v

    def solve(
        self,
        goal,
        start=None,
        *,
        start_lengths=None,
        environment: Environment | None = None,
        deadline: float | None = None,
    ) -> ReachResult:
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
        environment : Environment, optional
            Keep clear of this instead of the planner's environment (for this call only).
        deadline : float, optional
            An instant on :func:`time.monotonic` (s) at which the call abandons its work: an IPOPT run is
            stopped between two iterations, no further solve is started, and a goal not reached by then is
            answered ``"timeout"`` with the best feasible shape seen (at worst the start). A deadline
            already past is answered at once (unless the start reaches the goal). Default: the planner's
            ``time_budget`` from now, else none.

        Returns
        -------
        result : ReachResult
            Whatever the status, its configuration keeps every limit; unless the
            status is ``"failed"`` it keeps clear of the environment (checked with
            numpy, :func:`planner.environment_clearance`), and a goal that cannot be reached
            clear of it is ``"unreachable"`` with the closest clear shape. A goal
            proved out of reach without a solve -- under the mount plane, or
            inside an obstacle grown by the trunk radius and its margin, by more
            than the goal's tolerance (:func:`planner.reach.unreachable_tip`) --
            is ``"unreachable"`` at once with the start (``attempts == 0``; the
            message states the proof), unless the start itself collides (then
            the search for a clear shape runs as for any goal). ``"timeout"``:
            the deadline passed first.

        Raises
        ------
        InvalidInputError
            On a bad goal (including one more than ten times the robot's reach
            from the base: a unit or frame slip; the message says in which unit,
            centimetres or millimetres, it would be within reach), a bad start,
            or a start that breaks the limits.
        """
        t_begin = time.perf_counter()
        call = self._prepare(goal, start, start_lengths, environment, deadline)
        if call.start_reached and call.start.done:
            return self._verdict(call, call.start, t_begin)
        if call.expired():
            return self._verdict(call, call.start, t_begin)
        proof = unreachable_tip(self.robot, call.environment, call.goal.position, call.goal.position_tolerance)
        if proof is not None and call.start.clear:  # (a start that collides: the search for a clear shape)
            return self._proved(call, proof, t_begin)
        from_start = True
        beyond = math.hypot(*call.goal.position) > self.robot.reach + call.goal.position_tolerance
        if self._fast is not None and not beyond:  # most goals: one fast solve, no more
            best = self._attempt(call, None, call.start_z, fast=True, mu=call.start_mu)
            if best.done:  # (the start's own clearance is never needed)
                return self._verdict(call, best, t_begin)
            best = best if best.better_than(call.start) else call.start
            from_start = False
        else:
            best = call.start
        if self._reach_map is not None:
            verdict = self._reach_map.check(call.goal.position, tolerance=call.goal.position_tolerance)
            if verdict.outside:
                return self._out_of_reach(call, verdict, t_begin, best)
        if self._fast is not None:
            best = self._search(call, best, fast=True, from_start=from_start)
        if not best.done and not call.expired():
            best = self._search(call, best, fast=False)
        return self._verdict(call, best, t_begin)

    def track(
        self, goal, previous, *, environment: Environment | None = None, deadline: float | None = None
    ) -> ReachResult:
        """One tick of a goal that moves a little each tick: a warm fast solve from the previous answer.

        Parameters
        ----------
        goal : TipGoal
        previous : ReachResult or array_like, shape (n_sections, 3)
            The previous tick's answer, or the configuration ``(s, kappa, phi)`` per section the trunk was
            commanded to; the warm start and the anchor of the least-motion term.
        environment, deadline : optional
            As for :meth:`solve`.

        Returns
        -------
        ReachResult
            As :meth:`solve`. One fast solve from ``previous`` with a barrier parameter scaled to how far
            the previous tip is from the goal (a few iterations, tens of microseconds); when it does not
            reach the goal, the tick falls back to the whole of :meth:`solve` from ``previous`` (with the
            same deadline). A goal proved out of reach without a solve (see :meth:`solve`) gets the one
            warm solve and no more: ``"unreachable"`` with its answer when that is clear and closer than
            ``previous`` (a tip driven into the mount slides along it), else ``previous`` when that is clear.

        Raises
        ------
        InvalidInputError
            As :meth:`solve`, or ``previous`` of the wrong type.
        """
        t_begin = time.perf_counter()
        previous_result = previous
        if isinstance(previous, ReachResult):
            previous = previous.config
        elif not isinstance(previous, (np.ndarray, list, tuple)):
            raise InvalidInputError(
                f"previous: expected a ReachResult or a configuration (n_sections, 3), got {type(previous).__name__}"
            )
        if self._fast is None:
            return self.solve(goal, previous, environment=environment, deadline=deadline)
        mine = previous_result if previous_result is self._last else None  # (read once: other threads solve too)
        call = self._prepare(goal, previous, None, environment, deadline, mine=mine)
        if call.start_reached and call.start.done:
            return self._verdict(call, call.start, t_begin)
        if call.expired():
            return self._verdict(call, call.start, t_begin)
        proof = unreachable_tip(self.robot, call.environment, call.goal.position, call.goal.position_tolerance)
        best = self._attempt(call, None, call.start_z, fast=True, mu=call.start_mu)
        if proof is not None and best.clear and best.better_than(call.start):
            return self._proved(call, proof, t_begin, best)
        if proof is not None and call.start.clear:
            return self._proved(call, proof, t_begin)
        if best.done:
            return self._verdict(call, best, t_begin)
        return self.solve(goal, previous, environment=environment, deadline=call.deadline)

    # -- internals ----------------------------------------------------------

    def _could_reach(self, point: np.ndarray) -> bool:
        """Whether the tip could reach ``point`` (m): within the reach, and not proved outside by the map."""
        if math.hypot(*point) > self.robot.reach:
            return False
        return self._reach_map is None or not self._reach_map.check(point).outside

    def _prepare(self, goal, start, start_lengths, environment, deadline, mine: ReachResult | None = None) -> _Call:
        """Check the inputs of a solve and set up its :class:`_Call` (the start checked as a candidate; the
        deadline, or the time budget's from now).

        ``mine``: an answer this planner returned, whose configuration is the start (checked then: its
        lengths, cable lengths and tip are taken from it)."""
        if not isinstance(goal, TipGoal):
            raise InvalidInputError(f"goal: expected a planner.TipGoal, got {type(goal).__name__}")
        robot, v = self.robot, self._v
        check_goal_range(goal, robot.reach, within=self._could_reach)
        deadline = check_deadline(deadline)
        if deadline is None and self.options.time_budget is not None:
            deadline = time.monotonic() + self.options.time_budget
        env = self.environment if environment is None else check_environment(environment)
        env = near_environment(robot, env)
        check_base_clear(robot, env)
        clearance = None
        if mine is not None:
            start_config, start_lengths_arr, start_cables = mine.config, mine.section_lengths, mine.cable_lengths
            tip = (mine.tip_position, mine.tip_direction)
            if environment is None:  # checked against the same environment then
                clearance = mine.clearance
        else:
            start_config, start_lengths_arr, start_cables = self._check_start(start, start_lengths)
            if start is None and start_lengths is None:
                tip = self._straight_tip
            else:
                T = chain_frames(robot.sections, start_config)[-1]
                tip = (T[:3, 3], T[:3, 2])
        call = _Call(self, env, goal, start_lengths_arr, v.to_z(start_config), deadline)
        start_candidate = Candidate.checked(robot, start_config, start_lengths_arr, start_cables, goal, False, tip)
        call.set_start(start_candidate, clearance)
        call.start_mu = WARM_MU if start_candidate.cost < WARM_COST else MU_COLD
        return call

    def _attempt(self, call: _Call, best: Candidate, z0, *, fast: bool, mu=MU_COLD, far=False) -> Candidate:
        """One solve from ``z0``; the better of its checked answer and ``best``."""
        outcome = call.solve_fast(z0, mu, far=far) if fast else call.solve(z0)
        candidate = call.candidate(outcome)
        call.tally(outcome)
        self._log_attempt(call.attempts, outcome, candidate)
        return candidate if candidate.better_than(best) else best

    def _search(self, call: _Call, best: Candidate, *, fast: bool, from_start=True) -> Candidate:
        """Solve from the start and the fallback seeds (fast path or IPOPT) until one reaches the goal."""
        goal, polished = call.goal, False
        options = self.options
        seeds = Seeds(
            self._v, self._table, goal, call.start_z, options.max_seeds, options.seed_spread, from_start=from_start
        )
        while not best.done and (z0 := seeds.next()) is not None and not call.expired():
            mu = call.start_mu if z0 is call.start_z else MU_COLD
            outcome = call.solve_fast(z0, mu) if fast else call.solve(z0)
            seeds.visit(outcome.z)
            candidate = call.candidate(outcome)
            call.tally(outcome)
            self._log_attempt(call.attempts, outcome, candidate)
            polish_it = outcome.multipliers is not None and not polished and candidate.worth_polishing(goal)
            if polish_it and not call.expired():
                polished = True
                polish = call.solve(outcome.z, warm=outcome.multipliers)
                refined = call.candidate(polish)
                call.tally(polish)
                self._log_attempt(call.attempts, polish, refined)
                if refined.better_than(candidate):
                    candidate = dataclasses.replace(refined, converged=True)
            if candidate.better_than(best):
                best = candidate
        return best

    def _verdict(self, call: _Call, best: Candidate, t_begin: float) -> ReachResult:
        if best.done:
            status = ReachStatus.SOLVED
        elif call.abandoned:
            status = ReachStatus.TIMEOUT
        elif not best.clear:
            status = ReachStatus.FAILED
        elif call.converged_any:
            status = ReachStatus.UNREACHABLE
        else:
            status = ReachStatus.FAILED
        elapsed = time.perf_counter() - t_begin
        return self._result(best, status, elapsed, call.iterations, call.attempts, call.environment)

    def _build_solver(self, problem, jit, slots) -> ShapeSolver:
        suffix = "" if slots is None else f"_env_{slots[0]}_{slots[1]}"
        return ShapeSolver(
            problem,
            ipopt_options(self.options.tol, self.options.max_iter, dict(self.options.ipopt_options)),
            polish=POLISH_OPTIONS,
            jit=jit,
            name=f"reach_{self._v.model.layout.name}{suffix}",
        )

    def solver_for(self, environment: Environment) -> tuple[ShapeSolver | None, tuple[int, int] | None]:
        """The solver whose obstacle slots fit ``environment`` (built on first need, without C compilation);
        ``(None, None)`` for an environment with nothing to keep clear of."""
        slots = environment_slots(environment)
        if slots is None:
            return None, None
        if slots not in self._solvers:
            t0 = time.perf_counter()
            self._solvers[slots] = self._build_solver(reach_problem(self.robot, self.options, slots), False, slots)
            log.info("built the reach solver for %s obstacle slots in %.2f s", slots, time.perf_counter() - t0)
        return self._solvers[slots], slots

    def _out_of_reach(self, call, verdict, t_begin, best) -> ReachResult:
        """A goal proved out of reach: the closest shape from one solve started at the map's nearest sample
        (the fast path, and IPOPT when the fast path does not converge)."""
        z0 = self._v.to_z(verdict.nearest_config)
        converged = call.converged_any
        for fast in (True, False) if self._fast is not None else (False,):
            if call.expired():
                break
            call.converged_any = False
            best = self._attempt(call, best, z0, fast=fast, far=True)
            if call.converged_any:
                break
        call.converged_any |= converged
        status = ReachStatus.UNREACHABLE if best.clear else ReachStatus.FAILED
        elapsed = time.perf_counter() - t_begin
        result = self._result(best, status, elapsed, call.iterations, call.attempts, call.environment)
        bound = verdict.lower_bound
        proof = f"; proved: every feasible tip is at least {bound * 1e3:.1f} mm from the goal"
        if call.abandoned:
            proof += " (the deadline cut the search for the closest shape short)"
        return dataclasses.replace(result, message=result.message + proof)

    def _proved(self, call: _Call, proof: TipExclusion, t_begin: float, best: Candidate | None = None) -> ReachResult:
        """A goal proved out of reach without a solve (:func:`unreachable_tip`): ``"unreachable"`` with ``best``
        (the one warm solve's answer of :meth:`track`), else the start."""
        best = call.start if best is None else best
        elapsed = time.perf_counter() - t_begin
        result = self._result(best, ReachStatus.UNREACHABLE, elapsed, call.iterations, call.attempts, call.environment)
        shape = "the start" if best.solver == "start" else "the closest clear shape one warm solve found"
        return dataclasses.replace(result, message=f"{proof.message}; the shape returned is {shape}")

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
        found = lengths_and_cables(robot, config)
        if found is None:
            raise InvalidInputError(
                f"{name}: breaks the limits: a tendon section bends more than 90 deg between guides (kappa s > pi n)"
            )
        lengths, cables = found
        report = limit_report(robot, lengths, cables, tolerance=LENGTH_TOLERANCE)
        if not report.ok:
            raise InvalidInputError(f"{name}: breaks the limits: {'; '.join(report.messages(robot))}")
        return config, lengths, cables

    @staticmethod
    def _log_attempt(attempt: int, outcome, candidate: Candidate) -> None:
        log.debug(
            "solve %d %s after %d iterations, position error %.3g m",
            attempt,
            outcome.status,
            outcome.iterations,
            candidate.position_error,
        )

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

    def _result(self, best: Candidate, status, elapsed, iterations, attempts, environment) -> ReachResult:
        if status == ReachStatus.SOLVED and attempts == 0:
            message = "the start already reaches the goal"
        elif status == ReachStatus.SOLVED:
            message = f"reached the goal in {iterations} iterations ({attempts} seed{'s' * (attempts > 1)})"
        elif status == ReachStatus.UNREACHABLE:
            err = best.position_error
            distance = f"{err * 1e3:.3f} mm" if err < 1 else f"{err:.4g} m"
            where = (
                "within the limits"
                if environment.mount is None and not environment.obstacles
                else ("within the limits and clear of the environment")
            )
            message = f"goal out of reach {where}: the closest feasible tip is {distance} from the goal"
            if best.direction_error is not None:
                message += f", {math.degrees(best.direction_error):.3f} deg off the direction"
        elif status == ReachStatus.TIMEOUT:
            err = best.position_error
            distance = f"{err * 1e3:.3f} mm" if err < 1 else f"{err:.4g} m"
            shape = "the start" if best.solver == "start" else "the best feasible shape seen"
            message = (
                f"abandoned: the deadline passed before the goal was reached ({attempts} solve(s), "
                f"{elapsed * 1e3:.1f} ms); the shape returned, {shape}, is {distance} from the goal"
            )
            if not best.clear:
                message += f" and collides (clearance {best.clearance * 1e3:.1f} mm)"
        elif not best.clear:
            problems = "; ".join(environment_violations(self.robot, environment, best.config))
            message = f"no shape clear of the environment found in {attempts} solve(s); the start collides: {problems}"
        else:
            message = f"no solve converged in {attempts} seed(s); returning the best feasible configuration found"
        result = ReachResult(
            status=status,
            config=readonly_array(best.config),
            section_lengths=readonly_array(best.section_lengths),
            cable_lengths=readonly_array(best.cable_lengths),
            position_error=best.position_error,
            direction_error=best.direction_error,
            tip_position=readonly_array(best.tip_position),
            tip_direction=readonly_array(best.tip_direction),
            solve_time=elapsed,
            iterations=iterations,
            attempts=attempts,
            message=message,
            clearance=best.clearance,
            solver=best.solver,
        )
        self._last = result
        return result


class _Call:
    """One :meth:`ReachPlanner.solve`: its solver, parameters and environment, how answers are checked, and
    the tally of solves."""

    def __init__(self, planner: ReachPlanner, environment: Environment, goal, start_lengths, start_z, deadline=None):
        self.planner, self.environment, self.goal, self.start_z = planner, environment, goal, start_z
        self.budget = Deadline(deadline)
        self.slots = environment_slots(environment)  # (its solver is built on first need: most calls need none)
        self.params = reach_parameters(goal, start_lengths)
        self.fast_params = None if planner._fast is None else fast_parameters(goal, start_lengths, self.params)
        self._start = None
        self._start_pending = False
        self.start_reached = False
        self.start_mu = MU_COLD
        self.extra_solves = 0
        self.iterations = self.attempts = 0
        self.converged_any = False
        if self.slots is not None:
            self.env_params = np.concatenate([self.params, environment_parameters(environment, *self.slots)])

    def set_start(self, candidate: Candidate, clearance: float | None = None) -> None:
        """The start as a candidate; its clearance (``None``: computed on first use of :attr:`start`, which
        most solves never make: their first answer reaches the goal clear of the environment)."""
        if clearance is not None:
            candidate = dataclasses.replace(candidate, clearance=clearance)
        self._start, self._start_pending = candidate, clearance is None
        self.start_reached = candidate.reached

    @property
    def start(self) -> Candidate:
        """The start as a candidate, with its clearance (the planner keeps the last one computed: a robot at
        rest asks for goals from the same start, and a goal answered without a solve needs no other check)."""
        if self._start_pending:
            key = (self.environment, self.start_z.tobytes())
            cached = self.planner._clearance_cache
            if cached is not None and cached[0] == key:
                self._start = dataclasses.replace(self._start, clearance=cached[1])
            else:
                self._start = self.with_clearance(self._start)
                self.planner._clearance_cache = (key, self._start.clearance)
            self._start_pending = False
        return self._start

    @property
    def deadline(self) -> float | None:
        """The call's deadline (s on ``time.monotonic()``) or ``None``."""
        return self.budget.at

    @property
    def abandoned(self) -> bool:
        """Work was left undone because the deadline passed."""
        return self.budget.abandoned

    def expired(self) -> bool:
        """Whether the deadline has passed (the call is then abandoned)."""
        return self.budget.expired()

    def tally(self, outcome) -> None:
        """Count a solve (and the environment re-solves its candidate needed)."""
        self.attempts += 1 + self.extra_solves
        self.iterations += outcome.iterations
        self.converged_any |= outcome.converged
        self.budget.note(outcome)

    def solve(self, z0, warm=None):
        """A solve of the reach NLP without environment rows (compiled, fast)."""
        return self.planner._solvers[None].solve(z0, self.params, warm=warm, deadline=self.deadline)

    def solve_fast(self, z0, mu: float = MU_COLD, *, far: bool = False):
        """The fast path from ``z0``; a start on a limit (the fast path needs one strictly inside) is moved
        towards the planner's interior anchor first. ``far``: a goal proved out of reach (Newton steps, more
        iterations: the residual stays large)."""
        fast, anchor = self.planner._fast, self.planner._anchor
        z0 = np.clip(np.asarray(z0, dtype=float), self.planner.variables.lbx, self.planner.variables.ubx)
        kwargs = {"exact": True, "max_iter": FAR_ITERATIONS} if far else {}
        outcome = fast.solve(z0, self.fast_params, mu, **kwargs)
        for inward in _INWARD:
            if outcome.status != "Fast_Infeasible_Start":
                break
            outcome = fast.solve(z0 + inward * (anchor - z0), self.fast_params, MU_COLD, **kwargs)
        return outcome

    def solve_clear(self, z0, pad: float = 0.0):
        """A solve of the NLP that keeps the trunk clear of the environment, its samples ``pad`` (m) farther."""
        params = self.env_params.copy()
        params[-2:] = pad  # the mount's pad and the obstacles'
        solver, _ = self.planner.solver_for(self.environment)
        return solver.solve(z0, params, deadline=self.deadline)

    def with_clearance(self, candidate: Candidate) -> Candidate:
        if self.slots is None:
            return candidate
        clearance = float(environment_clearance(self.planner.robot, self.environment, candidate.config))
        return dataclasses.replace(candidate, clearance=clearance)

    def evaluate(self, z, converged, stopped=False) -> Candidate | None:
        """Check a solver answer against every limit (repaired toward the start if it breaks one, unless the
        solve was ``stopped`` at its deadline: no time is left) and the environment; ``None`` when neither it
        nor its repair keeps the limits."""
        planner = self.planner
        candidate = Candidate.evaluate(planner.robot, planner.variables.to_config(z), self.goal, converged)
        if candidate is None and not stopped:
            repaired = planner._repair(z, self.start_z)
            if repaired is not None:
                candidate = Candidate.evaluate(planner.robot, repaired, self.goal, converged)
        return None if candidate is None else self.with_clearance(candidate)

    def candidate(self, outcome) -> Candidate:
        """The checked answer of ``outcome``. One that collides is solved again from there with the
        environment's rows, and again with the pad raised where the trunk still dips into an obstacle between
        the NLP's samples (at worst: the start)."""
        self.extra_solves = 0
        solver = "fast" if outcome.status.startswith("Fast") else "ipopt"
        candidate = self.evaluate(outcome.z, outcome.converged, outcome.stopped)
        if candidate is not None:
            candidate = dataclasses.replace(candidate, solver=solver)
        if candidate is None or candidate.clear or self.slots is None:
            return self.start if candidate is None else candidate
        z, pad = outcome.z, 0.0
        for round_ in range(1 + PAD_ROUNDS):
            if self.expired():
                break
            if round_:
                pad += -candidate.clearance + 2e-4
                log.debug(
                    "trunk %.2f mm inside an obstacle between samples; pad %.2f mm",
                    -candidate.clearance * 1e3,
                    pad * 1e3,
                )
            again = self.solve_clear(z, pad)
            self.extra_solves += 1
            self.budget.note(again)
            found = self.evaluate(again.z, again.converged, again.stopped)
            if found is None:
                break
            candidate, z = dataclasses.replace(found, solver="ipopt"), again.z
            if candidate.clear:
                return candidate
        return self.start


def plan_reach(robot, goal: TipGoal, start=None, *, start_lengths=None, **options) -> ReachResult:
    """One-shot convenience: ``ReachPlanner(robot, **options).solve(goal, start)``.

    Builds the planner (and its solver) on every call: for repeated solves, keep
    a :class:`ReachPlanner`. Without ``jit`` in ``options`` the NLP is not
    compiled (compilation pays off only over many solves).
    """
    options.setdefault("jit", False)
    return ReachPlanner(robot, **options).solve(goal, start, start_lengths=start_lengths)
