"""Points along the backbone as CasADi expressions (for terms that keep the trunk near or away from things)."""

from __future__ import annotations

import itertools
import math

import casadi as ca

from planner.formulas import CA, arc_entries
from planner.limits import kappa_max
from planner.nlp._variables import ShapeVariables


def _matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _apply(rot, vec):
    return [sum(rot[i][k] * vec[k] for k in range(3)) for i in range(3)]


def section_bases(v: ShapeVariables) -> list[tuple[list, list]]:
    """The frame at the base of every section, as (rotation 3x3, position 3) lists of casadi.SX (world frame)."""
    rot = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    pos = [0.0, 0.0, 0.0]
    out = []
    for j, sec in enumerate(v.robot.sections):
        out.append((rot, pos))
        r, p = arc_entries(CA, v.s[j], v.kx[j], v.ky[j])
        step = _apply(rot, p)
        pos = [pos[i] + step[i] for i in range(3)]
        rot = _matmul(rot, r)
        if sec.connector:
            pos = [pos[i] + sec.connector * rot[i][2] for i in range(3)]
    return out


def backbone_points(v: ShapeVariables, points_per_section) -> list[list]:
    """Points evenly spaced in arc length along every section, both ends included, in the world frame.

    Parameters
    ----------
    v : ShapeVariables
    points_per_section : int or sequence of int
        Points per section (>= 2), the same for all or one count per section.

    Returns
    -------
    points : list of list of casadi.SX
        ``points[j][k]`` is the k-th point (an SX column of 3) of section j.
    """
    n = v.robot.n_sections
    counts = [points_per_section] * n if isinstance(points_per_section, int) else list(points_per_section)
    out = []
    for j, (rot, pos) in enumerate(section_bases(v)):
        section_points = []
        for k in range(counts[j]):
            u = k / (counts[j] - 1)
            _, p = arc_entries(CA, v.s[j] * u, v.kx[j], v.ky[j])
            local = _apply(rot, p)
            section_points.append(ca.vertcat(*[pos[i] + local[i] for i in range(3)]))
        out.append(section_points)
    return out


#: Pairs of trunk points at least this many times the sum of their trunk radii apart along the backbone
#: must be that sum apart in space (> pi / 2: a trunk that bends no tighter than its own radius keeps such
#: neighbours apart by itself, so only a trunk that curls back onto itself breaks it).
SELF_ARC = 1.6


def shortest_trunk_length(section) -> float:
    """Lower bound (m) on a section's trunk length s over its length box.

    ``s >= length_min`` whenever the cables leave no gap wider than 180 deg (some cable is then on the inner
    half of every bend, so it is no longer than the backbone); otherwise every cable may be on the outer
    half, where ``l = s (1 - kappa d cos) <= s (1 + kappa_max d)``.
    """
    angles = sorted(float(a) % (2 * math.pi) for a in section.cable_angles)
    gaps = [b - a for a, b in itertools.pairwise(angles)] + [angles[0] + 2 * math.pi - angles[-1]]
    if max(gaps) <= math.pi + 1e-12:
        return section.length_min
    return section.length_min / (1.0 + kappa_max(section) * section.radius)


def trunk_samples(v: ShapeVariables, counts, connector_spacing: float) -> list[tuple]:
    """Sample points along the whole trunk, connectors included, base to tip.

    Returns
    -------
    samples : list of (point, radius, arc_lower, label)
        ``point`` a casadi.SX column of 3 (world frame, m); ``radius`` the trunk radius there (m; at a
        section's base the larger of its own and the previous section's); ``arc_lower`` a lower bound (m) on
        its arc length from the base that is exact up to a common offset between any two samples (from
        :func:`shortest_trunk_length`), so ``arc_lower[b] - arc_lower[a]`` bounds their separation along the
        backbone from below; ``label`` e.g. "section 2 point 3".
    """
    sections = v.robot.sections
    points = backbone_points(v, counts)
    out, arc = [], 0.0
    for j, pts in enumerate(points):
        sec, s_low = sections[j], shortest_trunk_length(sections[j])
        last = len(pts) - 1
        for k, q in enumerate(pts):
            radius = max(sec.outer_radius, sections[j - 1].outer_radius) if j and k == 0 else sec.outer_radius
            out.append((q, radius, arc + s_low * k / last, f"section {j + 1} point {k + 1}"))
        arc += s_low
        if sec.connector and j + 1 < len(points):
            pieces = max(1, math.ceil(sec.connector / connector_spacing))
            for k in range(1, pieces):
                q = pts[-1] + (points[j + 1][0] - pts[-1]) * (k / pieces)
                out.append((q, sec.outer_radius, arc + sec.connector * k / pieces, f"connector {j + 1} point {k}"))
        arc += sec.connector
    return out


def self_clearance_rows(samples) -> list[tuple]:
    """Constraint rows ``|p_a - p_b|^2 / (r_a + r_b)^2 >= 1`` for every pair of :func:`trunk_samples` at least
    :data:`SELF_ARC` ``(r_a + r_b)`` apart along the backbone (the trunk does not pass through itself)."""
    rows = []
    for a, (qa, ra, arc_a, label_a) in enumerate(samples):
        for qb, rb, arc_b, label_b in samples[a + 1 :]:
            gap = ra + rb
            if arc_b - arc_a >= SELF_ARC * gap:
                rows.append((f"{label_a} clear of {label_b}", ca.sumsqr(qa - qb) / gap**2, 1.0, math.inf))
    return rows
