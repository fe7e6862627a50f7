"""The closed-form clearances of one shape in plain ``math`` (numpy's per-call overhead dominates at this size).

The same pieces and formulas as :mod:`planner.clearance.arcs`, on Python floats: a shape of three sections
is six pieces, and the mount plane over them costs a few microseconds this way against tens with arrays.
"""

from __future__ import annotations

import math

import numpy as np

from planner.clearance.arcs import STRAIGHT_BELOW, TWO_PI, Pieces
from planner.errors import ANGLE_MAX
from planner.kinematics import check_config

#: Below this |theta| the series of sinc and B are used (first omitted term below 1e-20).
_SERIES_BELOW = 1e-3


def _sinc(theta: float) -> float:
    if abs(theta) < _SERIES_BELOW:
        sq = theta * theta
        return 1.0 - sq / 6.0 + sq * sq / 120.0
    return math.sin(theta) / theta


def _bow(theta: float) -> float:
    half = _sinc(0.5 * theta)
    return 0.5 * half * half


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def rows_from_configs(robot, config) -> list:
    """Shapes ``config`` (n_sections, 3) or (K, n_sections, 3) as nested lists of floats, checked as
    :func:`planner.kinematics.check_config` checks them (which raises, naming the entry, on anything it
    would refuse)."""
    array = config if isinstance(config, np.ndarray) else np.asarray(config, dtype=float)
    rows = array.tolist()
    shapes = [rows] if array.ndim == 2 else rows
    good = array.ndim in (2, 3) and array.shape[-2:] == (robot.n_sections, 3)
    for shape in shapes if good else ():
        for s, kappa, phi in shape:
            if not (0.0 < s < math.inf and 0.0 <= kappa < math.inf and abs(phi) <= ANGLE_MAX):
                good = False
                break
    if not good:
        check_config(config, robot.n_sections)
        rows = np.asarray(config, dtype=float).tolist()
    return rows


def pieces_from_rows(robot, rows) -> list[tuple]:
    """The pieces of one shape: ``(point, tangent, bend, kappa, length, start, radius)`` each, vectors as
    3-tuples (see :class:`planner.clearance.arcs.Pieces`)."""
    x0, x1, x2, y0, y1, y2, z0, z1, z2 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    p0 = p1 = p2 = 0.0
    arc = 0.0
    out = []
    for (s, kappa, phi), section in zip(rows, robot.sections):
        r = section.outer_radius
        cp, sp = math.cos(phi), math.sin(phi)
        e0, e1, e2 = x0 * cp + y0 * sp, x1 * cp + y1 * sp, x2 * cp + y2 * sp
        b0, b1, b2 = x0 * sp - y0 * cp, x1 * sp - y1 * cp, x2 * sp - y2 * cp
        out.append(((p0, p1, p2), (z0, z1, z2), (e0, e1, e2), kappa, s, arc, r))
        arc += s
        theta = kappa * s
        inward, forward = kappa * s * s * _bow(theta), s * _sinc(theta)
        p0, p1, p2 = p0 - inward * e0 + forward * z0, p1 - inward * e1 + forward * z1, p2 - inward * e2 + forward * z2
        ct, st = math.cos(theta), math.sin(theta)
        z0, z1, z2, e0, e1, e2 = (
            ct * z0 - st * e0,
            ct * z1 - st * e1,
            ct * z2 - st * e2,
            ct * e0 + st * z0,
            ct * e1 + st * z1,
            ct * e2 + st * z2,
        )
        x0, x1, x2 = e0 * cp + b0 * sp, e1 * cp + b1 * sp, e2 * cp + b2 * sp
        y0, y1, y2 = e0 * sp - b0 * cp, e1 * sp - b1 * cp, e2 * sp - b2 * cp
        if section.connector:
            c = section.connector
            out.append(((p0, p1, p2), (z0, z1, z2), (e0, e1, e2), 0.0, c, arc, r))
            arc += c
            p0, p1, p2 = p0 + c * z0, p1 + c * z1, p2 + c * z2
    return out


def tip_from_pieces(pieces) -> tuple[tuple, tuple]:
    """The tip (point and tangent, 3-tuples) at the end of one shape's last piece: the origin and z axis of
    :func:`planner.tip_transform` of the shape the pieces are of."""
    p, t, e, kappa, length, _, _ = pieces[-1]
    theta = kappa * length
    inward, forward = kappa * length * length * _bow(theta), length * _sinc(theta)
    ct, st = math.cos(theta), math.sin(theta)
    point = (
        p[0] - inward * e[0] + forward * t[0],
        p[1] - inward * e[1] + forward * t[1],
        p[2] - inward * e[2] + forward * t[2],
    )
    return point, (ct * t[0] - st * e[0], ct * t[1] - st * e[1], ct * t[2] - st * e[2])


def _lowest(a: float, b: float, c: float, kappa: float, r: float, u: float) -> float:
    """Height of the lowest point of the cross-section at arc ``u`` of a piece (see the module of the arcs)."""
    theta = kappa * u
    st, ct = math.sin(theta), math.cos(theta)
    if abs(theta) < _SERIES_BELOW:
        sq = theta * theta
        sinc, bow = 1.0 - sq / 6.0 + sq * sq / 120.0, 0.5 - sq / 24.0 + sq * sq / 720.0
    else:
        half = math.sin(0.5 * theta) / (0.5 * theta)
        sinc, bow = st / theta, 0.5 * half * half
    across = b * st + c * ct
    return a + b * kappa * u * u * bow + c * u * sinc - r * math.sqrt(max(1.0 - across * across, 0.0))


def mount_clearance_from_pieces(pieces, point, normal, exempt: float = 0.0) -> float:
    """:func:`planner.clearance.arcs.mount_clearance_from_pieces` for one shape's pieces (floats)."""
    best = math.inf
    n0, n1, n2 = normal
    for p, t, e, kappa, length, start, r in pieces:
        low = exempt - start if exempt > start else 0.0
        if low > length:
            continue
        a = (p[0] - point[0]) * n0 + (p[1] - point[1]) * n1 + (p[2] - point[2]) * n2
        c, b = t[0] * n0 + t[1] * n1 + t[2] * n2, -(e[0] * n0 + e[1] * n1 + e[2] * n2)
        best = min(best, _lowest(a, b, c, kappa, r, low), _lowest(a, b, c, kappa, r, length))
        if kappa > 0.0:
            delta = math.atan2(c, b)
            lo, hi = kappa * low, kappa * length
            for shift in (0.0, math.pi) if kappa * r >= 1.0 else (0.0,):
                theta = TWO_PI * math.ceil((lo + delta - shift) / TWO_PI) - delta + shift
                while theta <= hi:
                    best = min(best, _lowest(a, b, c, kappa, r, min(max(theta / kappa, low), length)))
                    theta += TWO_PI
    return best


def sphere_distances_from_pieces(pieces, center) -> list[float]:
    """:func:`planner.clearance.arcs.sphere_distance_from_pieces` for one shape's pieces (floats)."""
    out = []
    for p, t, e, kappa, length, _, _ in pieces:
        d = (center[0] - p[0], center[1] - p[1], center[2] - p[2])
        dt, de, dd = _dot(d, t), _dot(d, e), _dot(d, d)

        def squared(u, dt=dt, de=de, dd=dd, kappa=kappa):
            theta = kappa * u
            return dd + 2.0 * u * u * _bow(theta) * (1.0 + kappa * de) - 2.0 * dt * u * _sinc(theta)

        best = min(dd, squared(length))
        if kappa < STRAIGHT_BELOW:
            best = min(best, squared(min(max(dt, 0.0), length)))
        else:
            theta, hi = math.atan2(kappa * dt, 1.0 + kappa * de) % TWO_PI, kappa * length
            while theta <= hi:
                best = min(best, squared(theta / kappa))
                theta += TWO_PI
        out.append(math.sqrt(max(best, 0.0)))
    return out


def arrays_from_pieces(pieces) -> Pieces:
    """One shape's pieces (floats) as :class:`planner.clearance.arcs.Pieces` of arrays."""
    columns = list(zip(*pieces))
    return Pieces(*(np.array(column, dtype=float) for column in columns))
