"""Reach planner: section configurations that put the tip at a goal, inside every limit.

Given a :class:`TipGoal` (a tip position and, optionally, a tip tangent
direction), :class:`ReachPlanner` solves a small nonlinear program with IPOPT
(through CasADi) for the configuration ``(s, kappa, phi)`` of every section,
with every actuator/cable length -- per section and, for tendon robots, tangled
at the actuator -- inside its limits.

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
Seeding
    The start, then a fixed seed table and a whole-trunk arc
    (:mod:`planner.reach._seeds`). The best feasible answer is kept.
Polishing
    An interior-point method keeps its iterates about ``sqrt(mu / curvature)``
    from an active bound, so goals on the workspace boundary end up to ~0.1 mm
    short at the main tolerance. A converged answer between 0.1 and 20
    tolerances from the goal is re-solved once from its own primal and dual point
    with a tiny barrier parameter and a tight tolerance, which brings such goals
    to ~1e-6 m.
"""

from planner.reach._planner import ReachPlanner, check_environment, default_environment, plan_reach
from planner.reach._types import FARTHEST_GOAL, ReachOptions, ReachResult, ReachStatus, TipGoal, check_goal_range
from planner.reach._verify import Candidate

__all__ = [
    "FARTHEST_GOAL",
    "Candidate",
    "ReachOptions",
    "ReachPlanner",
    "ReachResult",
    "ReachStatus",
    "TipGoal",
    "check_environment",
    "check_goal_range",
    "default_environment",
    "plan_reach",
]
