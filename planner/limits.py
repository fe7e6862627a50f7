"""Actuator-length limits of one section: the analysis of paper Sec. II, any N.

Every function is pure and vectorised: ``phi``, ``s`` and ``kappa`` broadcast
against each other like numpy operands, and a 0-d input gives a numpy scalar.
Units are SI: m, 1/m, rad; a ``phi`` of more than a full turn is refused as
degrees (:func:`planner.errors.check_radians`).

Model
-----
Cable (actuator) i of a section sits at angle ``psi_i`` (common frame) and
radius d; with f_i(phi) = cos(psi_i - phi) its length is

    l_i = A(s, kappa) * (1 + kappa d f_i(phi)),   A = s * sinc(kappa s / (2 n)),

with ``A = s`` for intrinsic sections (n -> inf). At fixed (s, kappa, phi) the
lengths increase linearly with f_i, so only the cables with
``f_min = min_i f_i`` and ``f_max = max_i f_i`` can reach a limit; for N >= 3
equally spaced cables ``f_min < 0 < f_max``. A configuration is feasible when every length lies in
``[length_min, length_max]`` and, for tendon sections, the cable bends at
most 90 deg between guides (``kappa s <= pi n``, the domain of
:func:`planner.lengths_from_config`).

Feasible set, intrinsic (paper eqs. 3-14; eq. 14 corrected, see docs/conventions.md,
"Where the printed paper is wrong, and what we do")::

    length_min / (1 + kappa d f_min) <= s <= length_max / (1 + kappa d f_max)

Feasible set, tendon: the same bounds hold for the chord length A, and A is
increasing in s on ``0 <= kappa s <= pi n``, so
``s = (2n / kappa) asin(kappa A / (2n))`` maps them to bounds on s.

What is closed form and what numerical
--------------------------------------
Closed form for both actuations: :func:`f_extremes`, :func:`kappa_max_at`,
:func:`theta_max_at`, :func:`s_at_kappa_max`, :func:`s_range`. Closed form for
intrinsic sections only: :func:`kappa_max_at_s`, :func:`kappa_max`,
:func:`kappa_2max`. For tendon sections :func:`kappa_max_at_s` is a vectorised
bisection to machine precision, and :func:`kappa_max` / :func:`kappa_2max`
are a dense scan over phi with local refinement.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from planner._maxima import halfcell_maxima
from planner.errors import InvalidInputError, check_array, check_radians
from planner.model import Section

log = logging.getLogger(__name__)

__all__ = [
    "f_extremes",
    "kappa_2max",
    "kappa_max",
    "kappa_max_at",
    "kappa_max_at_s",
    "limits_summary",
    "s_at_kappa_max",
    "s_range",
    "theta_max_at",
]

# Bisection steps for tendon kappa_max_at_s: 2**-64 of the bracket, i.e. machine precision.
_BISECT_STEPS = 64
# Below this x, asin(x)/x uses its Taylor series (first omitted term ~ 5 x^6 / 112 < 1e-25).
_ASINC_SERIES_BELOW = 1e-4


# ---------------------------------------------------------------------------
# validation and small helpers
# ---------------------------------------------------------------------------


def _check_section(section) -> Section:
    if not isinstance(section, Section):
        raise InvalidInputError(f"section: expected a planner.Section, got {type(section).__name__}")
    return section


def _phi(phi) -> np.ndarray:
    return check_radians(check_array(phi, "phi"), "phi")


def _kappa(kappa) -> np.ndarray:
    arr = check_array(kappa, "kappa")
    if np.any(arr < 0):
        raise InvalidInputError(
            f"kappa: curvature must be >= 0 1/m (bend the other way with phi + pi), got min {arr.min():g}"
        )
    return arr


def _s(s) -> np.ndarray:
    arr = check_array(s, "s")
    if np.any(arr <= 0):
        raise InvalidInputError(f"s: trunk length must be > 0 m, got min {arr.min():g}")
    return arr


def _out(arr):
    """0-d arrays become numpy scalars; everything else is returned as is."""
    arr = np.asarray(arr, dtype=float)
    return arr[()] if arr.ndim == 0 else arr


def _broadcast(*arrays):
    try:
        return np.broadcast_arrays(*arrays)
    except ValueError as exc:
        shapes = ", ".join(str(np.shape(a)) for a in arrays)
        raise InvalidInputError(f"inputs: shapes {shapes} do not broadcast together") from exc


def _asinc(x):
    """asin(x)/x for 0 <= x <= 1 (clipped), 1 at x = 0, pi/2 at x = 1."""
    x = np.clip(np.asarray(x, dtype=float), 0.0, 1.0)
    small = x < _ASINC_SERIES_BELOW
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 + x * x / 6.0 + 3.0 * x**4 / 40.0, np.arcsin(xs) / xs)


def _chord(s, kappa, guides):
    """Chord length A = s sinc(kappa s / (2n)) of a tendon section (m)."""
    return s * np.sinc(kappa * s / (2.0 * math.pi * guides))


def _domain_edge(kappa, guides):
    """Largest s with kappa s / (2n) <= pi/2 in floating point (as planner.lengths_from_config checks it).

    inf where kappa is 0 (or so small that pi n / kappa overflows).
    """
    kappa = np.asarray(kappa, dtype=float)
    bent = kappa > 0
    with np.errstate(over="ignore"):
        edge = np.where(bent, math.pi * guides / np.where(bent, kappa, 1.0), np.inf)
    finite = np.isfinite(edge)
    over = finite & (kappa * np.where(finite, edge, 0.0) / (2 * guides) > np.pi / 2)
    return np.where(over, np.nextafter(edge, 0.0), edge)


def _f_extremes(section: Section, phi: np.ndarray):
    f = np.cos(section.psi - np.asarray(phi)[..., None])
    return f.min(axis=-1), f.max(axis=-1)


def _denominator(section: Section, f_min, f_max):
    """g = f_max l_min - f_min l_max (> 0), the denominator of eq. (11)."""
    return f_max * section.length_min - f_min * section.length_max


def _kappa_intrinsic(section: Section, f_min, f_max):
    """Eq. (11): largest kappa with length_min/(1 + kappa d f_min) <= length_max/(1 + kappa d f_max)."""
    return (section.length_max - section.length_min) / (section.radius * _denominator(section, f_min, f_max))


def _kappa_guides(section: Section, f_min):
    """Largest kappa at which the shortest cable can reach length_min within the 90-deg-per-guide domain.

    Solves ``kappa * A_lo / (2n) = 1`` with ``A_lo = l_min / (1 + kappa d f_min)``:
    ``kappa = 2n / (l_min - 2 n d f_min)``.
    """
    n = section.guides
    return 2.0 * n / (section.length_min - 2.0 * n * section.radius * f_min)


def _wrap(angles) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    a = np.mod(np.asarray(angles, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(a <= -np.pi + 1e-12, np.pi, a)


# ---------------------------------------------------------------------------
# public per-phi functions
# ---------------------------------------------------------------------------


def f_extremes(section: Section, phi):
    """Smallest and largest cable factor f_i(phi) = cos(psi_i - phi) (eq. 5 generalised).

    Parameters
    ----------
    section : Section
    phi : array_like, shape (...)
        Bending direction in the common frame (rad), |phi| <= 2 pi.

    Returns
    -------
    f_min, f_max : ndarray or float, shape (...)
        ``min_i`` and ``max_i`` of ``cos(psi_i - phi)`` (dimensionless). For N
        equally spaced cables ``-1 <= f_min <= -cos(pi/N) < 0 < cos(pi/N) <= f_max <= 1``.
        The cable with f_min is the shortest when bent, the one with f_max the longest.
    """
    _check_section(section)
    f_min, f_max = _f_extremes(section, _phi(phi))
    return _out(f_min), _out(f_max)


def kappa_max_at(section: Section, phi):
    """Largest feasible curvature in direction phi over all trunk lengths (eq. 11).

    Closed form for both actuations. Intrinsic: eq. (11),
    ``(l_max - l_min) / (d (f_max l_min - f_min l_max))``, reached with the
    f_max cable at l_max and the f_min cable at l_min. Tendon: the same bound
    holds for the chord A, and additionally the shortest cable must reach
    l_min within ``kappa s <= pi n``, which caps kappa at
    ``2n / (l_min - 2 n d f_min)``; the result is the smaller of the two.

    Parameters
    ----------
    section : Section
    phi : array_like, shape (...)
        Bending direction (rad), |phi| <= 2 pi.

    Returns
    -------
    kappa : ndarray or float, shape (...)
        Curvature (1/m), > 0. Periodic in phi with period 2 pi / N.
    """
    _check_section(section)
    return _out(_kappa_max_at(section, _phi(phi)))


def _kappa_max_at(section: Section, phi: np.ndarray):
    f_min, f_max = _f_extremes(section, phi)
    kappa = _kappa_intrinsic(section, f_min, f_max)
    if section.is_tendon:
        kappa = np.minimum(kappa, _kappa_guides(section, f_min))
    return kappa


def s_at_kappa_max(section: Section, phi):
    """Trunk length at which :func:`kappa_max_at` is reached (eq. 10).

    Closed form. Intrinsic: eq. (10), ``(f_max l_min - f_min l_max) / (f_max - f_min)``.
    Tendon: that value is the chord A*; ``s = (2n/kappa) asin(kappa A*/(2n))``
    with kappa = :func:`kappa_max_at` (or ``s = pi n / kappa`` where the
    90-deg-per-guide cap binds).

    Parameters
    ----------
    section : Section
    phi : array_like, shape (...)
        Bending direction (rad), |phi| <= 2 pi.

    Returns
    -------
    s : ndarray or float, shape (...)
        Trunk length (m).
    """
    _check_section(section)
    return _out(_s_at_kappa_max(section, _phi(phi)))


def _s_at_kappa_max(section: Section, phi: np.ndarray):
    f_min, f_max = _f_extremes(section, phi)
    chord = _denominator(section, f_min, f_max) / (f_max - f_min)
    if not section.is_tendon:
        return chord
    n = section.guides
    k_int = _kappa_intrinsic(section, f_min, f_max)
    k_geo = _kappa_guides(section, f_min)
    # Where the guide cap binds, the arc is at the domain edge s = pi n / kappa exactly (asin has an
    # infinite slope at 1, so do not go through it there).
    return np.where(k_int <= k_geo, chord * _asinc(k_int * chord / (2.0 * n)), _domain_edge(k_geo, n))


def theta_max_at(section: Section, phi):
    """Largest wrap angle theta = kappa s in direction phi (eq. 12).

    Closed form. Intrinsic: eq. (12), ``(l_max - l_min) / (d (f_max - f_min))``.
    Tendon: ``kappa_max_at * s_at_kappa_max`` (the wrap angle is increasing in
    kappa * A, which is largest at the same point).

    Parameters
    ----------
    section : Section
    phi : array_like, shape (...)
        Bending direction (rad), |phi| <= 2 pi.

    Returns
    -------
    theta : ndarray or float, shape (...)
        Wrap angle (rad).
    """
    _check_section(section)
    phi = _phi(phi)
    if section.is_tendon:
        return _out(_kappa_max_at(section, phi) * _s_at_kappa_max(section, phi))
    f_min, f_max = _f_extremes(section, phi)
    return _out((section.length_max - section.length_min) / (section.radius * (f_max - f_min)))


def kappa_max_at_s(section: Section, s, phi):
    """Largest feasible curvature at trunk length s in direction phi (eq. 13).

    Intrinsic: closed form, eq. (13) written as one expression,
    ``min((l_max - s) / (s d f_max), (l_min - s) / (s d f_min))``.

    Tendon: numerical, no closed form. The shortest cable's length falls
    monotonically with kappa and the longest cable's length is concave in kappa
    on ``kappa s <= pi n`` (``s sinc(u) + 2 n d f sin(u)`` with
    ``u = kappa s / (2n)``), so a vectorised bisection on each (64 steps, to
    machine precision) finds the supremum of the feasible curvatures; no grid
    is needed.

    Parameters
    ----------
    section : Section
    s : array_like, shape (...)
        Trunk (backbone arc) length (m), > 0.
    phi : array_like, shape (...)
        Bending direction (rad), |phi| <= 2 pi; broadcast against ``s``.

    Returns
    -------
    kappa : ndarray or float, broadcast shape
        Curvature (1/m). **Negative where no curvature is feasible** (there the
        intrinsic expression above is returned, which is negative): for intrinsic
        sections exactly s outside ``[length_min, length_max]``; for tendon sections
        s < length_min, and s > length_max unless the arc is bent so far that
        every cable (a chord, shorter than the backbone) is back inside the box,
        which needs very few guides. 0 at ``s = length_min``, and at
        ``s = length_max`` for intrinsic sections.

    Notes
    -----
    For tendon sections with very few guides the feasible curvatures at fixed
    (s, phi) need not form the interval ``[0, kappa]``: the longest cable can
    exceed length_max at moderate kappa and come back inside at large kappa. The
    value returned is always the supremum of the feasible curvatures.
    """
    _check_section(section)
    s, phi = _broadcast(_s(s), _phi(phi))
    f_min, f_max = _f_extremes(section, phi)
    d, lmin, lmax = section.radius, section.length_min, section.length_max
    closed = np.minimum((lmax - s) / (s * d * f_max), (lmin - s) / (s * d * f_min))
    if not section.is_tendon:
        return _out(closed)
    return _out(_kappa_max_at_s_tendon(section, s, f_min, f_max, closed))


def _kappa_max_at_s_tendon(section: Section, s, f_min, f_max, closed):
    n, d, lmin, lmax = section.guides, section.radius, section.length_min, section.length_max

    def length(kappa, f):
        return _chord(s, kappa, n) * (1.0 + kappa * d * f)

    def bisect(lo, hi, ok):
        # lo satisfies ok, hi does not: shrink keeping that invariant.
        for _ in range(_BISECT_STEPS):
            mid = 0.5 * (lo + hi)
            good = ok(mid)
            lo = np.where(good, mid, lo)
            hi = np.where(good, hi, mid)
        return lo

    kappa_dom = _domain_edge(s, n)  # kappa s <= pi n (symmetric in kappa and s)
    # Shortest cable: s at kappa = 0, decreasing in kappa -> feasible for kappa <= kappa_a.
    short_ok_end = length(kappa_dom, f_min) >= lmin
    kappa_a = np.where(
        short_ok_end,
        kappa_dom,
        bisect(np.zeros_like(s), kappa_dom, lambda k: length(k, f_min) >= lmin),
    )
    # Longest cable: concave in kappa, s at kappa = 0.
    long_ok_end = length(kappa_a, f_max) <= lmax
    first = bisect(np.zeros_like(s), kappa_a, lambda k: length(k, f_max) <= lmax)
    kappa = np.where(long_ok_end, kappa_a, first)
    feasible = (s >= lmin) & (long_ok_end | (s <= lmax))
    return np.where(feasible, kappa, np.minimum(closed, -np.finfo(float).tiny))


def s_range(section: Section, kappa, phi):
    """Range of trunk lengths achieving curvature kappa in direction phi (eq. 14, corrected).

    Closed form for both actuations. Intrinsic (the printed inequality is
    reversed, see docs/conventions.md, "Where the printed paper is wrong, and
    what we do")::

        lo = l_min / (1 + kappa d f_min),   hi = l_max / (1 + kappa d f_max).

    Tendon: these bound the chord A; ``s = A asin(x)/x`` with
    ``x = kappa A / (2n)`` maps them to s (series-safe at kappa = 0). A lower
    chord bound with ``x > 1`` is unreachable (lo = inf); an upper chord bound
    with ``x > 1`` never binds, and hi is the domain limit ``pi n / kappa``
    (90 deg per guide).

    Parameters
    ----------
    section : Section
    kappa : array_like, shape (...)
        Curvature (1/m), >= 0.
    phi : array_like, shape (...)
        Bending direction (rad), |phi| <= 2 pi; broadcast against ``kappa``.

    Returns
    -------
    lo, hi : ndarray or float, broadcast shape
        Feasible trunk lengths are exactly ``lo <= s <= hi`` (m). ``lo > hi``
        means the curvature is unachievable in this direction (kappa above
        :func:`kappa_max_at`). ``lo = +inf`` where ``1 + kappa d f_min <= 0``
        (the shortest cable would need a non-positive length). At kappa = 0,
        ``(length_min, length_max)``.
    """
    _check_section(section)
    kappa, phi = _broadcast(_kappa(kappa), _phi(phi))
    if kappa.ndim == 0:  # one (kappa, phi): the same formulas on floats, a tenth of the time (teleop, bisections)
        return _s_range_one(section, float(kappa), float(phi))
    f_min, f_max = _f_extremes(section, phi)
    d, lmin, lmax = section.radius, section.length_min, section.length_max
    den_lo = 1.0 + kappa * d * f_min
    lo_ok = den_lo > 0
    with np.errstate(over="ignore"):  # den_lo -> 0+: the bound goes to +inf, as it should
        chord_lo = np.where(lo_ok, lmin / np.where(lo_ok, den_lo, 1.0), np.inf)
    chord_hi = lmax / (1.0 + kappa * d * f_max)
    if not section.is_tendon:
        return _out(chord_lo), _out(chord_hi)
    n = section.guides
    x_lo = np.where(lo_ok, kappa * np.where(lo_ok, chord_lo, 0.0) / (2.0 * n), np.inf)
    lo = np.where(x_lo <= 1.0, np.where(lo_ok, chord_lo, 0.0) * _asinc(x_lo), np.inf)
    x_hi = kappa * chord_hi / (2.0 * n)
    hi = np.where(x_hi <= 1.0, chord_hi * _asinc(x_hi), _domain_edge(kappa, n))
    return _out(lo), _out(hi)


def _s_range_one(section: Section, kappa: float, phi: float) -> tuple[np.float64, np.float64]:
    """:func:`s_range` of one checked ``kappa`` and ``phi``, in ``math`` (the array code's formulas, branch by
    branch)."""
    f = [math.cos(psi - phi) for psi in section.cable_angles]
    f_min, f_max = min(f), max(f)
    d, lmin, lmax = section.radius, section.length_min, section.length_max
    den_lo = 1.0 + kappa * d * f_min
    lo_ok = den_lo > 0
    chord_lo = lmin / den_lo if lo_ok else math.inf  # (den_lo -> 0+: +inf, as in the array code)
    chord_hi = lmax / (1.0 + kappa * d * f_max)
    if not section.is_tendon:
        return np.float64(chord_lo), np.float64(chord_hi)
    n = section.guides
    x_lo = kappa * chord_lo / (2.0 * n) if lo_ok else math.inf
    lo = chord_lo * _asinc_one(x_lo) if x_lo <= 1.0 else math.inf
    x_hi = kappa * chord_hi / (2.0 * n)
    hi = chord_hi * _asinc_one(x_hi) if x_hi <= 1.0 else float(_domain_edge(kappa, n))
    return np.float64(lo), np.float64(hi)


def _asinc_one(x: float) -> float:
    """:func:`_asinc` of one number."""
    x = min(max(x, 0.0), 1.0)
    if x < _ASINC_SERIES_BELOW:
        return 1.0 + x * x / 6.0 + 3.0 * x**4 / 40.0
    return math.asin(x) / x


# ---------------------------------------------------------------------------
# extremes over phi
# ---------------------------------------------------------------------------


def _kappa_peaks(section: Section) -> tuple[tuple[float, float], ...]:
    """Local maxima (kappa, x) of kappa_max_at over one half-cell, x = phi - psi_0 in [0, pi/N]."""
    n_cables = section.n_cables
    half = math.pi / n_cables
    psi0 = section.cable_angles[0]
    if not section.is_tendon:
        # g = f_max l_min - f_min l_max is concave between its breakpoints (mid-angles for f_max,
        # angles opposite a mid-angle for f_min), so its minima -- the maxima of eq. (11) -- sit there:
        # cable angles (x = 0) and mid-angles (x = half) for odd N, mid-angles only for even N.
        xs = [0.0, half] if n_cables % 2 else [half]
        vals = _kappa_max_at(section, psi0 + np.array(xs))
        peaks = sorted(zip(vals.tolist(), xs), key=lambda item: -item[0])
    else:
        peaks = halfcell_maxima(lambda x: _kappa_max_at(section, psi0 + x), half)
        log.debug("tendon kappa_max_at peaks over phi for %s: %s", section.name, peaks)
    return tuple((float(k), float(x)) for k, x in peaks)


def _images(section: Section, x: float) -> list[float]:
    """All angles equivalent to psi_0 + x under the cable layout's symmetry, wrapped and sorted."""
    n_cables = section.n_cables
    psi0 = section.cable_angles[0]
    k = np.arange(n_cables) * 2.0 * math.pi / n_cables
    angles = np.sort(_wrap(np.concatenate([psi0 + x + k, psi0 - x + k])))
    unique: list[float] = []
    for a in angles.tolist():
        if not unique or a - unique[-1] > 1e-9:
            unique.append(a)
    if len(unique) > 1 and unique[0] + 2.0 * math.pi - unique[-1] <= 1e-9:
        unique.pop()
    return unique


def kappa_max(section: Section) -> float:
    """Largest curvature the section can reach in any direction (eq. 3).

    Intrinsic: closed form. For odd N it is reached at the cable angles,
    ``(l_max - l_min) / (d (l_min + l_max cos(pi/N)))``, which for N = 3 is eq. (3)
    (two actuators at l_min, one at l_max); for even N at the mid-angles between
    cables, ``(l_max - l_min) / (d cos(pi/N) (l_min + l_max))``.
    Tendon: numerical, the largest local maximum of :func:`kappa_max_at` found by a
    dense scan of phi over one symmetry cell (ends included) and zoom refinement.

    Parameters
    ----------
    section : Section

    Returns
    -------
    kappa : float
        Curvature (1/m).
    """
    _check_section(section)
    return _kappa_peaks(section)[0][0]


def kappa_2max(section: Section) -> float:
    """Second local maximum of :func:`kappa_max_at` over phi (eq. 4).

    Intrinsic: closed form. For odd N the local maxima over phi are at the cable
    angles and at the mid-angles; this is the smaller one (the mid-angles),
    ``(l_max - l_min) / (d (l_min cos(pi/N) + l_max))``, which for N = 3 is eq. (4)
    (two actuators at l_max, one at l_min). **For even N** the cable angles are
    local minima and the only local maxima are the (equivalent) mid-angles, so
    ``kappa_2max == kappa_max``.
    Tendon: numerical (see :func:`kappa_max`): the second largest distinct local
    maximum over one symmetry cell, or :func:`kappa_max` if there is only one.

    Parameters
    ----------
    section : Section

    Returns
    -------
    kappa : float
        Curvature (1/m).
    """
    _check_section(section)
    peaks = _kappa_peaks(section)
    return peaks[1][0] if len(peaks) > 1 else peaks[0][0]


def limits_summary(section: Section) -> dict:
    """Headline limit numbers of one section, JSON-ready (SI units, angles in rad).

    Parameters
    ----------
    section : Section

    Returns
    -------
    summary : dict
        ``name``, ``actuation``, ``cables``, ``radius``, ``length_min``, ``length_max``,
        ``guides``; ``method`` (``"closed form"`` or ``"numerical"`` for the extremes
        over phi); ``kappa_max`` (1/m) with ``phi_kappa_max`` (list of every
        direction reaching it, rad, in (-pi, pi]), ``s_kappa_max`` (m) and
        ``theta_kappa_max`` (rad); the same for ``kappa_2max``; ``theta_max_range``
        ``[min, max]`` of :func:`theta_max_at` over phi (rad) with
        ``phi_theta_max_range``; ``s_range_straight`` ``[lo, hi]`` at kappa = 0 (m).
    """
    _check_section(section)
    peaks = _kappa_peaks(section)
    (k1, x1), (k2, x2) = peaks[0], peaks[1] if len(peaks) > 1 else peaks[0]
    psi0 = section.cable_angles[0]
    if abs(psi0) > math.pi:  # a cable angle given past half a turn: psi0 + x must stay within the angle rule
        psi0 = float(_wrap(psi0))
    half = math.pi / section.n_cables
    phi1, phi2 = psi0 + x1, psi0 + x2

    def theta(x):
        return theta_max_at(section, psi0 + x)

    # theta_max_at is even about every cable angle; its extremes over one half-cell include the ends
    # and (intrinsic) the centre, all of them scan nodes; the zoom refines anything else (tendon).
    top = halfcell_maxima(theta, half)[0]
    bottom = halfcell_maxima(lambda x: -theta(x), half)[0]
    lo0, hi0 = s_range(section, 0.0, 0.0)
    return {
        "name": section.name,
        "actuation": section.actuation,
        "cables": section.n_cables,
        "radius": section.radius,
        "length_min": section.length_min,
        "length_max": section.length_max,
        "guides": section.guides,
        "method": "numerical" if section.is_tendon else "closed form",
        "kappa_max": k1,
        "phi_kappa_max": _images(section, x1),
        "s_kappa_max": float(s_at_kappa_max(section, phi1)),
        "theta_kappa_max": float(theta_max_at(section, phi1)),
        "kappa_2max": k2,
        "phi_kappa_2max": _images(section, x2),
        "s_kappa_2max": float(s_at_kappa_max(section, phi2)),
        "theta_kappa_2max": float(theta_max_at(section, phi2)),
        "theta_max_range": [-bottom[0], top[0]],
        "phi_theta_max_range": [float(_wrap(psi0 + bottom[1])), float(_wrap(psi0 + top[1]))],
        "s_range_straight": [float(lo0), float(hi0)],
    }
