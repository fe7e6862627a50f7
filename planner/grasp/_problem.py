"""The grasp NLP, assembled from the composable terms of :mod:`planner.nlp` with its own objective.

Variables: the shape of every section (:func:`planner.nlp.shape_variables`). Parameters: a point on the
cylinder's axis (3), the unit axis (3), the cylinder's radius (1), the clearance (1), the pad (1) and the
start's section lengths (n N). With ``w = p - center`` a backbone point's squared distance to the axis is
``|w|^2 - (w . a)^2``.

Objective, scaled: minus the square of the soft contact angle in turns (the signed angle steps about the axis
between consecutive sample points, each weighted by how surely both are in contact: a smooth step from 1 to 0
across :data:`planner.grasp.CONTACT_BAND` of gap), plus ``mu`` times the mean of ``((d^2 - R_j^2) /
R_j^2)^2`` over the wrapping sections' sample points, with ``R_j = radius + trunk radius + clearance`` (keeps
them on a circle about the axis at the clearance), plus the least-actuator-motion term.

Constraints: every limit of the robot
(:func:`planner.nlp.limits`); every sample point of every section and connector at least
``radius + trunk radius + pad`` from the axis (a sampled constraint: the planner checks the answer densely
and, where the backbone dips into the object between samples, solves again with ``pad`` raised by the
depth); the bend of the wrapping sections at most ``max_wrap``; and, when asked (the planner asks when an
answer without them passes through itself), the trunk clear of itself
(:func:`planner.nlp.self_clearance_rows`: a closing wrap climbs the axis rather than run into its own
start).

The model's numbers are parameters after these (:class:`planner.nlp.ModelParameters`, appended by the
solver). Besides the model's layout, the structure of the grasp NLP depends on the number of connector
samples and on which sample pairs the self-clearance rows keep apart (both from the model's lengths).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from planner.grasp._types import CONTACT_BAND, GraspGoal
from planner.nlp import (
    Constraints,
    ShapeProblem,
    backbone_points,
    environment_parameter_count,
    environment_parameters,
    environment_rows,
    least_motion_cost,
    limits,
    self_clearance_rows,
    shape_variables,
    trunk_samples,
)
from planner.robot import Robot

#: Sample points per wrapping section and per other section in the NLP.
WRAP_POINTS = 17
OTHER_POINTS = 11
#: Largest spacing (m) of the sample points along a connector.
CONNECTOR_SPACING = 0.01
#: Weight of staying on the wrap circle against the contact reward.
ON_CIRCLE_WEIGHT = 10.0


def grasp_problem(
    robot: Robot,
    wrapping: tuple[int, ...],
    max_wrap: float,
    *,
    self_clear: bool,
    slots: tuple[int, int] | None = None,
    margin: float = 1e-9,
    regularization: float = 1e-6,
) -> ShapeProblem:
    """The grasp NLP of ``robot`` with the given wrapping sections (see the module docstring); the trunk kept
    clear of itself only with ``self_clear`` (hundreds of pair rows: the planner adds them when needed), and
    of ``slots = (capsules, boxes)`` obstacles and the mount (:func:`planner.nlp.environment_rows`, whose
    parameters follow the grasp's)."""
    v = shape_variables(robot)
    n, N = robot.n_sections, robot.n_cables
    base = 9 + n * N
    p = ca.SX.sym("p", base + (0 if slots is None else environment_parameter_count(*slots)))
    center, axis, radius, clearance, pad, start = p[0:3], p[3:6], p[6], p[7], p[8], p[9:]
    counts = [WRAP_POINTS if j in wrapping else OTHER_POINTS for j in range(n)]
    samples = trunk_samples(v, counts, CONNECTOR_SPACING)

    def dist_sq(q):
        w = q - center
        along = ca.dot(w, axis)
        return ca.dot(w, w) - along * along

    rows = [
        (f"{sample.label} outside the object", dist_sq(sample.point) / (radius + sample.radius + pad) ** 2, 1.0, np.inf)
        for sample in samples
    ]
    on_circle = 0
    count = 0
    for j, pts in enumerate(backbone_points(v, counts)):
        if j in wrapping:
            r_wrap = radius + v.model.sections[j].outer_radius + clearance
            for q in pts:
                on_circle += ((dist_sq(q) - r_wrap**2) / r_wrap**2) ** 2
                count += 1
    total = sum(v.s[j] * ca.sqrt(v.kx[j] ** 2 + v.ky[j] ** 2 + 1e-12) for j in wrapping)
    rows.append(("wrap at most max_wrap", total / max_wrap, -np.inf, 1.0))
    if self_clear:
        rows += self_clearance_rows(samples)
    if slots is not None:
        rows += environment_rows(v, p[base:], *slots)
    swept = 0
    weights, radial = [], []
    for sample in samples:
        w = sample.point - center
        radial.append(w - ca.dot(w, axis) * axis)
        gap = ca.sqrt(dist_sq(sample.point) + 1e-12) - radius - sample.radius
        weights.append(0.5 * (1 + ca.tanh((CONTACT_BAND - gap) / (CONTACT_BAND / 3))))
    for k in range(len(samples) - 1):
        ua, ub = radial[k], radial[k + 1]
        step = ca.atan2(ca.dot(axis, ca.cross(ua, ub)), ca.dot(ua, ub))
        swept += weights[k] * weights[k + 1] * step
    objective = (
        -((swept / (2 * math.pi)) ** 2)
        + ON_CIRCLE_WEIGHT * on_circle / max(count, 1)
        + regularization * least_motion_cost(v, start)
    )
    return ShapeProblem(v, p, objective, limits(v, margin) + Constraints.rows(rows))


def grasp_parameters(
    goal: GraspGoal, start_lengths: np.ndarray, pad: float = 0.0, environment=None, env_pad: float = 0.0
) -> np.ndarray:
    """The parameter vector of :func:`grasp_problem`; with ``environment = (Environment, slots)`` its block
    follows (its samples ``env_pad`` m farther from the obstacles)."""
    params = np.concatenate(
        [
            goal.center,
            goal.axis,
            [goal.radius, goal.clearance, pad],
            np.asarray(start_lengths, dtype=float).ravel(),
        ]
    )
    if environment is not None:
        params = np.concatenate([params, environment_parameters(environment[0], *environment[1], pad=env_pad)])
    return params
