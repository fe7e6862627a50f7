"""The reach planner: build once per robot, solve often."""

from __future__ import annotations

import dataclasses
import logging
import math
import time

import numpy as np

from planner.arcs import chain_frames
from planner.clearance import check_base_clear, near_environment
from planner.deadlines import check_deadline
from planner.environment import Environment
from planner.errors import InvalidInputError, check_shape
from planner.feasibility import limit_report
from planner.kinematics import check_config, configs_from_section_lengths, tip_transform
from planner.nlp import ShapeSolver, canonical_config
from planner.reach._flow import Memo, SolveCall, SolveParts, barrier_from
from planner.reach._proof import unreachable_tip
from planner.reach._seeds import SeedBank
from planner.reach._solvers import ReachSolvers
from planner.reach._types import ReachOptions, ReachResult, TipGoal, check_goal_range
from planner.reach._verify import Candidate, lengths_and_cables
from planner.robot import as_robot
from planner.tolerances import LENGTH_TOLERANCE

log = logging.getLogger("planner.reach")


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
    (:class:`planner.reach.ReachSolvers`, built in the constructor, the two compilers side by side: about 1.7-3 s for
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
        self._solvers = ReachSolvers(robot, self.options)
        self._fast = self._solvers.fast
        self._v = self._solvers.variables
        self.solver_for(near_environment(robot, self.environment))
        self._seeds = SeedBank.build(robot, self._v, self.options)
        self._memo = Memo()  # the answer returned last (track() takes its checked data), the last start's clearance
        self._parts = SolveParts(robot, self._solvers, self._seeds, self._memo)
        self._straight_lengths = robot.straight_lengths
        self._straight_cables = robot.straight_cables
        straight_T = tip_transform(robot, robot.straight_config)
        self._straight_tip = (straight_T[:3, 3], straight_T[:3, 2])
        self._solvers.wait()
        log.info(
            "built the %s reach planner (%d variables, %d constraints%s%s) in %.2f s",
            robot.name,
            3 * robot.n_sections,
            len(self._solvers.problem.constraints),
            ", compiled" if self._solvers.base.compiled else "",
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
            return call.verdict(call.start, t_begin)
        if call.expired():
            return call.verdict(call.start, t_begin)
        proof = unreachable_tip(self.robot, call.environment, call.goal.position, call.goal.position_tolerance)
        if proof is not None and call.start.clear:  # (a start that collides: the search for a clear shape)
            return call.proved(proof, t_begin)
        from_start = True
        beyond = math.hypot(*call.goal.position) > self.robot.reach + call.goal.position_tolerance
        if self._fast is not None and not beyond:  # most goals: one fast solve, no more
            best = call.attempt(None, call.start_z, fast=True, mu=call.start_mu)
            if best.done:  # (the start's own clearance is never needed)
                return call.verdict(best, t_begin)
            best = best if best.better_than(call.start) else call.start
            from_start = False
        else:
            best = call.start
        verdict = self._seeds.beyond_map(call.goal)
        if verdict is not None:
            return call.out_of_reach(verdict, t_begin, best)
        if self._fast is not None:
            best = call.search(best, fast=True, from_start=from_start)
            if not best.done and not call.expired():
                best = call.resume(best)
        if not best.done and not call.expired():
            best = call.search(best, fast=False)
        return call.verdict(best, t_begin)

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
        mine = previous_result if previous_result is self._memo.last else None  # (read once: other threads solve too)
        call = self._prepare(goal, previous, None, environment, deadline, mine=mine)
        if call.start_reached and call.start.done:
            return call.verdict(call.start, t_begin)
        if call.expired():
            return call.verdict(call.start, t_begin)
        proof = unreachable_tip(self.robot, call.environment, call.goal.position, call.goal.position_tolerance)
        best = call.attempt(None, call.start_z, fast=True, mu=call.start_mu)
        if proof is not None and best.clear and best.better_than(call.start):
            return call.proved(proof, t_begin, best)
        if proof is not None and call.start.clear:
            return call.proved(proof, t_begin)
        if best.done:
            return call.verdict(best, t_begin)
        return self.solve(goal, previous, environment=environment, deadline=call.deadline)

    # -- internals ----------------------------------------------------------

    def _prepare(self, goal, start, start_lengths, environment, deadline, mine: ReachResult | None = None) -> SolveCall:
        """Check the inputs of a solve and set up its :class:`SolveCall` (the start checked as a candidate; the
        deadline, or the time budget's from now).

        ``mine``: an answer this planner returned, whose configuration is the start (checked then: its
        lengths, cable lengths and tip are taken from it)."""
        if not isinstance(goal, TipGoal):
            raise InvalidInputError(f"goal: expected a planner.TipGoal, got {type(goal).__name__}")
        robot, v = self.robot, self._v
        check_goal_range(goal, robot.reach, within=self._seeds.could_reach)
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
        call = SolveCall(self._parts, env, goal, start_lengths_arr, v.to_z(start_config), deadline)
        start_candidate = Candidate.checked(robot, start_config, start_lengths_arr, start_cables, goal, False, tip)
        call.set_start(start_candidate, clearance)
        call.start_mu = barrier_from(start_candidate)
        return call

    def solver_for(self, environment: Environment) -> tuple[ShapeSolver | None, tuple[int, int] | None]:
        """The solver whose obstacle slots fit ``environment`` (built on first need, without C compilation);
        ``(None, None)`` for an environment with nothing to keep clear of."""
        return self._solvers.solver_for(environment)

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


def plan_reach(robot, goal: TipGoal, start=None, *, start_lengths=None, **options) -> ReachResult:
    """One-shot convenience: ``ReachPlanner(robot, **options).solve(goal, start)``.

    Builds the planner (and its solver) on every call: for repeated solves, keep
    a :class:`ReachPlanner`. Without ``jit`` in ``options`` the NLP is not
    compiled (compilation pays off only over many solves).
    """
    options.setdefault("jit", False)
    return ReachPlanner(robot, **options).solve(goal, start, start_lengths=start_lengths)
