"""Constraint rows that keep the trunk clear of an environment, with the obstacles as NLP parameters.

The trunk is sampled at backbone points ``h <= r`` apart (``r`` the trunk radius:
:func:`planner.nlp.environment_counts`), each kept ``r + margin + pad`` from every obstacle. Between two samples the
swept trunk is covered by the two balls of radius ``R = r + margin`` up to ``R - sqrt(R^2 - h^2 / 4) <=
h^2 / (8 R)``, at most an eighth of the trunk radius; the numpy check (2 mm spacing) finds what remains and
the planner solves again with ``pad`` raised by it.

Obstacles are parameters in fixed slots, so one compiled NLP serves every environment up to its capacity:
a sphere is a capsule whose ends coincide, an unused slot holds a point-sized obstacle :data:`FAR` metres
away. Rows are scaled to ``>= 1``: ``|p - segment| / (R_obstacle + r + margin + pad)`` for capsules (the
distance, not its square: its gradient has unit length even deep inside an obstacle),
``signed_distance / (r + margin + pad)`` for boxes. The mount row keeps the lowest point of the trunk's
cross-section (the disc of radius ``r`` across the tangent ``t``) above the plane,
``n . p - offset - pad >= r sqrt(1 - (n . t)^2 + e^2)`` (``e`` = :data:`MOUNT_SMOOTHING` bounds the slope
of the square root where the trunk stands straight up, and makes the row stricter by at most ``r e``); the
robot's base itself stands on it and has no row.

Parameter layout (:func:`environment_parameters` fills it): per capsule slot ``a (3), b (3), radius +
margin (1)``; per box slot ``center (3), rotation (9, row-major), half extents (3), margin (1)``; the mount
``normal (3), offset (1), its pad (1)``; the obstacles' ``pad (1)``.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from planner.environment import Box, Capsule, Sphere
from planner.formulas import CA, arc_entries
from planner.nlp._points import section_bases
from planner.nlp._variables import ShapeVariables

#: Where unused obstacle slots are put (m from the base).
FAR = 1.0e3
CAPSULE_WIDTH = 7
BOX_WIDTH = 16
MOUNT_WIDTH = 5
#: Smoothing of the mount rows' cross-section term (see the module notes).
MOUNT_SMOOTHING = 0.02
#: Obstacle slot capacities of the NLPs: an environment gets the smallest that holds it.
SLOT_SIZES = (0, 4, 16, 64, 256)


def environment_slots(environment) -> tuple[int, int] | None:
    """Slot capacities ``(capsules, boxes)`` for ``environment`` (spheres take capsule slots); ``None`` when it
    holds nothing to keep clear of (no obstacles, no mount)."""
    if environment.mount is None and not environment.obstacles:
        return None
    boxes = sum(isinstance(o, Box) for o in environment.obstacles)
    capsules = len(environment.obstacles) - boxes
    return tuple(next(size for size in SLOT_SIZES if size >= count) for count in (capsules, boxes))


def parameter_count(capsules: int, boxes: int) -> int:
    """Length of the parameter block of :func:`environment_rows` with these capacities."""
    return CAPSULE_WIDTH * capsules + BOX_WIDTH * boxes + MOUNT_WIDTH + 1


def _samples(v: ShapeVariables, counts) -> list[tuple]:
    """(point, tangent, radius, is_base) along every section and connector (world frame).

    Each section's samples are computed together (CasADi operations on a column of the sample lengths: the
    same expression per sample as one at a time, in a fraction of the Python calls)."""
    out = []
    for j, (rot, pos) in enumerate(section_bases(v)):
        sym, pieces = v.model.sections[j], v.model.layout.sections[j].connector_pieces
        fractions = ca.DM([k / (counts[j] - 1) for k in range(counts[j])])
        r, p = arc_entries(CA, v.s[j] * fractions, v.kx[j], v.ky[j])
        points = [pos[i] + sum(rot[i][m] * p[m] for m in range(3)) for i in range(3)]
        tangents = [sum(rot[i][m] * r[m][2] for m in range(3)) for i in range(3)]
        for k in range(counts[j]):
            point = ca.vertcat(*[points[i][k] for i in range(3)])
            tangent = ca.vertcat(*[tangents[i][k] for i in range(3)])
            out.append((point, tangent, sym.outer_radius, j == 0 and k == 0))
        if pieces:
            end, tangent = out[-1][0], out[-1][1]
            for k in range(1, pieces + 1):
                out.append((end + tangent * (sym.connector * k / pieces), tangent, sym.outer_radius, False))
    return out


def environment_rows(v: ShapeVariables, params, capsules: int, boxes: int) -> list[tuple]:
    """Rows ``(name, g, 1 or 0, inf)`` keeping the trunk clear of ``capsules`` capsule slots, ``boxes`` box
    slots and the mount, reading obstacles from ``params`` (a casadi.SX of :func:`parameter_count`)."""
    samples = _samples(v, [sec.environment_samples for sec in v.model.layout.sections])
    at = CAPSULE_WIDTH * capsules + BOX_WIDTH * boxes
    normal, offset, mount_pad, pad = params[at : at + 3], params[at + 3], params[at + 4], params[at + 5]
    rows = []
    for c in range(capsules):
        block = params[CAPSULE_WIDTH * c : CAPSULE_WIDTH * (c + 1)]
        a, b, reach = block[0:3], block[3:6], block[6]
        ab = b - a
        denom = ca.fmax(ca.dot(ab, ab), 1e-12)
        for k, (q, _, radius, base) in enumerate(samples):
            if base:
                continue
            t = ca.fmin(ca.fmax(ca.dot(q - a, ab) / denom, 0.0), 1.0)
            distance = ca.sqrt(ca.sumsqr(q - a - t * ab) + 1e-18)
            rows.append((f"capsule slot {c} at sample {k}", distance / (reach + radius + pad), 1.0, math.inf))
    for m in range(boxes):
        block = params[CAPSULE_WIDTH * capsules + BOX_WIDTH * m :][:BOX_WIDTH]
        center, rot, half, margin = block[0:3], ca.reshape(block[3:12], 3, 3).T, block[12:15], block[15]
        for k, (q, _, radius, base) in enumerate(samples):
            if base:
                continue
            local = ca.mtimes(rot.T, q - center)
            e = ca.fabs(local) - half
            outside = ca.sqrt(ca.sumsqr(ca.fmax(e, 0.0)) + 1e-18)
            inside = ca.fmin(ca.fmax(ca.fmax(e[0], e[1]), e[2]), 0.0)
            rows.append((f"box slot {m} at sample {k}", (outside + inside) / (radius + margin + pad), 1.0, math.inf))
    for k, (q, tangent, radius, base) in enumerate(samples):
        if base:
            continue
        # the square root's slope is unbounded where the trunk stands straight up (as every cold start does):
        # smoothed by MOUNT_SMOOTHING, which only makes the row stricter (by at most r * MOUNT_SMOOTHING)
        across = ca.sqrt(ca.fmax(1.0 - ca.dot(normal, tangent) ** 2, 0.0) + MOUNT_SMOOTHING**2)
        height = ca.dot(normal, q) - offset - radius * across - mount_pad
        rows.append((f"mount at sample {k}", height / radius, 0.0, math.inf))
    return rows


def environment_parameters(
    environment, capsules: int, boxes: int, pad: float = 0.0, mount_pad: float | None = None
) -> np.ndarray:
    """The parameter block of :func:`environment_rows` for ``environment`` (its obstacles must fit the slots):
    the obstacles' samples kept ``pad`` (m) farther, the mount's ``mount_pad`` (default: ``pad``)."""
    caps = [o for o in environment.obstacles if isinstance(o, (Sphere, Capsule))]
    bxs = [o for o in environment.obstacles if isinstance(o, Box)]
    if len(caps) > capsules or len(bxs) > boxes:
        raise ValueError(f"{len(caps)} capsules and {len(bxs)} boxes do not fit {capsules} and {boxes} slots")
    out = []
    for o in caps:
        a, b = (o.center, o.center) if isinstance(o, Sphere) else (o.a, o.b)
        out += [*a, *b, o.radius + environment.margin_of(o)]
    out += [FAR, FAR, FAR, FAR, FAR, FAR, 0.0] * (capsules - len(caps))
    for o in bxs:
        out += [*o.center, *o.matrix.ravel(), *o.half_extents, environment.margin_of(o)]
    out += [FAR, FAR, FAR, *np.eye(3).ravel(), 1e-3, 1e-3, 1e-3, 0.0] * (boxes - len(bxs))
    mount = environment.mount
    if mount is None:
        out += [0.0, 0.0, 1.0, -FAR]
    else:
        n = np.asarray(mount.normal)
        out += [*n, float(n @ np.asarray(mount.point))]
    out += [pad if mount_pad is None else mount_pad, pad]
    return np.asarray(out, dtype=float)
