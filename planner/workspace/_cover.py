"""A certified cover of one section's arc-end workspace, for distance lower bounds.

An arc ``(s, kappa, phi)`` ends at azimuth ``phi + pi``, at polar angle
``alpha = (theta / 2) mod pi`` from the base z axis (``theta = kappa s``) and at distance
``r = s |sinc(theta / 2)|`` (the chord) from the base. Its cable lengths are
``l_i = g(theta) (s + theta d f_i(phi))`` with ``g = sinc(theta / 2n)`` (1 for intrinsic
sections; :func:`planner.formulas.guide_factor`) and ``f_i = cos(psi_i - phi)``. Inside the
length box they give, for every shape with ``theta`` in ``[ta, tb]`` and ``phi`` in an
interval,

    s <= l_max / g(tb) - ta d min f_max,     s >= l_min / g(ta) + ta d min |f_min|

(the paper's eq. (14) in its theta form, bounded over the cell; ``g`` decreases on the
domain ``theta <= pi n``). So every arc end lies in one of the cells
``{azimuth in sector k, alpha in [a_lo, a_hi], r in [r_lo, r_hi]}`` built here: a cover that
is conservative by construction (every bound is taken at the cell's worst corner), not a
sample. ``min f_max`` over an interval of phi is exact: f_max is the cosine of the angle
to the nearest cable, so its minimum is at an end of the interval or at a mid-angle between
two cables inside it.

The distance from a point to a cell is a lower bound of its distance to every arc end in
the cell: for a cell in a sector at angular distance Delta from the point's azimuth the
point is compared with the cell turned to azimuth Delta, which is nearer than any azimuth
in the sector (the section's own sector has Delta = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.formulas import NP, guide_factor
from planner.limits import f_extremes
from planner.model import Section

#: Azimuth sectors of the cover (5 deg each).
SECTORS = 72
#: Width of a cell in bend angle theta (rad): about 3 mm at half a metre.
THETA_STEP = 0.01
#: Cells per group of the two-level query.
GROUP = 32
# Groups whose fine cells are evaluated first.
_FIRST_GROUPS = 4


def _min_f_max(section: Section, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact minimum of f_max(phi) = max_i cos(psi_i - phi) over each interval [a, b] (arrays, b - a < 2 pi)."""
    out = np.minimum(f_extremes(section, a)[1], f_extremes(section, b)[1])
    for mid in section.psi + math.pi / section.n_cables:  # f_max is smallest half-way between two cables
        first = mid + 2.0 * math.pi * np.ceil((a - mid) / (2.0 * math.pi))  # the first image of mid >= a
        inside = first <= b
        if np.any(inside):
            out = np.where(inside, np.minimum(out, f_extremes(section, np.where(inside, first, a))[1]), out)
    return out


def _abs_sin_range(xa: np.ndarray, xb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest |sin x| over each interval [xa, xb] (exact)."""
    sa, sb = np.abs(np.sin(xa)), np.abs(np.sin(xb))
    peak = np.floor(xa / math.pi - 0.5) < np.floor(xb / math.pi - 0.5)  # contains pi/2 + k pi
    zero = np.floor(xa / math.pi) < np.floor(xb / math.pi)  # contains a k pi after xa
    return np.where(zero, 0.0, np.minimum(sa, sb)), np.where(peak, 1.0, np.maximum(sa, sb))


def _theta_edges(section: Section, step: float) -> np.ndarray:
    """Bin edges in theta from 0 to a bound no feasible arc exceeds, with every multiple of 2 pi an edge.

    The lengths of the f_max and f_min cables differ by ``g theta d (f_max - f_min) <= span`` with
    ``f_max - f_min >= 2 cos(pi / N)`` and ``g >= 2 / pi`` on the tendon domain ``theta <= pi n``.
    """
    span = section.length_max - section.length_min
    bound = span / (2.0 * section.radius * math.cos(math.pi / section.n_cables))
    if section.is_tendon:
        bound = min(bound * math.pi / 2.0, math.pi * section.guides)
    turns = np.arange(2.0 * math.pi, bound, 2.0 * math.pi)
    return np.unique(np.concatenate([np.arange(0.0, bound, step), turns, [bound]]))


@dataclass(frozen=True, eq=False)
class ArcEndCover:
    """Cells covering every feasible arc end of one section, grouped for a two-level nearest search.

    Attributes
    ----------
    section : Section
    width : float
        Angular width of an azimuth sector (rad).
    sector_mid : ndarray, shape (K,)
        Mid azimuth of each sector (rad).
    sector, r_lo, r_hi, a_lo, a_hi : ndarray, shape (G, GROUP)
        Per group of cells: the sector index, radius range (m) and polar angle range (rad) of each
        cell (a sector's last group is padded with copies of its last cell).
    group : tuple of ndarray, each shape (G,)
        ``(sector, r_lo, r_hi, a_lo, a_hi)`` of the hull of each group.
    edges, group_edges : tuple of ndarray
        ``(cos a_lo, sin a_lo, cos a_hi, sin a_hi)`` of the cells and of the group hulls.
    """

    section: Section
    width: float
    sector_mid: np.ndarray
    sector: np.ndarray
    r_lo: np.ndarray
    r_hi: np.ndarray
    a_lo: np.ndarray
    a_hi: np.ndarray
    group: tuple
    edges: tuple
    group_edges: tuple

    @classmethod
    def build(cls, section: Section, *, sectors: int = SECTORS, theta_step: float = THETA_STEP) -> ArcEndCover:
        """The cover of ``section``'s arc ends (a few milliseconds)."""
        width = 2.0 * math.pi / sectors
        start = -math.pi + width * np.arange(sectors)  # azimuth of the arc end = phi + pi
        f_max_lo = _min_f_max(section, start - math.pi, start - math.pi + width)  # (K,)
        f_min_abs_lo = _min_f_max(section, start, start + width)  # |f_min(phi)| = f_max(phi + pi)
        edges = _theta_edges(section, theta_step)
        ta, tb = edges[None, :-1], edges[None, 1:]
        if section.is_tendon:
            g_a, g_b = guide_factor(NP, 1.0, ta * ta, section.guides), guide_factor(NP, 1.0, tb * tb, section.guides)
        else:
            g_a = g_b = 1.0
        d = section.radius
        s_hi = section.length_max / g_b - ta * d * f_max_lo[:, None]
        s_lo = section.length_min / g_a + ta * d * f_min_abs_lo[:, None]
        sin_lo, sin_hi = _abs_sin_range(ta / 2.0, tb / 2.0)
        sinc_hi = np.minimum(1.0, np.divide(sin_hi, ta / 2.0, out=np.ones_like(ta), where=ta > 0))
        r_hi = s_hi * sinc_hi
        r_lo = s_lo * (sin_lo / (tb / 2.0))
        a_lo = np.mod(ta / 2.0, math.pi)
        a_hi = np.mod(tb / 2.0, math.pi)
        a_hi = np.where(a_hi < a_lo, math.pi, a_hi)  # the bin ends at a multiple of 2 pi in theta
        shape = np.broadcast_shapes(s_hi.shape, a_lo.shape)
        keep = s_lo <= s_hi
        k = np.broadcast_to(np.arange(sectors)[:, None], shape)[keep]
        cells = [k] + [np.broadcast_to(x, shape)[keep] for x in (r_lo, r_hi, a_lo, a_hi)]
        padded = _grouped(cells, GROUP)
        hull = (
            padded[0][:, 0],
            np.min(padded[1], axis=1),
            np.max(padded[2], axis=1),
            np.min(padded[3], axis=1),
            np.max(padded[4], axis=1),
        )
        edges, group_edges = _trig(padded[3], padded[4]), _trig(hull[3], hull[4])
        return cls(section, width, start + 0.5 * width, *padded, hull, edges, group_edges)

    def distance_lower_bound(self, point: np.ndarray) -> float:
        """A lower bound (m) of the distance from ``point`` (3,) to every feasible arc end of the section.

        0 when the point may lie inside the cover. Two levels: the hulls of the groups first,
        then the cells of every group whose hull is nearer than the best cell found.
        """
        x, y, z = (float(c) for c in point)
        rho = math.hypot(x, y)
        gap = np.abs(np.angle(np.exp(1j * (math.atan2(y, x) - self.sector_mid))))
        delta = np.maximum(gap - 0.5 * self.width, 0.0)
        u = rho * np.cos(delta)  # the point turned to each sector's nearest azimuth, in the half-plane
        seen = (np.hypot(u, z), np.arctan2(u, z), rho * np.sin(delta))  # per sector: radius, angle, offset
        seen = (*seen, np.cos(seen[1]), np.sin(seen[1]))
        sec, r_lo, r_hi, a_lo, a_hi = self.group
        coarse = _cell_distances([v[sec] for v in seen], r_lo, r_hi, a_lo, a_hi, self.group_edges)
        first = np.argpartition(coarse, min(_FIRST_GROUPS, len(coarse) - 1))[:_FIRST_GROUPS]
        best = float(np.min(self._fine(first, seen)))
        coarse[first] = np.inf  # done
        rest = np.nonzero(coarse < best)[0]
        if len(rest):
            best = min(best, float(np.min(self._fine(rest, seen))))
        return best

    def _fine(self, groups: np.ndarray, seen) -> np.ndarray:
        sec = self.sector[groups]
        return _cell_distances(
            [v[sec] for v in seen],
            self.r_lo[groups],
            self.r_hi[groups],
            self.a_lo[groups],
            self.a_hi[groups],
            tuple(e[groups] for e in self.edges),
        )


def _trig(a_lo: np.ndarray, a_hi: np.ndarray) -> tuple:
    return np.cos(a_lo), np.sin(a_lo), np.cos(a_hi), np.sin(a_hi)


def _grouped(cells: list, size: int) -> list:
    """Cells (sorted by sector, then theta) in rows of ``size`` that never mix sectors.

    A sector's last row is padded with copies of its last cell (a copy changes no minimum).
    """
    sector = cells[0]
    rows = []
    for k in np.unique(sector):
        idx = np.nonzero(sector == k)[0]
        pad = (-len(idx)) % size
        rows.append(np.concatenate([idx, np.full(pad, idx[-1])]).reshape(-1, size))
    index = np.concatenate(rows)
    return [np.ascontiguousarray(values[index]) for values in cells]


def _cell_distances(seen, r_lo, r_hi, a_lo, a_hi, edges) -> np.ndarray:
    """Distance (m) from a point of the half-plane, lifted out of it, to each annular cell.

    ``seen`` is the point per cell: its radius and polar angle in the half-plane, its offset
    out of the plane, and the cosine and sine of the angle.
    """
    rq, aq, off, cq, sq = seen
    radial = np.maximum(np.maximum(r_lo - rq, rq - r_hi), 0.0)
    # Outside the angular range the nearest point lies on one of the two radial edges.
    to_edge = []
    for cos_e, sin_e in ((edges[0], edges[1]), (edges[2], edges[3])):
        c = cq * cos_e + sq * sin_e  # cos(aq - edge)
        t = np.minimum(np.maximum(rq * c, r_lo), r_hi)
        to_edge.append(np.maximum(rq * rq + t * t - 2.0 * rq * t * c, 0.0))
    d2 = np.where((aq >= a_lo) & (aq <= a_hi), radial * radial, np.minimum(to_edge[0], to_edge[1]))
    return np.sqrt(d2 + off * off)
