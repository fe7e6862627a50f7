"""The closed-form clearances of one shape in plain ``math`` (numpy's per-call overhead dominates at this size).

The same pieces and formulas as :mod:`planner.environment._arcs`, on Python floats: a shape of three sections
is six pieces, and the mount plane over them costs a few microseconds this way against tens with arrays.
"""

from __future__ import annotations

import math

import numpy as np

from planner.environment._arcs import STRAIGHT_BELOW, TWO_PI, Pieces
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
    3-tuples (see :class:`planner.environment._arcs.Pieces`)."""
    x, y, z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
    p = (0.0, 0.0, 0.0)
    arc = 0.0
    out = []
    for (s, kappa, phi), section in zip(rows, robot.sections):
        r = section.outer_radius
        cp, sp = math.cos(phi), math.sin(phi)
        e = (x[0] * cp + y[0] * sp, x[1] * cp + y[1] * sp, x[2] * cp + y[2] * sp)
        b = (x[0] * sp - y[0] * cp, x[1] * sp - y[1] * cp, x[2] * sp - y[2] * cp)
        out.append((p, z, e, kappa, s, arc, r))
        arc += s
        theta = kappa * s
        inward, forward = kappa * s * s * _bow(theta), s * _sinc(theta)
        p = tuple(p[i] - inward * e[i] + forward * z[i] for i in range(3))
        ct, st = math.cos(theta), math.sin(theta)
        z, e = (
            tuple(ct * z[i] - st * e[i] for i in range(3)),
            tuple(ct * e[i] + st * z[i] for i in range(3)),
        )
        x = tuple(e[i] * cp + b[i] * sp for i in range(3))
        y = tuple(e[i] * sp - b[i] * cp for i in range(3))
        if section.connector:
            out.append((p, z, e, 0.0, section.connector, arc, r))
            arc += section.connector
            p = tuple(p[i] + section.connector * z[i] for i in range(3))
    return out


def mount_clearance_from_pieces(pieces, point, normal, exempt: float = 0.0) -> float:
    """:func:`planner.environment._arcs.mount_clearance_from_pieces` for one shape's pieces (floats)."""
    best = math.inf
    for p, t, e, kappa, length, start, r in pieces:
        low = max(exempt - start, 0.0)
        if low > length:
            continue
        a = (p[0] - point[0]) * normal[0] + (p[1] - point[1]) * normal[1] + (p[2] - point[2]) * normal[2]
        c, b = _dot(t, normal), -_dot(e, normal)

        def lowest(u, a=a, b=b, c=c, kappa=kappa, r=r):
            theta = kappa * u
            across = b * math.sin(theta) + c * math.cos(theta)
            up = a + b * kappa * u * u * _bow(theta) + c * u * _sinc(theta)
            return up - r * math.sqrt(max(1.0 - across * across, 0.0))

        best = min(best, lowest(low), lowest(length))
        if kappa > 0.0:
            delta = math.atan2(c, b)
            lo, hi = kappa * low, kappa * length
            for shift in (0.0, math.pi) if kappa * r >= 1.0 else (0.0,):
                theta = TWO_PI * math.ceil((lo + delta - shift) / TWO_PI) - delta + shift
                while theta <= hi:
                    best = min(best, lowest(min(max(theta / kappa, low), length)))
                    theta += TWO_PI
    return best


def sphere_distances_from_pieces(pieces, center) -> list[float]:
    """:func:`planner.environment._arcs.sphere_distance_from_pieces` for one shape's pieces (floats)."""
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
    """One shape's pieces (floats) as :class:`planner.environment._arcs.Pieces` of arrays."""
    columns = list(zip(*pieces))
    return Pieces(*(np.array(column, dtype=float) for column in columns))
