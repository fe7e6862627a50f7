"""The reach NLP, assembled from the composable terms of :mod:`planner.nlp`.

Objective, scaled: ``|p - p_goal|^2 / L^2`` (L: the robot's reach) plus
``w |t - t_goal|^2`` when a direction is given, plus ``eps`` times the mean
squared change of every section length from the start (each divided by its
length range): among redundant solutions the one with the least actuator motion
wins. Constraints: every limit of the robot (:func:`planner.nlp.limits`).
Parameters: goal position (3), goal direction (3), direction weight (1), start
section lengths (n N); the NLP is built once per planner and reused. The model's numbers are parameters
too, after these (:class:`planner.nlp.ModelParameters`; the solvers append their values): robots of one
layout share the generated code.

The fast path (:class:`planner.nlp.FastSolver`) solves the same problem written as
residuals -- ``(p - p_goal) / L``, ``sqrt(w) (t - t_goal)`` and ``sqrt(eps / (n N))``
times every scaled length change, whose squares sum to the objective -- and stops as
soon as the tip is within :data:`FAST_REACHED` of both goal tolerances (two more
parameters: those thresholds, squared and scaled).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.nlp import (
    Constraints,
    LeastSquaresProblem,
    ShapeProblem,
    environment_parameter_count,
    environment_rows,
    least_motion_cost,
    limits,
    shape_variables,
    tip_error_cost,
    tip_pose,
)
from planner.reach._types import ReachOptions, TipGoal
from planner.robot import Robot


def reach_problem(robot: Robot, options: ReachOptions, slots: tuple[int, int] | None = None) -> ShapeProblem:
    """The reach NLP of ``robot`` (goal and start are parameters, see :func:`reach_parameters`).

    With ``slots = (capsules, boxes)`` it also keeps the trunk clear of that many obstacles and the mount
    (:func:`planner.nlp.environment_rows`), whose parameters follow the reach parameters.
    """
    v = shape_variables(robot)
    base = 7 + robot.n_sections * robot.n_cables
    extra = 0 if slots is None else environment_parameter_count(*slots)
    p = ca.SX.sym("p", base + extra)
    goal_position, goal_direction, weight, start_lengths = p[0:3], p[3:6], p[6], p[7:base]
    objective = tip_error_cost(v, goal_position, goal_direction, weight) + options.regularization * least_motion_cost(
        v, start_lengths
    )
    constraints = limits(v, options.margin)
    if slots is not None:
        constraints = constraints + Constraints.rows(environment_rows(v, p[base:], *slots))
    return ShapeProblem(v, p, objective, constraints)


#: The fast path stops once the tip is within this fraction of the goal's position and direction tolerances.
FAST_REACHED = 0.01


def reach_least_squares(robot: Robot, options: ReachOptions) -> LeastSquaresProblem:
    """The reach NLP without environment rows as residuals for the fast path (see the module docstring)."""
    v = shape_variables(robot)
    N, n = robot.n_cables, robot.n_sections
    base = 7 + n * N
    p = ca.SX.sym("p", base + 2)
    goal_position, goal_direction, weight, start_lengths = p[0:3], p[3:6], p[6], p[7:base]
    pos, tangent = tip_pose(v)
    residuals = [(pos - goal_position) / v.model.reach, ca.sqrt(weight) * (tangent - goal_direction)]
    scale = np.sqrt(options.regularization / (n * N))
    for j, sym in enumerate(v.model.sections):
        residuals += [
            scale * (length - start_lengths[j * N + i]) / sym.length_range for i, length in enumerate(v.lengths[j])
        ]
    near_position = ca.sumsqr(pos - goal_position) <= p[base]
    near_direction = ca.logic_or(weight == 0, ca.sumsqr(tangent - goal_direction) <= p[base + 1])
    done = ca.logic_and(near_position, near_direction)
    # the Newton step (goals out of reach) takes the pose residuals' curvature; the least-motion ones are
    # weighted 1e-3 and get Gauss-Newton's
    return LeastSquaresProblem(v, p, ca.vertcat(*residuals), limits(v, options.margin), done, curved=6)


def fast_parameters(goal: TipGoal, start_lengths: np.ndarray, reach_params: np.ndarray | None = None) -> np.ndarray:
    """The parameter vector of :func:`reach_least_squares`: :func:`reach_parameters` (pass them as
    ``reach_params`` when already built) and the stop thresholds."""
    position = FAST_REACHED * goal.position_tolerance
    chord = 2.0 * np.sin(0.5 * FAST_REACHED * goal.direction_tolerance)
    base = reach_parameters(goal, start_lengths) if reach_params is None else reach_params
    return np.concatenate([base, [position**2, chord**2]])


def reach_parameters(goal: TipGoal, start_lengths: np.ndarray) -> np.ndarray:
    """The parameter vector of :func:`reach_problem` for a goal and the start's section lengths (n, N)."""
    direction = (0.0, 0.0, 1.0) if goal.direction is None else goal.direction
    weight = 0.0 if goal.direction is None else goal.direction_weight
    return np.concatenate([goal.position, direction, [weight], np.asarray(start_lengths, dtype=float).ravel()])
