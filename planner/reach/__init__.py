"""Reach planner: section configurations that put the tip at a goal, inside every limit.

Given a :class:`TipGoal` (a tip position and, optionally, a tip tangent
direction), :class:`ReachPlanner` solves a small nonlinear program for the
configuration ``(s, kappa, phi)`` of every section, with every actuator/cable
length -- per section and, for tendon robots, tangled at the actuator -- inside
its limits: first with a compiled barrier Gauss-Newton fast path
(:class:`planner.nlp.FastSolver`, tens of microseconds per solve), and with
IPOPT (through CasADi) wherever the fast path does not reach the goal.
:meth:`ReachPlanner.track` is the per-tick form for a goal that moves a little
each tick (one warm fast solve).

Formulation
-----------
Decision variables
    Per section ``(s, kx, ky)`` with ``(kx, ky) = kappa (cos phi, sin phi)``, scaled
    to O(1) (:class:`planner.nlp.ShapeVariables`). ``phi`` is undefined at
    ``kappa = 0`` and, in polar form, the gradient with respect to ``phi``
    vanishes there, so a solve that starts from the straight pose (the natural
    cold start) stalls; the Cartesian form is analytic everywhere.
Constraints, in length space
    Every limit of the robot (:func:`planner.nlp.limits`), tightened by a margin
    (1e-9 m by default) with IPOPT's bound relaxation off, so the returned point
    lies inside the limits. It is then checked again with the numpy functions and
    the feasibility contract (:mod:`planner.feasibility`) at zero slack -- the
    solver is never trusted -- and, should the check fail, repaired by bisection
    towards the (feasible) start. Whatever the status, the returned configuration
    satisfies every limit.
Objective
    The scaled tip-pose error plus a least-actuator-motion term
    (:mod:`planner.reach._problem`).
Solvers, in order
    The fast path from the start; for a goal proved out of reach (below), the
    fast path with Newton steps from the map's nearest shape; then the fast path
    from the fallback seeds; then IPOPT from the start and the same seeds. The
    first answer that reaches the goal ends the solve; otherwise the best
    feasible answer is kept, ``"unreachable"`` when some solve converged. The
    fast path starts from a start already near the goal (scaled error below
    1e-2) with a tiny barrier parameter, so its answer stays near the start.
Goals proved out of reach
    A goal under the mount plane, or inside an obstacle grown by the trunk
    radius at the tip and the obstacle's margin, by more than its position
    tolerance, is answered ``"unreachable"`` without a solve
    (:func:`unreachable_tip`, :mod:`planner.reach._proof`); a goal the
    reachability map proves beyond the reach gets one solve, for its closest
    shape.
Deadlines
    ``deadline=`` (an instant on ``time.monotonic()``) stops IPOPT between two
    iterations and the seed loops between solves; the answer is then
    ``"timeout"`` with the best feasible shape seen.
Seeding
    The start, then a fixed seed table and a whole-trunk arc
    (:mod:`planner.reach._seeds`).
Polishing
    An interior-point method keeps its iterates about ``sqrt(mu / curvature)``
    from an active bound, so goals on the workspace boundary end up to ~0.1 mm
    short at the main tolerance. A converged answer between 0.1 and 20
    tolerances from the goal is re-solved once from its own primal and dual point
    with a tiny barrier parameter and a tight tolerance, which brings such goals
    to ~1e-6 m.
"""

from planner.reach._planner import ReachPlanner, check_environment, default_environment, plan_reach
from planner.reach._problem import fast_parameters, reach_least_squares, reach_parameters, reach_problem
from planner.reach._proof import TipExclusion, unreachable_tip
from planner.reach._solvers import ReachSolvers
from planner.reach._types import (
    FARTHEST_GOAL,
    SLIP_UNITS,
    ReachOptions,
    ReachResult,
    ReachStatus,
    TipGoal,
    check_goal_distance,
    check_goal_range,
)
from planner.reach._verify import Candidate

__all__ = [
    "FARTHEST_GOAL",
    "SLIP_UNITS",
    "Candidate",
    "ReachOptions",
    "ReachPlanner",
    "ReachResult",
    "ReachSolvers",
    "ReachStatus",
    "TipExclusion",
    "TipGoal",
    "check_environment",
    "check_goal_distance",
    "check_goal_range",
    "default_environment",
    "fast_parameters",
    "plan_reach",
    "reach_least_squares",
    "reach_parameters",
    "reach_problem",
    "unreachable_tip",
]
