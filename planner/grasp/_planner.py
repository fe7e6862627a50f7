"""The grasp planner: wrap the trunk around a cylinder, inside every limit, and plan the approach."""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from planner.clearance import check_base_clear, environment_clearance, least_clearances, near_environment
from planner.deadlines import Deadline, check_deadline
from planner.environment import Environment
from planner.errors import InvalidInputError, check_int, check_number, readonly_array
from planner.feasibility import limit_report
from planner.grasp._geometry import (
    axial_and_radial,
    clearance_of,
    least_clearance_of,
    self_clearance_of,
    wrap_angle_of,
)
from planner.grasp._problem import grasp_parameters, grasp_problem
from planner.grasp._seeds import GraspSeeds
from planner.grasp._types import NO_WRAP_ANGLE, GraspGoal, GraspResult, GraspStatus
from planner.kinematics import configs_from_section_lengths, section_lengths_from_configs
from planner.limits import kappa_max
from planner.nlp import ShapeSolver, environment_slots, ipopt_options
from planner.reach import check_environment, check_goal_distance, default_environment
from planner.robot import as_robot
from planner.tangle import tangle
from planner.trajectory import MotionLimits, MotionState, TrajectoryError, Waypoints, plan_trajectory

log = logging.getLogger("planner.grasp")

#: Re-solves with a raised pad when an answer comes nearer the object than the goal's clearance, and the pad (m)
#: beyond the clearance the first solve keeps the sample points at (and beyond a measured shortfall, a re-solve).
#: Padded from the first solve on, a grasp takes about half the solves it took when the first kept the samples
#: only out of the object: the wraps found from a single seed are smaller, those of the whole seed set are not.
PAD_ROUNDS = 3
PAD_STEP = 1e-4
#: Fractions of its curvature each wrapping section passes through (at rest) as the approach curls it.
CURL = (0.5, 1.0)
#: Points per section when checking the approach's samples against the object.
APPROACH_POINTS = 60
#: A seed's wrap must beat the best so far by this much (rad) to replace it (ties keep the earlier seed).
AGREE = 1e-3
#: IPOPT iterations per solve (the default of :class:`GraspPlanner`'s ``max_iter``). A grasp NLP iteration costs
#: 4-5 ms (its exact Hessian alone about 2 ms in CasADi's virtual machine); runs that go on past 100 iterations
#: seldom end in a better wrap (see docs/benchmarks.md).
MAX_ITER = 100


class GraspPlanner:
    """Whole-arm grasp planner for one robot; build once, call :meth:`solve` often.

    Parameters
    ----------
    robot : Robot or RobotModel
    rate_hz : float
        Sample rate of the approach trajectory (Hz).
    limits : MotionLimits, optional
        Actuator limits of the approach (may only tighten the robot's).
    max_seeds : int
        Initial guesses tried per set of wrapping sections (twice as many when none wraps at all).
    table_size : int
        Feasible shapes in the seed table.
    jit : bool or None
        Compile the NLPs to C (see :class:`planner.nlp.ShapeSolver`). Default False: with hundreds of
        constraint rows the compile takes over a minute per NLP and makes a solve about 1.5x faster.
    max_iter : int
        IPOPT iterations per solve (default :data:`MAX_ITER`); a run stopped there still counts when its
        point is a checked wrap.

    Notes
    -----
    One NLP is built per set of wrapping sections (and per one-turn or helical wrap) the first time a goal
    asks for it, and kept (about 0.5 s each; a build that has begun is not interrupted by a deadline).
    """

    def __init__(
        self,
        robot,
        *,
        rate_hz: float = 500.0,
        limits: MotionLimits | None = None,
        max_seeds: int = 6,
        table_size: int = 3000,
        jit: bool | None = False,
        environment: Environment | None = None,
        max_iter: int = MAX_ITER,
    ):
        self.robot = as_robot(robot)
        self.environment = default_environment(self.robot) if environment is None else check_environment(environment)
        check_base_clear(self.robot, self.environment)
        self.rate_hz = check_number(rate_hz, "rate_hz", low=0.0, high=1e6, unit="Hz")
        if limits is not None and not isinstance(limits, MotionLimits):
            raise InvalidInputError(f"limits: expected a MotionLimits, got {type(limits).__name__}")
        self.limits = limits
        self.max_seeds = check_int(max_seeds, "max_seeds", low=1)
        self.jit = jit
        self.max_iter = check_int(max_iter, "max_iter", low=1)
        self._seeds = GraspSeeds(self.robot, check_int(table_size, "table_size", low=1))
        self._solvers: dict = {}

    def _solver(self, wrapping: tuple[int, ...], max_wrap: float, self_clear: bool, slots):
        key = (wrapping, max_wrap, self_clear, slots)
        if key not in self._solvers:
            problem = grasp_problem(self.robot, wrapping, max_wrap, self_clear=self_clear, slots=slots)
            options = ipopt_options(tol=1e-7, max_iter=self.max_iter)
            self._solvers[key] = ShapeSolver(problem, options, jit=self.jit, name=f"grasp_{len(self._solvers)}")
        return self._solvers[key]

    def solve(
        self,
        goal: GraspGoal,
        start: MotionState | None = None,
        *,
        environment: Environment | None = None,
        deadline: float | None = None,
    ) -> GraspResult:
        """Wrap the robot around ``goal``'s cylinder, and plan the approach from ``start``.

        Parameters
        ----------
        goal : GraspGoal
        start : MotionState, optional
            Where the approach starts; default at rest in the straight mid-length pose.
        environment : Environment, optional
            Keep the wrap and its approach clear of this instead of the planner's environment (this call only).
        deadline : float, optional
            An instant on :func:`time.monotonic` (s) at which the plan is abandoned: an IPOPT run is stopped
            between two iterations and no further seed is tried. A wrap of ``min_wrap`` found by then is
            grasped (and its approach planned); otherwise the status is ``"timeout"`` with the best feasible
            wrap seen, at worst the start, and no approach. A deadline already past is answered at once.

        Returns
        -------
        GraspResult

        Raises
        ------
        InvalidInputError
            On a goal, start, environment or deadline of the wrong type or value; also an object whose surface
            is more than ten times the robot's reach from the base (a unit slip: the message says in which unit,
            centimetres or millimetres, it would be within reach; :func:`planner.reach.check_goal_distance`).
        """
        t0 = time.perf_counter()
        robot = self.robot
        if not isinstance(goal, GraspGoal):
            raise InvalidInputError(f"goal: expected a planner.GraspGoal, got {type(goal).__name__}")
        check_goal_distance(
            _surface_distance(goal),
            robot.reach,
            name="center",
            what="the object's surface",
            subject="the object (center, radius, height)",
        )
        start = MotionState.at_rest(robot.straight_lengths) if start is None else start
        if not isinstance(start, MotionState):
            raise InvalidInputError(f"start: expected a planner.MotionState, got {type(start).__name__}")
        env = self.environment if environment is None else check_environment(environment)
        env = near_environment(robot, env)
        check_base_clear(robot, env)
        env = (env, environment_slots(env))  # (the environment, its NLP slots) for this call
        budget = Deadline(check_deadline(deadline))
        candidates = goal.wrapping_candidates(robot.n_sections)
        start_config = configs_from_section_lengths(robot, start.section_lengths)
        if budget.expired():
            reason = "abandoned: the deadline had passed at the call; the shape is the start"
            return self._result(GraspStatus.TIMEOUT, start_config, 0.0, goal, None, t0, reason, (), env)
        reason = self._impossible(goal, candidates[0])
        if reason:
            return self._result(GraspStatus.INFEASIBLE, start_config, 0.0, goal, None, t0, reason, (), env)
        best = None  # (wrap, clearance, config, wrapping)
        for wrapping in candidates:
            if self._too_tight(goal, wrapping):
                continue
            if budget.expired():
                break
            found = self._best_wrap(goal, wrapping, start, start_config, env, budget)
            if found is not None and (best is None or found[0] > best[0] + AGREE):
                best = (*found, wrapping)
            if best is not None and best[0] >= min(goal.max_wrap, goal.min_wrap + math.radians(5)):
                break
        grasped = best is not None and best[0] >= min(goal.min_wrap, goal.max_wrap - 1e-9)
        if budget.abandoned and not grasped:
            return self._abandoned(best, start_config, goal, t0, env)
        if best is None or best[0] < NO_WRAP_ANGLE:
            reason = (
                f"no wrap found: none of the seeds ended in a wrap of {math.degrees(NO_WRAP_ANGLE):.0f} deg or more "
                f"inside every limit and {goal.clearance * 1e3:g} mm clear of the object (one may still exist)"
            )
            return self._result(GraspStatus.FAILED, start_config, 0.0, goal, None, t0, reason, (), env)
        wrap, _, config, wrapping = best
        status = GraspStatus.GRASPED if grasped else GraspStatus.PARTIAL
        if status == GraspStatus.GRASPED:
            reason = f"wraps {math.degrees(wrap):.1f} deg"
        else:
            reason = (
                f"wraps only {math.degrees(wrap):.1f} deg: the wrapping sections' limits allow no more at this bend "
                "radius and placement"
            )
        approach, why = self._approach(start, config, goal, wrapping, env)
        if approach is None:
            reason += f"; no approach: {why}"
        return self._result(status, config, wrap, goal, approach, t0, reason, wrapping, env)

    def _best_wrap(self, goal: GraspGoal, wrapping, start: MotionState, start_config, env, budget: Deadline):
        """(wrap, clearance, config) of the best of the seeds with these wrapping sections, or None.

        The grasp-mode seeds of the straight pose and the start come first (the wrap of a goal that admits a
        full one is found from them; the NLP from the others often ends in a partial wrap), then the straight
        pose and the start themselves, then the table's. Every seed is tried (seeds that end in the same wrap
        are common, and a better one often follows), unless one already wraps ``min_wrap`` + 5 deg or the
        deadline passes; when none but the grasp-mode seeds wraps at all, as many again are tried.
        """
        straight = np.array(self.robot.straight_config)
        first = [straight] if np.allclose(start_config, straight, atol=1e-6) else [straight, start_config]
        mode = self._seeds.mode_seeds(goal, wrapping, first)
        table = self._seeds.seeds(goal, wrapping, 2 * self.max_seeds - len(first))
        enough = min(goal.max_wrap, goal.min_wrap + math.radians(5))
        best = None
        for index, seed in enumerate([*mode, *first, *table]):
            if (index == self.max_seeds + len(mode) and best is not None) or budget.expired():
                break
            checked = self._solve_from(wrapping, seed, goal, start, env, budget)
            if checked is not None and (best is None or checked[0] > best[0] + AGREE):
                best = checked
            if best is not None and best[0] >= enough:
                break
        return best

    # -- internals ----------------------------------------------------------

    def _impossible(self, goal: GraspGoal, wrapping) -> str:
        """Why no wrap can exist (empty when one might): a bend radius tighter than every wrapping section can
        bend (eq. 3; the trunk could touch the object but not lie on it), the object out of reach or over the
        base."""
        robot = self.robot
        tight = self._too_tight(goal, wrapping)
        if tight:
            return tight
        surface = _surface_distance(goal)
        if surface > robot.reach:
            return (
                f"the object is out of reach: its surface is {surface:.4g} m from the base, beyond the robot's "
                f"reach of {robot.reach:.4g} m"
            )
        if surface < robot.sections[0].outer_radius:
            return "the object overlaps the robot's base"
        return ""

    def _too_tight(self, goal: GraspGoal, wrapping) -> str:
        """Why the trunk cannot lie on the object (empty when it can): the bend radius it needs vs eq. (3),
        the tightest of the wrapping sections."""
        tightest = max(kappa_max(self.robot.sections[j]) for j in wrapping)
        trunk = min(self.robot.sections[j].outer_radius for j in wrapping)
        needed = 1.0 / (goal.radius + trunk + goal.clearance)
        if needed <= tightest:
            return ""
        return (
            f"the object needs a bend radius of {1 / needed:.4g} m (curvature {needed:.4g} 1/m) for the trunk to lie "
            f"on it; the tightest any wrapping section bends is {1 / tightest:.4g} m (kappa_max {tightest:.4g} 1/m)"
        )

    def _solve_from(self, wrapping, seed, goal: GraspGoal, start: MotionState, env, budget: Deadline):
        """Solve from ``seed`` with the sample points the clearance plus :data:`PAD_STEP` from the object; while the
        answer comes nearer the object than the goal's clearance anywhere
        (:func:`least_clearance_of`: between the NLP's sample points), raise the pad by the shortfall and solve
        again from it; if it passes through itself, solve again from it with the self-clearance rows. (wrap
        angle, clearance, config) of an answer that keeps the clearance everywhere, or None (also once the
        deadline has passed: a solve it stopped counts only if its point is a checked wrap)."""
        env, slots = env
        solver = self._solver(wrapping, goal.max_wrap, False, None)
        z = solver.problem.variables.to_z(seed)
        # the environment's rows join only once an answer collides: they change IPOPT's path, and most wraps
        # found without them keep clear anyway
        pad, env_pad, self_clear, with_env = goal.clearance + PAD_STEP, 0.0, False, False
        for _ in range(PAD_ROUNDS + 3):  # the clearance rounds, the environment rows, the self rows
            if budget.expired():
                return None
            solver = self._solver(wrapping, goal.max_wrap, self_clear, slots if with_env else None)
            environment = (env, slots) if with_env else None
            params = grasp_parameters(goal, start.section_lengths, pad, environment, env_pad)
            outcome = solver.solve(z, params, deadline=budget.at)
            budget.note(outcome)
            config = solver.problem.variables.to_config(outcome.z)
            if not self._inside_limits(config):
                log.debug("grasp seed: %s after %d iterations, outside the limits", outcome.status, outcome.iterations)
                return None
            clearance = least_clearance_of(self.robot, config, goal)
            itself = self_clearance_of(self.robot, config)
            log.debug(
                "grasp seed: %s after %d iterations (pad %.2g m, self rows %s): clearance %.3g m, self %.3g m",
                outcome.status,
                outcome.iterations,
                pad,
                self_clear,
                clearance,
                itself,
            )
            z = outcome.z
            outside = float(environment_clearance(self.robot, env, config)) if slots is not None else math.inf
            if clearance < goal.clearance:
                pad += goal.clearance - clearance + PAD_STEP
            elif outside < 0.0:
                if with_env:
                    env_pad -= outside - PAD_STEP
                with_env = True
            elif itself < -1e-6:
                if self_clear:
                    return None
                self_clear = True
            else:
                wrap = wrap_angle_of(self.robot, config, goal)
                log.debug("grasp seed: wraps %.1f deg", math.degrees(wrap))
                return wrap, clearance, config
        return None

    def _abandoned(self, best, start_config, goal: GraspGoal, t0: float, env) -> GraspResult:
        """The plan abandoned at its deadline: the best feasible wrap seen (``best``: (wrap, clearance, config,
        wrapping) or None), else the start; no approach."""
        elapsed = f"{(time.perf_counter() - t0) * 1e3:.0f} ms"
        if best is None:
            reason = f"abandoned: the deadline passed after {elapsed} before any wrap was found; the shape is the start"
            return self._result(GraspStatus.TIMEOUT, start_config, 0.0, goal, None, t0, reason, (), env)
        wrap, _, config, wrapping = best
        reason = (
            f"abandoned: the deadline passed after {elapsed}; the best wrap found by then, {math.degrees(wrap):.1f} "
            f"deg (min_wrap {math.degrees(goal.min_wrap):.1f} deg), no approach"
        )
        return self._result(GraspStatus.TIMEOUT, config, wrap, goal, None, t0, reason, wrapping, env)

    def _inside_limits(self, config) -> bool:
        robot = self.robot
        try:
            lengths = section_lengths_from_configs(robot, config)
            cables = tangle(robot, lengths)
        except InvalidInputError:
            return False
        return limit_report(robot, lengths, cables, tolerance=0.0).ok

    def _checked(self, config, goal: GraspGoal, env):
        """(wrap angle, clearance, config) of a shape inside every limit and out of the object, else None."""
        if not self._inside_limits(config):
            return None
        clearance = clearance_of(self.robot, config, goal)
        if clearance < -1e-6 or self_clearance_of(self.robot, config) < -1e-6:
            return None
        if environment_clearance(self.robot, env[0], config) < 0.0:
            return None
        return wrap_angle_of(self.robot, config, goal), clearance, config

    def _approach(self, start: MotionState, config: np.ndarray, goal: GraspGoal, wrapping, env):
        """(trajectory, "") from start into the wrap by the first route whose every sample stays out of the
        object, or (None, why). Routes: to the pre-grasp pose (the wrapping sections straight), then curl
        the wrapping sections one after the other, base first, through :data:`CURL` fractions of their
        curvature; pre-grasp then straight into the wrap; straight into the wrap."""
        robot = self.robot
        pre = np.array(config)
        for j in wrapping:
            section = robot.sections[j]
            pre[j] = [np.clip(pre[j, 0], section.length_min, section.length_max), 0.0, 0.0]
        curls = [pre]
        for j in wrapping:  # base first: each curls from the tangent of the one before, outside the object
            for fraction in CURL:
                shape = np.array(curls[-1])
                shape[j] = [config[j, 0], fraction * config[j, 1], config[j, 2]]
                curls.append(shape)
        routes = []
        if all(self._checked(shape, goal, env) is not None for shape in curls):
            routes.append(curls)
        if self._checked(curls[0], goal, env) is not None:
            routes.append([curls[0], config])
        routes.append([config])
        why, deepest = "", -np.inf
        for waypoints in routes:
            try:
                traj = plan_trajectory(
                    robot,
                    Waypoints.from_configs(robot, np.stack(waypoints)),
                    start=start,
                    rate_hz=self.rate_hz,
                    limits=self.limits,
                )
            except (TrajectoryError, InvalidInputError) as exc:
                why = f"no trajectory: {exc}"
                continue
            gap = float(np.min(clearance_of(robot, traj.config, goal, APPROACH_POINTS)))
            outside = float(np.min(least_clearances(robot, env[0], traj.config)))
            if gap >= -1e-6 and outside >= 0.0:
                return traj, ""
            if gap < -1e-6:
                deepest = max(deepest, gap)
                why = f"every approach tried passes into the object (the least by {-deepest * 1e3:.1f} mm)"
            elif not why:
                why = f"the approach passes {-outside * 1e3:.1f} mm into the environment"
        log.warning("grasp: %s", why)
        return None, why

    def _result(self, status, config, wrap, goal, approach, t0, reason, wrapping, env) -> GraspResult:
        robot = self.robot
        lengths = section_lengths_from_configs(robot, config)
        return GraspResult(
            status=status,
            config=readonly_array(config),
            section_lengths=readonly_array(lengths),
            cable_lengths=readonly_array(tangle(robot, lengths)),
            wrap_angle=float(wrap),
            clearance=float(least_clearance_of(robot, config, goal)),
            environment_clearance=float(environment_clearance(robot, env[0], config)),
            approach=approach,
            solve_time=time.perf_counter() - t0,
            reason=reason,
            wrapping=tuple(wrapping),
        )


def plan_grasp(
    robot, goal: GraspGoal, start: MotionState | None = None, *, environment: Environment | None = None, **options
) -> GraspResult:
    """One-shot convenience: ``GraspPlanner(robot, environment=environment, **options).solve(goal, start)``."""
    return GraspPlanner(robot, environment=environment, **options).solve(goal, start)


def _surface_distance(goal: GraspGoal) -> float:
    """Distance (m) from the base to the object's surface (negative: the base is inside the cylinder)."""
    _, radial = axial_and_radial(np.zeros((1, 3)), goal)
    return float(radial[0]) - goal.radius
