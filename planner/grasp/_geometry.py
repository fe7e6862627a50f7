"""Numpy geometry of a grasp: distances to the cylinder, the wrap angle and the clearance (the independent check)."""

from __future__ import annotations

import numpy as np

from planner.clearance import check_points, dip_from_samples
from planner.grasp._types import CONTACT_BAND, GraspGoal
from planner.nlp import SELF_ARC
from planner.robot import Robot
from planner.trunk import trunk_points

#: Points per section for the numpy check: an arc of at most ~380 deg in 200 pieces deviates from its
#: chords by R (1 - cos(1.9 deg / 2)) < 1.4e-4 R.
CHECK_POINTS = 200
#: Points per section for the self-clearance check (pairs grow with its square).
SELF_POINTS = 100


def _points_and_radii(robot: Robot, config: np.ndarray, per_section: int):
    """Backbone points (..., P, 3), the trunk radius at each (P,) and their arc length from the base (..., P)."""
    trunk = trunk_points(robot, config, per_section)
    return trunk.points, trunk.radii, trunk.arcs


def axial_and_radial(points: np.ndarray, goal: GraspGoal) -> tuple[np.ndarray, np.ndarray]:
    """Axial coordinate (m, from ``center``) and distance to the axis (m) of points (..., 3)."""
    w = np.asarray(points, dtype=float) - np.asarray(goal.center)
    axial = w @ np.asarray(goal.axis)
    radial = np.sqrt(np.maximum(np.sum(w * w, axis=-1) - axial * axial, 0.0))
    return axial, radial


def clearance_of(robot: Robot, config: np.ndarray, goal: GraspGoal, per_section: int = CHECK_POINTS) -> np.ndarray:
    """Smallest distance (m) between the trunk's surface and the cylinder's (negative: penetration).

    ``config`` (..., n_sections, 3) gives one clearance per shape (a float for one shape). With a finite
    height only points beside the cylinder (within the height, widened by the trunk radius) count; ``inf``
    when none is.
    """
    points, radii, _ = _points_and_radii(robot, config, per_section)
    axial, radial = axial_and_radial(points, goal)
    gap = radial - goal.radius - radii
    if goal.height is not None:
        gap = np.where(np.abs(axial) <= 0.5 * goal.height + radii, gap, np.inf)
    out = gap.min(axis=-1)
    return float(out) if out.ndim == 0 else out


def least_clearance_of(robot: Robot, config: np.ndarray, goal: GraspGoal) -> np.ndarray:
    """The least clearance (m) between the trunk's surface and the cylinder's, proved: the check of an answer.

    The trunk is sampled as the environment check samples it (:func:`planner.clearance.check_points`: at
    most 2 mm apart along every section and connector, ends included) and the least sampled gap is reduced by
    how far the gap can dip between two samples. The gap is the distance to the axis, a convex set, less the
    cylinder's and the trunk's radii, so :func:`planner.clearance.dip_from_samples` bounds the dip, with the
    largest curvature and trunk radius and the longest spacing of any piece (a piece's sampled least less its
    dip grows with the sampled least, so the least sampled gap less its dip bounds every piece). The true least
    clearance is at least this. ``config`` (..., n_sections, 3); see :func:`clearance_of` for a finite height.
    """
    per_section = check_points(robot)
    least = np.asarray(clearance_of(robot, config, goal, per_section), dtype=float)
    spacing = max(max(s.length_max, s.connector) for s in robot.sections) / (per_section - 1)
    kappa = float(np.max(robot.kappa_max))
    reach = max(s.outer_radius for s in robot.sections) + goal.radius
    finite = np.isfinite(least)
    dip = dip_from_samples(np.where(finite, least, 0.0), spacing, kappa, reach)
    out = np.where(finite, least - dip, least)
    return float(out) if out.ndim == 0 else out


def wrap_angle_of(robot: Robot, config: np.ndarray, goal: GraspGoal, per_section: int = CHECK_POINTS) -> float:
    """Angle (rad) the backbone sweeps around the axis while in contact, the largest over contact runs.

    A point is in contact when its centreline is within the trunk radius plus :data:`CONTACT_BAND` of the
    surface (and within the height). Along each contiguous run of contact points the signed angle steps
    about the axis are summed, so going back and forth does not count twice.
    """
    points, radii, _ = _points_and_radii(robot, config, per_section)
    axial, radial = axial_and_radial(points, goal)
    contact = radial - goal.radius - radii <= CONTACT_BAND
    if goal.height is not None:
        contact &= np.abs(axial) <= 0.5 * goal.height
    a = np.asarray(goal.axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ a) * a
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    w = points - np.asarray(goal.center)
    angle = np.arctan2(w @ e2, w @ e1)
    step = np.angle(np.exp(1j * np.diff(angle)))  # wrapped to (-pi, pi]
    both = contact[1:] & contact[:-1]
    best = total = 0.0
    for inside, d in zip(both, step):
        total = total + d if inside else 0.0
        best = max(best, abs(total))
    return float(best)


def self_clearance_of(robot: Robot, config: np.ndarray, per_section: int = SELF_POINTS) -> float:
    """Smallest ``|p_a - p_b| - (r_a + r_b)`` (m) over pairs of trunk points at least
    :data:`planner.nlp.SELF_ARC` ``(r_a + r_b)`` apart along the backbone (negative: the trunk passes through
    itself); ``inf`` when no pair is that far apart. One shape, ``config`` (n_sections, 3)."""
    points, radii, arcs = _points_and_radii(robot, np.asarray(config, dtype=float), per_section)
    gap = radii[:, None] + radii[None, :]
    far = np.abs(arcs[:, None] - arcs[None, :]) >= SELF_ARC * gap
    if not far.any():
        return float("inf")
    dist = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    return float((dist - gap)[far].min())


def gap_profile(robot: Robot, config: np.ndarray, goal: GraspGoal, per_section: int = CHECK_POINTS):
    """Along the trunk of one shape: arc length from the base (P,), the gap (m) between the trunk's surface
    and the object's at each point (P,; negative inside) and the points (P, 3). For plots and reports."""
    points, radii, arcs = _points_and_radii(robot, np.asarray(config, dtype=float), per_section)
    _, radial = axial_and_radial(points, goal)
    return arcs, radial - goal.radius - radii, points
