"""Points along the backbone as CasADi expressions (for terms that keep the trunk near or away from things)."""

from __future__ import annotations

import itertools
import math
from typing import NamedTuple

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
    for j, sym in enumerate(v.model.sections):
        out.append((rot, pos))
        r, p = arc_entries(CA, v.s[j], v.kx[j], v.ky[j])
        step = _apply(rot, p)
        pos = [pos[i] + step[i] for i in range(3)]
        rot = _matmul(rot, r)
        # (also for a connector of length 0, a parameter like any other: it adds exact zeros)
        pos = [pos[i] + sym.connector * rot[i][2] for i in range(3)]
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


class TrunkSample(NamedTuple):
    """One sample point of :func:`trunk_samples`.

    Attributes
    ----------
    point : casadi.SX, shape (3, 1)
        World frame (m).
    radius : casadi.SX
        The trunk radius there (m), from the model's parameters; at a section's base the larger of its own
        and the previous section's.
    arc_lower : float
        A lower bound (m) on its arc length from the base that is exact up to a common offset between any
        two samples (from :func:`shortest_trunk_length`), so ``arc_lower[b] - arc_lower[a]`` bounds their
        separation along the backbone from below.
    label : str
        E.g. "section 2 point 3".
    radius_value : float
        ``radius`` for this robot (m): which pairs :func:`self_clearance_rows` keeps apart is decided with
        it (the pairs are part of the grasp NLP's structure).
    """

    point: ca.SX
    radius: ca.SX
    arc_lower: float
    label: str
    radius_value: float


def trunk_samples(v: ShapeVariables, counts, connector_spacing: float) -> list[TrunkSample]:
    """Sample points along the whole trunk, connectors included, base to tip (see :class:`TrunkSample`).

    The number of connector samples, ``ceil(connector / connector_spacing)``, and the arc bounds are
    numbers of this robot that decide the structure of the rows built on the samples.
    """
    sections, symbols = v.robot.sections, v.model.sections
    points = backbone_points(v, counts)
    out, arc = [], 0.0
    for j, pts in enumerate(points):
        sec, sym, s_low = sections[j], symbols[j], shortest_trunk_length(sections[j])
        last = len(pts) - 1
        for k, q in enumerate(pts):
            if j and k == 0:
                radius = ca.fmax(sym.outer_radius, symbols[j - 1].outer_radius)
                value = max(sec.outer_radius, sections[j - 1].outer_radius)
            else:
                radius, value = sym.outer_radius, sec.outer_radius
            out.append(TrunkSample(q, radius, arc + s_low * k / last, f"section {j + 1} point {k + 1}", value))
        arc += s_low
        if sec.connector and j + 1 < len(points):
            pieces = max(1, math.ceil(sec.connector / connector_spacing))
            for k in range(1, pieces):
                q = pts[-1] + (points[j + 1][0] - pts[-1]) * (k / pieces)
                out.append(
                    TrunkSample(
                        q,
                        sym.outer_radius,
                        arc + sec.connector * k / pieces,
                        f"connector {j + 1} point {k}",
                        sec.outer_radius,
                    )
                )
        arc += sec.connector
    return out


def self_clearance_rows(samples: list[TrunkSample]) -> list[tuple]:
    """Constraint rows ``|p_a - p_b|^2 / (r_a + r_b)^2 >= 1`` for every pair of :func:`trunk_samples` at least
    :data:`SELF_ARC` ``(r_a + r_b)`` apart along the backbone (the trunk does not pass through itself)."""
    rows = []
    for a, first in enumerate(samples):
        for second in samples[a + 1 :]:
            if second.arc_lower - first.arc_lower >= SELF_ARC * (first.radius_value + second.radius_value):
                gap = first.radius + second.radius
                rows.append(
                    (
                        f"{first.label} clear of {second.label}",
                        ca.sumsqr(first.point - second.point) / gap**2,
                        1.0,
                        math.inf,
                    )
                )
    return rows
