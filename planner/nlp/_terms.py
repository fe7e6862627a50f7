"""Composable NLP terms over :class:`ShapeVariables`: constraint blocks, pose expressions, costs.

Every constraint block is scaled to O(1) and tightened by a margin (m) so that
a converged point lies strictly inside the limits (IPOPT's bound relaxation is
switched off in :mod:`planner.nlp`). An NLP is the sum of the blocks it needs
plus its own objective; the reach planner, and the grasp planner after it, are
assembled from these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.formulas import CA, arc_entries
from planner.nlp._variables import ShapeVariables


@dataclass(frozen=True, eq=False)
class Constraints:
    """A block of constraints ``lower <= g <= upper``.

    Attributes
    ----------
    g : tuple of casadi.SX
        Scalar expressions.
    lower, upper : tuple of float
        Bounds (``-inf`` / ``inf`` for one-sided constraints).
    names : tuple of str
        One label per row (for messages and tests).
    """

    g: tuple = ()
    lower: tuple = ()
    upper: tuple = ()
    names: tuple = ()

    def __add__(self, other: Constraints) -> Constraints:
        return Constraints(
            self.g + other.g, self.lower + other.lower, self.upper + other.upper, self.names + other.names
        )

    def __len__(self) -> int:
        return len(self.g)

    @classmethod
    def rows(cls, rows) -> Constraints:
        """A block from ``(name, expression, lower, upper)`` rows."""
        rows = list(rows)
        return cls(
            tuple(r[1] for r in rows),
            tuple(float(r[2]) for r in rows),
            tuple(float(r[3]) for r in rows),
            tuple(r[0] for r in rows),
        )


def length_box(v: ShapeVariables, margin: float) -> Constraints:
    """Every cable length through its own section in ``[length_min + margin, length_max - margin]``.

    Scaled by the section's length range: row ``(l - length_min) / range`` in ``[margin / range, 1 - margin / range]``
    (the row reads ``length_min`` and the range from the model's parameters; the bounds are numbers).
    """
    rows = []
    for j, (sec, sym) in enumerate(zip(v.robot.sections, v.model.sections)):
        width = sec.length_max - sec.length_min
        for i, length in enumerate(v.lengths[j]):
            rows.append(
                (
                    f"section {j + 1} length {i + 1}",
                    (length - sym.length_min) / sym.length_range,
                    margin / width,
                    1.0 - margin / width,
                )
            )
    return Constraints.rows(rows)


def actuator_travel(v: ShapeVariables, margin: float) -> Constraints:
    """Every tangled length at the actuator inside ``[actuator_min, actuator_max]`` (tightened by ``margin``).

    Written directly in the configurations (own length plus, for every proximal
    section, that section's length formula at this cable's angle plus its connector):
    no inverse kinematics needed. Sections without travel limits add no rows; a missing
    side of a limit is an infinite bound (both are part of the layout).
    """
    rows = []
    for k, (sec, sym) in enumerate(zip(v.robot.sections, v.model.sections)):
        if sec.actuator_min is None and sec.actuator_max is None:
            continue
        span = v.model.field(v.model_values, k, "actuator_span")
        for i, total in enumerate(v.tangled(k)):
            rows.append(
                (
                    f"section {k + 1} actuator {i + 1}",
                    (total - sym.actuator_low) / sym.actuator_span,
                    margin / span if sec.actuator_min is not None else -np.inf,
                    1.0 - margin / span if sec.actuator_max is not None else np.inf,
                )
            )
    return Constraints.rows(rows)


def bend_limit(v: ShapeVariables) -> Constraints:
    """At most 90 deg of bend between two guides, ``(kappa s / (pi n))^2 <= 1``, where the bounds do not imply it."""
    rows = []
    for j, sym in enumerate(v.model.sections):
        if v.bend_limited[j]:
            s, kx, ky = v.s[j], v.kx[j], v.ky[j]
            rows.append(
                (
                    f"section {j + 1} bend",
                    (kx * kx + ky * ky) * s * s / (math.pi * sym.guides) ** 2,
                    -np.inf,
                    1.0 - 1e-9,
                )
            )
    return Constraints.rows(rows)


def limits(v: ShapeVariables, margin: float) -> Constraints:
    """Every limit of the robot: :func:`length_box`, :func:`bend_limit` and :func:`actuator_travel`."""
    return length_box(v, margin) + bend_limit(v) + actuator_travel(v, margin)


def tip_pose(v: ShapeVariables):
    """Tip position (m) and unit tip tangent, each a casadi.SX (3,).

    Nested from the distal end with matrix-vector products only (cheaper to
    differentiate than chained 4x4 products).
    """
    pos = ca.SX.zeros(3)
    tangent = ca.SX([0.0, 0.0, 1.0])
    for j in reversed(range(v.robot.n_sections)):
        rot, arc = arc_entries(CA, v.s[j], v.kx[j], v.ky[j])
        local = pos + ca.vertcat(0.0, 0.0, v.model.sections[j].connector)
        pos = ca.vertcat(*[arc[a] + sum(rot[a][b] * local[b] for b in range(3)) for a in range(3)])
        tangent = ca.vertcat(*[sum(rot[a][b] * tangent[b] for b in range(3)) for a in range(3)])
    return pos, tangent


def tip_error_cost(v: ShapeVariables, goal_position, goal_direction, direction_weight):
    """``|p - p_goal|^2 / L^2 + 2 w (1 - t . t_goal)`` with L the robot's reach (scaled tip-pose error).

    ``2 (1 - cos angle) = |t - t_goal|^2`` for unit vectors; ``w = 0`` ignores the direction.
    """
    pos, tangent = tip_pose(v)
    err = pos - goal_position
    return ca.dot(err, err) / v.model.reach**2 + 2.0 * direction_weight * (1.0 - ca.dot(tangent, goal_direction))


def least_motion_cost(v: ShapeVariables, start_lengths):
    """Mean squared change of every section length from ``start_lengths`` (SX, n N), each scaled by its range."""
    total = 0
    N = v.robot.n_cables
    for j, sym in enumerate(v.model.sections):
        for i, length in enumerate(v.lengths[j]):
            total += ((length - start_lengths[j * N + i]) / sym.length_range) ** 2
    return total / (v.robot.n_sections * N)
