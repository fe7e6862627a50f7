"""One solve of the reach planner: its solves, how their answers are checked, and the verdict.

A :class:`SolveCall` holds what one :meth:`planner.ReachPlanner.solve` (or ``track``) works with -- the
goal, the start, the environment, the deadline and the tally of solves -- and what the planner shares with
every call (:class:`SolveParts`: its solvers, its seeds, its memo). Every answer of a solver is checked with
the numpy kinematics and the environment check (:meth:`SolveCall.candidate`), repaired towards the start
when it breaks a limit (:func:`repair`), and the best one becomes the call's
:class:`planner.reach.ReachResult` (:meth:`SolveCall.verdict`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from planner.clearance import environment_clearance, environment_violations
from planner.deadlines import Deadline
from planner.environment import Environment
from planner.errors import InvalidInputError, readonly_array
from planner.feasibility import limit_report
from planner.kinematics import section_lengths_from_configs
from planner.nlp import (
    FAST_OUT_OF_ITERATIONS,
    MU_COLD,
    ShapeVariables,
    environment_parameters,
    environment_slots,
)
from planner.reach._problem import fast_parameters, reach_parameters
from planner.reach._proof import TipExclusion
from planner.reach._seeds import SeedBank
from planner.reach._solvers import ReachSolvers
from planner.reach._types import ReachResult, ReachStatus
from planner.reach._verify import Candidate
from planner.robot import Robot
from planner.tangle import tangle

log = logging.getLogger("planner.reach")

#: A start whose scaled tip-pose error is below WARM_COST (about a tenth of the reach) starts the fast path
#: with barrier parameter WARM_MU instead of MU_COLD: on the redundant solution set a barrier pulls the
#: answer towards the middle of the limits, and only a barrier far below the least-motion term keeps the
#: answer of a start already near the goal near the start.
WARM_COST = 1e-2
WARM_MU = 1e-12
#: The best fast solve that ran out of iterations is run on once from where it stopped, for this many times its
#: own iterations (``ReachOptions.fast_max_iter``), before IPOPT is asked: the fast path's iteration counts
#: have a long tail (on air-octor pose goals from the straight pose 6 % need more than 200 of them), and a
#: solve stopped at 60 was most often still converging.
RESUME_FACTOR = 7


def barrier_from(candidate: Candidate) -> float:
    """The barrier parameter a fast solve from ``candidate`` starts with (WARM_MU near the goal)."""
    return WARM_MU if candidate.cost < WARM_COST else MU_COLD


#: Re-solves with the NLP's pad raised when the dense numpy check finds the trunk between samples too close.
PAD_ROUNDS = 3


class Memo:
    """What a planner remembers from one call for the next.

    Attributes
    ----------
    last : ReachResult or None
        The answer built last (:meth:`planner.ReachPlanner.track` takes the checked data of an answer that is
        this one).
    """

    def __init__(self):
        self.last: ReachResult | None = None
        self._clearance = None  # ((environment, start z), clearance) of the last start checked

    def clearance(self, key) -> float | None:
        """The clearance remembered for ``key`` (an environment and a start), else ``None``."""
        found = self._clearance  # (read once: other threads solve too)
        return found[1] if found is not None and found[0] == key else None

    def remember_clearance(self, key, clearance: float) -> None:
        """Remember ``clearance`` for ``key`` (in place of whatever was remembered)."""
        self._clearance = (key, clearance)


@dataclass(frozen=True, eq=False)
class SolveParts:
    """What every call of one planner shares.

    Attributes
    ----------
    robot : Robot
    solvers : ReachSolvers
    seeds : SeedBank
    memo : Memo
    """

    robot: Robot
    solvers: ReachSolvers
    seeds: SeedBank
    memo: Memo

    @property
    def variables(self) -> ShapeVariables:
        """The NLP's variables."""
        return self.solvers.variables


class SolveCall:
    """One :meth:`planner.ReachPlanner.solve`: its solver, parameters and environment, how answers are
    checked, and the tally of solves.

    Parameters
    ----------
    parts : SolveParts
        The planner's.
    environment : Environment
        What the trunk keeps clear of in this call.
    goal : TipGoal
    start_lengths : ndarray, shape (n, N)
        The start's section lengths (the anchor of the least-motion term).
    start_z : ndarray
        The start in solver coordinates.
    deadline : float, optional
        An instant on :func:`time.monotonic` (s).
    """

    def __init__(self, parts: SolveParts, environment: Environment, goal, start_lengths, start_z, deadline=None):
        self.parts, self.environment, self.goal, self.start_z = parts, environment, goal, start_z
        self.robot, self.solvers = parts.robot, parts.solvers
        self.budget = Deadline(deadline)
        self.slots = environment_slots(environment)  # (its solver is built on first need: most calls need none)
        self.params = reach_parameters(goal, start_lengths)
        self.fast_params = None if self.solvers.fast is None else fast_parameters(goal, start_lengths, self.params)
        self._start = None
        self._start_pending = False
        self.start_reached = False
        self.start_mu = MU_COLD
        self.unfinished: tuple[Candidate, np.ndarray] | None = None  # (the best fast answer out of iterations)
        self.extra_solves = 0
        self.iterations = self.attempts = 0
        self.converged_any = False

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
            memo = self.parts.memo
            cached = memo.clearance(key)
            if cached is not None:
                self._start = dataclasses.replace(self._start, clearance=cached)
            else:
                self._start = self.with_clearance(self._start)
                memo.remember_clearance(key, self._start.clearance)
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

    # -- solves ---------------------------------------------------------------

    def solve(self, z0, warm=None):
        """A solve of the reach NLP without environment rows (compiled, fast)."""
        return self.solvers.base.solve(z0, self.params, warm=warm, deadline=self.deadline)

    def solve_fast(self, z0, mu: float = MU_COLD, *, far: bool = False):
        """The fast path from ``z0`` (:meth:`ReachSolvers.solve_fast`)."""
        return self.solvers.solve_fast(z0, self.fast_params, mu, far=far)

    def solve_clear(self, z0, pad: float = 0.0):
        """A solve of the NLP that keeps the trunk clear of the environment, its samples ``pad`` (m) farther."""
        # (the environment's parameters are formed here: most calls are answered by the first solve)
        params = np.concatenate([self.params, environment_parameters(self.environment, *self.slots)])
        params[-2:] = pad  # the mount's pad and the obstacles'
        solver, _ = self.solvers.solver_for(self.environment)
        return solver.solve(z0, params, deadline=self.deadline)

    # -- checked answers ------------------------------------------------------

    def with_clearance(self, candidate: Candidate) -> Candidate:
        """``candidate`` with its clearance of the call's environment (unchanged when there is nothing to keep
        clear of)."""
        if self.slots is None:
            return candidate
        clearance = float(environment_clearance(self.robot, self.environment, candidate.config))
        return dataclasses.replace(candidate, clearance=clearance)

    def evaluate(self, z, converged, stopped=False) -> Candidate | None:
        """Check a solver answer against every limit (repaired toward the start if it breaks one, unless the
        solve was ``stopped`` at its deadline: no time is left) and the environment; ``None`` when neither it
        nor its repair keeps the limits."""
        robot, v = self.robot, self.parts.variables
        candidate = Candidate.evaluate(robot, v.to_config(z), self.goal, converged)
        if candidate is None and not stopped:
            repaired = repair(robot, v, z, self.start_z)
            if repaired is not None:
                candidate = Candidate.evaluate(robot, repaired, self.goal, converged)
        return None if candidate is None else self.with_clearance(candidate)

    def candidate(self, outcome) -> Candidate:
        """The checked answer of ``outcome``. One that collides is solved again from there with the
        environment's rows, and again with the pad raised where the trunk still dips into an obstacle between
        the NLP's samples (at worst: the start). A fast solve that ran out of iterations is remembered, if its
        answer is the best of those so far, as :attr:`unfinished` for :meth:`resume`."""
        self.extra_solves = 0
        solver = "fast" if outcome.status.startswith("Fast") else "ipopt"
        candidate = self.evaluate(outcome.z, outcome.converged, outcome.stopped)
        if candidate is not None:
            candidate = dataclasses.replace(candidate, solver=solver)
            if outcome.status == FAST_OUT_OF_ITERATIONS and (
                self.unfinished is None or candidate.better_than(self.unfinished[0])
            ):
                self.unfinished = (candidate, outcome.z)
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

    # -- the flow -------------------------------------------------------------

    def attempt(self, best: Candidate | None, z0, *, fast: bool, mu=MU_COLD, far=False) -> Candidate:
        """One solve from ``z0``; the better of its checked answer and ``best``."""
        outcome = self.solve_fast(z0, mu, far=far) if fast else self.solve(z0)
        candidate = self.candidate(outcome)
        self.tally(outcome)
        log_attempt(self.attempts, outcome, candidate)
        return candidate if candidate.better_than(best) else best

    def resume(self, best: Candidate) -> Candidate:
        """The best fast solve that ran out of iterations (if any), run on from where it stopped for
        :data:`RESUME_FACTOR` times its iterations; the better of its checked answer and ``best``."""
        if self.unfinished is None:
            return best
        candidate, z = self.unfinished
        self.unfinished = None
        iterations = RESUME_FACTOR * self.solvers.fast.max_iter
        outcome = self.solvers.solve_fast(z, self.fast_params, barrier_from(candidate), max_iter=iterations)
        resumed = self.candidate(outcome)
        self.tally(outcome)
        log_attempt(self.attempts, outcome, resumed)
        return resumed if resumed.better_than(best) else best

    def search(self, best: Candidate, *, fast: bool, from_start=True) -> Candidate:
        """Solve from the start and the fallback seeds (fast path or IPOPT) until one reaches the goal."""
        goal, polished = self.goal, False
        seeds = self.parts.seeds.seeds(goal, self.start_z, from_start=from_start)
        while not best.done and (z0 := seeds.next()) is not None and not self.expired():
            mu = self.start_mu if z0 is self.start_z else MU_COLD
            outcome = self.solve_fast(z0, mu) if fast else self.solve(z0)
            seeds.visit(outcome.z)
            candidate = self.candidate(outcome)
            self.tally(outcome)
            log_attempt(self.attempts, outcome, candidate)
            polish_it = outcome.multipliers is not None and not polished and candidate.worth_polishing(goal)
            if polish_it and not self.expired():
                polished = True
                polish = self.solve(outcome.z, warm=outcome.multipliers)
                refined = self.candidate(polish)
                self.tally(polish)
                log_attempt(self.attempts, polish, refined)
                if refined.better_than(candidate):
                    candidate = dataclasses.replace(refined, converged=True)
            if candidate.better_than(best):
                best = candidate
        return best

    def verdict(self, best: Candidate, t_begin: float) -> ReachResult:
        """The call's answer with ``best`` (``t_begin``: its start on :func:`time.perf_counter`)."""
        if best.done:
            status = ReachStatus.SOLVED
        elif self.abandoned:
            status = ReachStatus.TIMEOUT
        elif not best.clear:
            status = ReachStatus.FAILED
        elif self.converged_any:
            status = ReachStatus.UNREACHABLE
        else:
            status = ReachStatus.FAILED
        return self.result(best, status, t_begin)

    def out_of_reach(self, verdict, t_begin: float, best: Candidate) -> ReachResult:
        """A goal the reachability map proves out of reach (``verdict``): the closest shape from one solve
        started at the map's nearest sample (the fast path, and IPOPT when the fast path does not converge)."""
        z0 = self.parts.variables.to_z(verdict.nearest_config)
        converged = self.converged_any
        for fast in (True, False) if self.solvers.fast is not None else (False,):
            if self.expired():
                break
            self.converged_any = False
            best = self.attempt(best, z0, fast=fast, far=True)
            if self.converged_any:
                break
        self.converged_any |= converged
        status = ReachStatus.UNREACHABLE if best.clear else ReachStatus.FAILED
        result = self.result(best, status, t_begin)
        bound = verdict.lower_bound
        proof = f"; proved: every feasible tip is at least {bound * 1e3:.1f} mm from the goal"
        if self.abandoned:
            proof += " (the deadline cut the search for the closest shape short)"
        return dataclasses.replace(result, message=result.message + proof)

    def proved(self, proof: TipExclusion, t_begin: float, best: Candidate | None = None) -> ReachResult:
        """A goal proved out of reach without a solve (:func:`planner.reach.unreachable_tip`): ``"unreachable"``
        with ``best`` (the one warm solve's answer of :meth:`planner.ReachPlanner.track`), else the start."""
        best = self.start if best is None else best
        result = self.result(best, ReachStatus.UNREACHABLE, t_begin)
        shape = "the start" if best.solver == "start" else "the closest clear shape one warm solve found"
        return dataclasses.replace(result, message=f"{proof.message}; the shape returned is {shape}")

    def result(self, best: Candidate, status, t_begin: float) -> ReachResult:
        """The answer with ``best`` and ``status`` and the call's tally (remembered as the planner's
        :attr:`Memo.last`)."""
        elapsed = time.perf_counter() - t_begin
        result = reach_result(self.robot, best, status, elapsed, self.iterations, self.attempts, self.environment)
        self.parts.memo.last = result
        return result


def log_attempt(attempt: int, outcome, candidate: Candidate) -> None:
    """Log one solve at debug level."""
    log.debug(
        "solve %d %s after %d iterations, position error %.3g m",
        attempt,
        outcome.status,
        outcome.iterations,
        candidate.position_error,
    )


def repair(robot, v: ShapeVariables, z, start_z) -> np.ndarray | None:
    """Feasible point on the segment from the (feasible) start to ``z``, as close to ``z`` as bisection finds.

    ``None`` when no point but the start itself is strictly feasible.
    """
    log.info("solver point breaks a limit; repairing by bisection towards the start")
    lo, hi = 0.0, 1.0
    best = None
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        config = v.to_config(start_z + mid * (z - start_z))
        try:
            lengths = section_lengths_from_configs(robot, config)
            ok = bool(limit_report(robot, lengths, tangle(robot, lengths), tolerance=0.0).ok)
        except InvalidInputError:
            ok = False
        if ok:
            lo, best = mid, config
        else:
            hi = mid
    return best


def reach_result(robot, best: Candidate, status, elapsed, iterations, attempts, environment) -> ReachResult:
    """The :class:`ReachResult` of ``best`` with ``status``, and the message that says what happened."""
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
        problems = "; ".join(environment_violations(robot, environment, best.config))
        message = f"no shape clear of the environment found in {attempts} solve(s); the start collides: {problems}"
    else:
        message = f"no solve converged in {attempts} seed(s); returning the best feasible configuration found"
    return ReachResult(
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
