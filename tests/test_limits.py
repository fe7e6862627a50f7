"""Tests of planner.limits (paper Sec. II) against the printed numbers and independent brute force.

The brute-force references below use only the forward length formula (cable
length from (s, kappa, phi)) or the inverse map of planner.config_from_lengths,
never the limit formulas: dense scans, root finding and SLSQP from scipy.
Everything is seeded and deterministic.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner
from planner import limits
from planner.errors import InvalidInputError
from planner.model import Section
from service import cli

SEED = 20060401
CM = 0.01  # m per cm
HYP = settings(max_examples=40, deadline=None, derandomize=True)


# ---------------------------------------------------------------------------
# sections under test
# ---------------------------------------------------------------------------


def _optimize():
    """``scipy.optimize`` (imported where used: collecting the suite stays fast)."""
    from scipy import optimize

    return optimize


def _section(actuation="intrinsic", n_cables=3, offset_deg=-90.0, **kw) -> Section:
    angles = tuple(math.radians(offset_deg + 360.0 * i / n_cables) for i in range(n_cables))
    base = dict(
        actuation=actuation,
        radius=0.01,
        cable_angles=angles,
        length_min=0.25,
        length_max=0.35,
        velocity_max=0.1,
        acceleration_max=0.5,
        jerk_max=5.0,
        name=f"{actuation}-{n_cables}",
    )
    base.update(kw)
    return Section(**base)


PAPER = planner.load_model("paper-section").sections[0]
OCTARM = planner.load_model("octarm").sections
TENDON_4C = planner.load_model("tendon-4c").sections
AIR_OCTOR = planner.load_model("air-octor").sections
TENDON_3S = planner.load_model("tendon-3s").sections
# Synthetic: a tendon section with one guide, where the 90-deg-per-guide cap (not eq. 11) limits kappa.
FEW_GUIDES = _section("tendon", guides=1, length_min=0.10, length_max=0.30, name="one-guide")
INTRINSIC_4 = _section("intrinsic", n_cables=4, offset_deg=10.0, radius=0.02, name="intrinsic-4")
INTRINSIC_5 = _section("intrinsic", n_cables=5, offset_deg=-20.0, radius=0.015, name="intrinsic-5")

SECTIONS = {
    "paper": PAPER,
    "octarm-base": OCTARM[0],
    "octarm-middle": OCTARM[1],
    "octarm-tip": OCTARM[2],
    "tendon-4c-proximal": TENDON_4C[0],
    "tendon-4c-distal": TENDON_4C[1],
    "air-octor-proximal": AIR_OCTOR[0],
    "air-octor-distal": AIR_OCTOR[1],
    "tendon-3s-middle": TENDON_3S[1],
    "tendon-3s-distal": TENDON_3S[2],
    "one-guide": FEW_GUIDES,
    "intrinsic-4": INTRINSIC_4,
    "intrinsic-5": INTRINSIC_5,
}


@pytest.fixture(params=list(SECTIONS), ids=list(SECTIONS))
def section(request) -> Section:
    return SECTIONS[request.param]


# ---------------------------------------------------------------------------
# independent references: forward formula, scans, scipy
# ---------------------------------------------------------------------------


def _forward(sec: Section, s, kappa, phi):
    """Cable lengths (..., N), written here: s sinc(kappa s / 2n) (1 + kappa d cos(psi - phi))."""
    s, kappa, phi = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (s, kappa, phi)))
    chord = s if sec.guides is None else s * np.sinc(kappa * s / (2 * np.pi * sec.guides))
    return chord[..., None] * (1 + kappa[..., None] * sec.radius * np.cos(sec.psi - phi[..., None]))


def _violation(sec: Section, s, kappa, phi):
    """<= 0 exactly where (s, kappa, phi) is feasible (lengths in the box, <= 90 deg per guide)."""
    lengths = _forward(sec, s, kappa, phi)
    v = np.maximum(lengths.max(axis=-1) - sec.length_max, sec.length_min - lengths.min(axis=-1))
    if sec.guides is not None:
        v = np.maximum(v, np.asarray(kappa) * np.asarray(s) - np.pi * sec.guides)
    return v


def _kappa_top(sec: Section) -> float:
    return 2.0 / sec.radius  # above every feasible curvature (1 + kappa d f_min > 0 needs kappa < 2/d)


def _brute_kappa_at_s(sec: Section, s: float, phi: float) -> float | None:
    """Largest feasible kappa at (s, phi) by a dense kappa scan and brentq; None if none is feasible."""
    top = _kappa_top(sec) if sec.guides is None else min(_kappa_top(sec), np.pi * sec.guides / s)
    grid = np.linspace(0.0, top, 20001)
    ok = _violation(sec, s, grid, phi) <= 0
    if not ok.any():
        return None
    j = int(np.nonzero(ok)[0][-1])
    if j == grid.size - 1:
        return float(grid[-1])
    return _optimize().brentq(lambda k: float(_violation(sec, s, k, phi)), grid[j], grid[j + 1], xtol=1e-14)


def _slsqp_max_kappa(sec: Section, x0, free_phi: bool, phi: float = 0.0):
    """Maximise kappa subject to the length box (SLSQP) from x0 = (s, kappa[, phi])."""
    scale = np.array([1.0, 1.0 / _kappa_top(sec)] + ([1.0] if free_phi else []))

    def unpack(z):
        x = z / scale
        return x[0], x[1], (x[2] if free_phi else phi)

    def cons(z):
        s, k, p = unpack(z)
        lengths = _forward(sec, s, k, p)
        c = [lengths - sec.length_min, sec.length_max - lengths]
        if sec.guides is not None:
            c.append(np.atleast_1d(np.pi * sec.guides - k * s))
        return np.concatenate(c)

    def run(z0):
        return _optimize().minimize(
            lambda z: -z[1],
            z0,
            method="SLSQP",
            constraints=[{"type": "ineq", "fun": cons}],
            bounds=[(0.5 * sec.length_min, 3 * sec.length_max), (0.0, 1.0)] + ([(-10.0, 10.0)] if free_phi else []),
            options={"ftol": 1e-15, "maxiter": 300},
        )

    # SLSQP can stop early on a line-search failure (seen at a start with kappa = 0, and at corners of the
    # feasible set); restart it from where it stopped until it stops improving.
    res = run(np.asarray(x0, dtype=float) * scale)
    for _ in range(5):
        again = run(res.x)
        if again.x[1] <= res.x[1] * (1 + 1e-12) and cons(again.x).min() >= cons(res.x).min() - 1e-12:
            break
        res = again
    s, k, p = unpack(res.x)
    assert cons(res.x).min() > -1e-9, res  # m: the feasible set, to far below any length resolution
    return float(s), float(k), float(p)


def _grid_best(sec: Section, phi: float):
    """Coarse (s, kappa) maximising kappa at phi on a feasibility grid."""
    s = np.linspace(0.9 * sec.length_min, 1.6 * sec.length_max, 400)[:, None]
    k = np.linspace(0.0, _kappa_top(sec), 800)[None, :]
    ok = _violation(sec, s, k, phi) <= 0
    kk = np.where(ok, k, -1.0)
    i, j = np.unravel_index(np.argmax(kk), kk.shape)
    return float(s[i, 0]), float(k[0, j])


def _brute_kappa_at_phi(sec: Section, phi: float):
    """(s, kappa) with the largest feasible kappa at phi: grid, then SLSQP."""
    s, k, _ = _slsqp_max_kappa(sec, _grid_best(sec, phi), free_phi=False, phi=phi)
    return s, k


def _brute_s_range(sec: Section, kappa: float, phi: float):
    """Feasible s interval at (kappa, phi) by a dense s scan and brentq, or None if empty on the grid."""
    grid = np.linspace(0.5 * sec.length_min, 2.0 * sec.length_max, 40001)
    ok = _violation(sec, grid, kappa, phi) <= 0
    if not ok.any():
        return None
    idx = np.nonzero(ok)[0]
    assert np.all(np.diff(idx) == 1), "feasible set in s is not one interval"

    def viol(s):
        return float(_violation(sec, s, kappa, phi))

    lo = grid[idx[0]] if idx[0] == 0 else _optimize().brentq(viol, grid[idx[0] - 1], grid[idx[0]], xtol=1e-15)
    hi = grid[idx[-1]] if idx[-1] == grid.size - 1 else _optimize().brentq(viol, grid[idx[-1]], grid[idx[-1] + 1])
    return lo, hi


def _length_samples(sec: Section, rng, count: int, boundary: bool):
    """Constant-curvature length vectors l = a + b cos(psi) + c sin(psi) inside the box.

    For N = 3 this is the whole length cube; for N > 3 the 3-dimensional slice of
    the cube the constant-curvature model can reach. With ``boundary`` every
    sample is pushed along the ray from the box centre to the box surface.
    """
    lmin, lmax = sec.length_min, sec.length_max
    a = rng.uniform(lmin, lmax, count)
    r = (lmax - lmin) * np.sqrt(rng.uniform(0, 1, count))
    ang = rng.uniform(-np.pi, np.pi, count)
    lengths = a[:, None] + r[:, None] * np.cos(sec.psi[None, :] - ang[:, None])
    if boundary:
        mid = 0.5 * (lmin + lmax)
        direction = lengths - mid
        with np.errstate(divide="ignore"):
            t = np.where(direction > 0, (lmax - mid) / direction, (lmin - mid) / direction)
        t = np.where(direction == 0, np.inf, t).min(axis=-1)
        lengths = mid + t[:, None] * direction
        lengths = np.clip(lengths, lmin, lmax)
    keep = np.all((lengths >= lmin) & (lengths <= lmax), axis=-1)
    if sec.guides is not None:  # within 90 deg per guide: kappa mean(l) / (2n) <= 1
        dev = lengths - lengths.mean(axis=-1, keepdims=True)
        amplitude = 2 * np.abs(dev @ np.exp(1j * sec.psi)) / sec.n_cables
        keep &= amplitude <= 2 * sec.guides * sec.radius * (1 - 1e-9)
    return lengths[keep]


# ---------------------------------------------------------------------------
# the paper's printed numbers (Sec. II, Figs. 5-10); lengths in cm, angles in degrees
# ---------------------------------------------------------------------------


def _printed(value: float, printed: float, decimals: int) -> bool:
    return abs(value - printed) <= 0.5 * 10.0**-decimals + 1e-12


def test_paper_kappa_max_and_kappa_2max():
    assert _printed(limits.kappa_max(PAPER) * CM, 0.235, 3)  # eq. (3)
    assert _printed(limits.kappa_2max(PAPER) * CM, 0.2105, 4)  # eq. (4)
    d, lmin, lmax = PAPER.radius, PAPER.length_min, PAPER.length_max
    assert limits.kappa_max(PAPER) == pytest.approx(2 * (lmax - lmin) / (d * (lmax + 2 * lmin)), rel=1e-13)
    assert limits.kappa_2max(PAPER) == pytest.approx(2 * (lmax - lmin) / (d * (2 * lmax + lmin)), rel=1e-13)


def test_paper_s_at_kappa_max():
    s30, s90 = limits.s_at_kappa_max(PAPER, np.radians([30.0, 90.0])) / CM
    assert _printed(s30, 28.3, 1)
    assert _printed(s90, 31.7, 1)


def test_paper_theta_max():
    assert _printed(np.degrees(limits.theta_max_at(PAPER, np.radians(30.0))), 382, 0)
    wide = dataclasses.replace(PAPER, radius=0.0225)
    assert _printed(np.degrees(limits.theta_max_at(wide, np.radians(30.0))), 170, 0)


def test_paper_s_range():
    lo, hi = limits.s_range(PAPER, 0.001 / CM, 0.0)
    assert _printed(lo / CM, 25.02, 2) and _printed(hi / CM, 34.97, 2)
    lo, hi = limits.s_range(PAPER, 0.1 / CM, np.radians(30.0))
    assert _printed(lo / CM, 26.3, 1) and _printed(hi / CM, 31.8, 1)


def test_paper_directions_of_the_maxima():
    summary = limits.limits_summary(PAPER)
    assert np.allclose(np.sort(np.mod(np.degrees(summary["phi_kappa_max"]), 360)), [30, 150, 270])
    assert np.allclose(np.sort(np.mod(np.degrees(summary["phi_kappa_2max"]), 360)), [90, 210, 330])
    assert summary["s_range_straight"] == [PAPER.length_min, PAPER.length_max]


# ---------------------------------------------------------------------------
# the test's forward formula is the library's
# ---------------------------------------------------------------------------


def test_forward_formula_matches_lengths_from_config(section):
    rng = np.random.default_rng(SEED)
    s = rng.uniform(section.length_min, section.length_max, 50)
    k = rng.uniform(0, 0.9, 50) * limits.kappa_max(section)
    phi = rng.uniform(-np.pi, np.pi, 50)
    if section.guides is not None:
        k = np.minimum(k, np.pi * section.guides / s)
    got = planner.lengths_from_config(section, np.stack([s, k, phi], axis=-1))
    np.testing.assert_allclose(_forward(section, s, k, phi), got, rtol=1e-13)


# ---------------------------------------------------------------------------
# brute force over the length box
# ---------------------------------------------------------------------------


def test_box_samples_never_beat_kappa_max_at_s_and_boundary_samples_reach_it(section):
    rng = np.random.default_rng(SEED)
    inner = _length_samples(section, rng, 20000, boundary=False)
    outer = _length_samples(section, rng, 20000, boundary=True)
    for lengths, on_boundary in ((inner, False), (outer, True)):
        config = planner.config_from_lengths(section, lengths)
        s, k, phi = config[..., 0], config[..., 1], config[..., 2]
        bound = limits.kappa_max_at_s(section, s, phi)
        assert np.all(k <= bound * (1 + 1e-9) + 1e-9)
        assert np.all(k <= limits.kappa_max_at(section, phi) * (1 + 1e-9) + 1e-12)
        assert np.all(k <= limits.kappa_max(section) * (1 + 1e-9))
        lo, hi = limits.s_range(section, k, phi)
        assert np.all(s >= lo * (1 - 1e-9)) and np.all(s <= hi * (1 + 1e-9))
        if on_boundary and section is not FEW_GUIDES:
            span = section.length_max - section.length_min
            inside = (s > section.length_min + 1e-3 * span) & (s < section.length_max - 1e-3 * span)
            # A surface point of the box is the largest feasible curvature at its (s, phi).
            np.testing.assert_allclose(k[inside], bound[inside], rtol=1e-7)
            # ... so in every (s, phi) bin the sampled maximum comes within 1e-3 of the bound.
            ratio = k[inside] / bound[inside]
            s_bin = np.floor((s[inside] - section.length_min) / span * 8).astype(int)
            phi_bin = np.floor((phi[inside] + np.pi) / (2 * np.pi) * 24).astype(int)
            best = {}
            for key, r in zip(zip(s_bin.tolist(), phi_bin.tolist()), ratio.tolist()):
                best[key] = max(best.get(key, 0.0), r)
            assert len(best) > 100
            assert min(best.values()) > 1 - 1e-3


@pytest.mark.parametrize("name", list(SECTIONS))
def test_kappa_max_at_s_matches_a_scan_of_the_forward_formula(name):
    sec = SECTIONS[name]
    rng = np.random.default_rng(SEED + 1)
    span = sec.length_max - sec.length_min
    s = rng.uniform(sec.length_min - 0.1 * span, sec.length_max + 0.1 * span, 25)
    phi = rng.uniform(-np.pi, np.pi, 25)
    s = np.concatenate([s, [sec.length_min, sec.length_max]])
    phi = np.concatenate([phi, [0.3, -1.0]])
    got = limits.kappa_max_at_s(sec, s, phi)
    for si, pi, gi in zip(s, phi, got):
        ref = _brute_kappa_at_s(sec, si, pi)
        if ref is None:
            assert gi < 0, (si, pi, gi)
        else:
            assert gi == pytest.approx(ref, rel=1e-9, abs=1e-9), (si, pi)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SECTIONS))
def test_kappa_max_at_and_s_at_kappa_max_match_slsqp(name):
    sec = SECTIONS[name]
    rng = np.random.default_rng(SEED + 2)
    psi0, half = sec.cable_angles[0], np.pi / sec.n_cables
    phis = np.concatenate([[psi0, psi0 + half, psi0 + 0.5 * half], rng.uniform(-np.pi, np.pi, 5)])
    for phi in phis:
        s_ref, k_ref = _brute_kappa_at_phi(sec, phi)
        assert limits.kappa_max_at(sec, phi) == pytest.approx(k_ref, rel=1e-7)
        assert limits.s_at_kappa_max(sec, phi) == pytest.approx(s_ref, rel=1e-6)
        assert limits.theta_max_at(sec, phi) == pytest.approx(k_ref * s_ref, rel=1e-6)
        # and the peak of kappa_max_at_s is at s_at_kappa_max
        assert limits.kappa_max_at_s(sec, limits.s_at_kappa_max(sec, phi), phi) == pytest.approx(k_ref, rel=1e-7)


def _brute_peaks(sec: Section, starts: int = 24):
    """Distinct local maxima of kappa over the feasible set: SLSQP in (s, kappa, phi) from random starts."""
    rng = np.random.default_rng(SEED + 5)
    found = []
    for _ in range(starts):
        # a feasible start with a small bend: at kappa = 0 exactly the direction phi has no gradient
        kappa0 = 0.1 * (sec.length_max - sec.length_min) / (sec.radius * (sec.length_max + sec.length_min))
        x0 = (0.5 * (sec.length_min + sec.length_max), kappa0, rng.uniform(-np.pi, np.pi))
        s, k, p = _slsqp_max_kappa(sec, x0, free_phi=True)
        # SLSQP may come to rest on the bound of phi (it is free there, with no gradient across the bound) or where
        # the gradient along phi vanishes without a maximum: a peak is what restarts with phi wrapped into
        # (-pi, pi] and nudged either way come back to
        p = math.remainder(p, 2 * math.pi)
        found.append(max(k, *(_slsqp_max_kappa(sec, (s, k, p + d), free_phi=True)[1] for d in (-0.05, 0.05))))
    values = []
    for v in sorted(found, reverse=True):
        if not values or v < values[-1] * (1 - 1e-6):
            values.append(v)
    return values


@pytest.mark.parametrize("name", ["paper", "octarm-tip", "tendon-4c-proximal", "air-octor-distal", "intrinsic-5"])
def test_kappa_max_and_kappa_2max_match_slsqp_over_phi(name):
    sec = SECTIONS[name]
    values = _brute_peaks(sec)
    assert limits.kappa_max(sec) == pytest.approx(values[0], rel=1e-7)
    if sec.n_cables % 2:
        assert len(values) == 2
        assert limits.kappa_2max(sec) == pytest.approx(values[1], rel=1e-7)
    else:
        assert len(values) == 1
        assert limits.kappa_2max(sec) == limits.kappa_max(sec)


def test_kappa_max_is_the_best_corner_of_the_cube():
    """For three cables the length cube's corners bound the curvature (paper Sec. II-A)."""
    for sec in (PAPER, *OCTARM, AIR_OCTOR[0], TENDON_3S[2]):
        corners = np.array(np.meshgrid(*[[sec.length_min, sec.length_max]] * 3)).reshape(3, -1).T
        k = planner.config_from_lengths(sec, corners)[:, 1]
        assert limits.kappa_max(sec) == pytest.approx(k.max(), rel=1e-12)
        assert limits.kappa_2max(sec) == pytest.approx(np.unique(np.round(k, 9))[-2], rel=1e-9)


def test_general_n_closed_forms():
    for sec in (INTRINSIC_5, _section(n_cables=7), INTRINSIC_4, _section(n_cables=6)):
        n, d, lmin, lmax = sec.n_cables, sec.radius, sec.length_min, sec.length_max
        c = math.cos(math.pi / n)
        if n % 2:
            k1 = (lmax - lmin) / (d * (lmin + lmax * c))
            k2 = (lmax - lmin) / (d * (lmin * c + lmax))
        else:
            k1 = k2 = (lmax - lmin) / (d * c * (lmin + lmax))
        assert limits.kappa_max(sec) == pytest.approx(k1, rel=1e-13)
        assert limits.kappa_2max(sec) == pytest.approx(k2, rel=1e-13)
        # and no direction does better (dense scan of eq. 11)
        phi = np.linspace(-np.pi, np.pi, 20001)
        assert limits.kappa_max_at(sec, phi).max() <= k1 * (1 + 1e-12)


def test_guide_cap_binds_for_a_one_guide_section():
    sec = FEW_GUIDES
    phi = np.linspace(-np.pi, np.pi, 13)
    f_min, _ = limits.f_extremes(sec, phi)
    cap = 2 * sec.guides / (sec.length_min - 2 * sec.guides * sec.radius * f_min)
    np.testing.assert_allclose(limits.kappa_max_at(sec, phi), cap, rtol=1e-13)
    # at the peak the arc is at the 90-deg-per-guide edge and the shortest cable at length_min
    s = limits.s_at_kappa_max(sec, phi)
    np.testing.assert_allclose(cap * s, np.pi * sec.guides, rtol=1e-13)
    np.testing.assert_allclose(_forward(sec, s, cap, phi).min(axis=-1), sec.length_min, rtol=1e-12)
    # the cap peaks at the cable angles (shallowest opposite cable) and nowhere else
    assert limits.kappa_2max(sec) == limits.kappa_max(sec)
    assert limits.kappa_max(sec) == pytest.approx(cap.max(), rel=1e-12)


# ---------------------------------------------------------------------------
# s_range
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(SECTIONS))
def test_s_range_matches_a_scan_of_the_forward_formula(name):
    sec = SECTIONS[name]
    rng = np.random.default_rng(SEED + 3)
    for phi in rng.uniform(-np.pi, np.pi, 4):
        kmax = limits.kappa_max_at(sec, phi)
        for frac in (0.0, 1e-3, 0.3, 0.7, 0.9, 1.05, 1.5):
            lo, hi = limits.s_range(sec, frac * kmax, phi)
            ref = _brute_s_range(sec, frac * kmax, phi)
            if frac <= 1:
                assert lo <= hi
                assert ref is not None
                assert (lo, hi) == pytest.approx(ref, rel=1e-9)
            else:
                assert lo > hi
                assert ref is None


def test_s_range_endpoints_put_one_cable_at_a_limit(section):
    rng = np.random.default_rng(SEED + 4)
    phi = rng.uniform(-np.pi, np.pi, 200)
    kappa = rng.uniform(0, 1, 200) * limits.kappa_max_at(section, phi)
    lo, hi = limits.s_range(section, kappa, phi)
    at_lo = planner.lengths_from_config(section, np.stack([lo, kappa, phi], axis=-1))
    at_hi = planner.lengths_from_config(section, np.stack([hi, kappa, phi], axis=-1))
    tol = 1e-12
    np.testing.assert_allclose(at_lo.min(axis=-1), section.length_min, rtol=tol)
    assert np.all(at_lo.max(axis=-1) <= section.length_max * (1 + tol))
    capped = kappa * hi >= np.pi * (section.guides or np.inf) * (1 - 1e-12)
    np.testing.assert_allclose(at_hi.max(axis=-1)[~capped], section.length_max, rtol=tol)
    assert np.all(at_hi.min(axis=-1) >= section.length_min * (1 - tol))
    # beyond kappa_max_at the range is empty
    lo, hi = limits.s_range(section, limits.kappa_max_at(section, phi) * (1 + 1e-6), phi)
    assert np.all(lo > hi)


def test_s_range_of_one_kappa_is_the_array_answer(section):
    """One (kappa, phi) takes a code path of its own (floats): the same range as the array code gives, over
    straight, barely bent, random, fully bent, beyond kappa_max_at and far beyond (where 1 + kappa d f_min <= 0
    and the tendon's chord bound is past 90 deg per guide)."""
    rng = np.random.default_rng(SEED + 9)
    phis = np.concatenate([rng.uniform(-np.pi, np.pi, 40), section.cable_angles, [np.pi, -np.pi, 2 * np.pi]])
    checked = 0
    for phi in phis:
        peak = float(limits.kappa_max_at(section, phi))
        for kappa in (0.0, 1e-300, 1e-9, *(rng.random(4) * peak), peak, 1.05 * peak, 3 * peak, 2.0 / section.radius):
            one = limits.s_range(section, kappa, float(phi))
            lo, hi = limits.s_range(section, np.array([kappa]), np.array([phi]))
            assert all(isinstance(v, np.float64) and np.ndim(v) == 0 for v in one)
            np.testing.assert_allclose(one, (lo[0], hi[0]), rtol=1e-13, atol=0)
            assert (one[0] == np.inf) == (lo[0] == np.inf) and (one[0] > one[1]) == (lo[0] > hi[0])
            checked += 1
    assert checked == len(phis) * 11


def test_s_range_unreachable_lower_bound_is_inf():
    # 1 + kappa d f_min <= 0: the shortest cable would need a non-positive length
    lo, hi = limits.s_range(PAPER, 1.0 / PAPER.radius, PAPER.cable_angles[0] + np.pi)
    assert lo == np.inf and np.isfinite(hi) and lo > hi
    lo, hi = limits.s_range(FEW_GUIDES, 1.2 * limits.kappa_max(FEW_GUIDES), FEW_GUIDES.cable_angles[0])
    assert lo == np.inf and hi == pytest.approx(np.pi * FEW_GUIDES.guides / (1.2 * limits.kappa_max(FEW_GUIDES)))


# ---------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_finite_at_zero_curvature(section):
    phi = np.linspace(-np.pi, np.pi, 37)
    for kappa in (0.0, 1e-300, 1e-12):
        lo, hi = limits.s_range(section, kappa, phi)
        assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
        np.testing.assert_allclose(lo, section.length_min, rtol=1e-9)
        np.testing.assert_allclose(hi, section.length_max, rtol=1e-9)
    lo, hi = limits.s_range(section, 0.0, phi)
    assert np.all(lo == section.length_min) and np.all(hi == section.length_max)
    # straight at the ends of the length range (with one guide a strongly bent arc of length
    # length_max is feasible again, see the kappa_max_at_s notes)
    ends = [section.length_min] + ([section.length_max] if section is not FEW_GUIDES else [])
    for s in ends:
        assert np.all(np.abs(limits.kappa_max_at_s(section, s, phi)) <= 1e-12)
    for func in (limits.kappa_max_at, limits.s_at_kappa_max, limits.theta_max_at):
        assert np.all(np.isfinite(func(section, phi)))
    summary = limits.limits_summary(section)
    assert json.loads(json.dumps(summary)) == summary


def test_monotonicity(section):
    phi = np.linspace(-np.pi, np.pi, 25)
    kappa = np.linspace(0, 1, 401)[:, None] * limits.kappa_max_at(section, phi)
    lo, hi = limits.s_range(section, kappa, phi)
    assert np.all(np.diff(lo, axis=0) >= 0)
    if section.name != "one-guide":  # with one guide the backbone can outgrow l_max at large kappa
        assert np.all(np.diff(hi, axis=0) <= 0)
    # kappa_max_at_s rises to kappa_max_at at s_at_kappa_max, then falls
    peak = limits.s_at_kappa_max(section, phi)
    t = np.linspace(0, 1, 201)[:, None]
    rising = limits.kappa_max_at_s(section, section.length_min + t * (peak - section.length_min), phi)
    falling = limits.kappa_max_at_s(section, peak + t * (section.length_max - peak), phi)
    assert np.all(np.diff(rising, axis=0) >= -1e-9) and np.all(np.diff(falling, axis=0) <= 1e-9)
    np.testing.assert_allclose(rising[-1], limits.kappa_max_at(section, phi), rtol=1e-9)
    # a larger radius never allows more curvature
    wider = dataclasses.replace(section, radius=1.5 * section.radius)
    assert np.all(limits.kappa_max_at(wider, phi) <= limits.kappa_max_at(section, phi))


@pytest.mark.parametrize("name", ["paper", "air-octor-proximal"])
def test_cable_angles_past_half_a_turn_keep_every_internal_phi_within_the_angle_rule(name):
    # psi_0 = 350 deg: the analysis scans phi = psi_0 + [0, pi/N], which must not be refused as degrees
    for degrees in ((350.0, 110.0, 230.0), (-350.0, -230.0, -110.0)):
        radians = [math.radians(a) for a in degrees]
        turned = dataclasses.replace(SECTIONS[name], cable_angles=tuple(radians))
        wrapped = dataclasses.replace(turned, cable_angles=tuple(math.remainder(a, 2 * math.pi) for a in radians))
        got, want = limits.limits_summary(turned), limits.limits_summary(wrapped)
        for key in ("kappa_max", "kappa_2max", "s_kappa_max", "theta_kappa_max", "theta_max_range"):
            assert got[key] == pytest.approx(want[key], rel=1e-9), key
        np.testing.assert_allclose(got["phi_kappa_max"], want["phi_kappa_max"], atol=1e-9)


@pytest.mark.slow
@HYP
@given(
    name=st.sampled_from(list(SECTIONS)),
    phi=st.floats(-2 * np.pi, 2 * np.pi),
    turns=st.integers(-3, 3),
    frac=st.floats(0.0, 1.3),
    t=st.floats(0.0, 1.0),
)
def test_symmetry_with_the_cable_layout(name, phi, turns, frac, t):
    sec = SECTIONS[name]
    period = 2 * np.pi / sec.n_cables
    # within a full turn either way (more is refused as degrees): shifted by whole turns where needed
    mirror = math.remainder(2 * sec.cable_angles[1] - phi, 2 * np.pi)  # reflection about a cable angle
    shifted = math.remainder(phi + turns * period, 2 * np.pi)
    kappa = frac * limits.kappa_max(sec)
    s = sec.length_min + t * (sec.length_max - sec.length_min)
    for other in (shifted, mirror):
        for func in (limits.kappa_max_at, limits.s_at_kappa_max, limits.theta_max_at):
            assert func(sec, other) == pytest.approx(func(sec, phi), rel=1e-9)
        assert limits.s_range(sec, kappa, other) == pytest.approx(limits.s_range(sec, kappa, phi), rel=1e-9)
        assert limits.kappa_max_at_s(sec, s, other) == pytest.approx(
            limits.kappa_max_at_s(sec, s, phi), rel=1e-9, abs=1e-9
        )


@pytest.mark.slow
@HYP
@given(
    name=st.sampled_from(list(SECTIONS)),
    phi=st.floats(-np.pi, np.pi),
    kfrac=st.floats(0.0, 1.2),
    t=st.floats(-0.2, 1.2),
)
def test_s_range_kappa_max_at_s_and_the_box_agree(name, phi, kfrac, t):
    """s in s_range(kappa) <=> kappa <= kappa_max_at_s(s) <=> all lengths in the box."""
    sec = SECTIONS[name]
    kappa = kfrac * limits.kappa_max_at(sec, phi)
    s = sec.length_min + t * (sec.length_max - sec.length_min)
    lo, hi = limits.s_range(sec, kappa, phi)
    viol = float(_violation(sec, s, kappa, phi))
    if abs(viol) < 1e-9 or abs(limits.kappa_max_at_s(sec, s, phi) - kappa) < 1e-9:
        return  # on the boundary: any answer is within round-off
    in_box = viol <= 0
    assert (lo <= s <= hi) == in_box
    if sec is FEW_GUIDES:  # the feasible kappa at fixed s need not be an interval there (sup only)
        assert kappa <= limits.kappa_max_at_s(sec, s, phi) or not in_box
    else:
        assert (kappa <= limits.kappa_max_at_s(sec, s, phi)) == in_box
    peak = limits.kappa_max_at(sec, phi)
    if abs(kappa - peak) <= 1e-12 * peak:  # at the peak itself lo == hi up to round-off
        assert lo - hi <= 1e-12 * hi
    else:
        assert (lo <= hi) == (kappa <= peak)


def test_vectorised_shapes_and_scalars():
    phi = np.linspace(0, 1, 5)
    s = np.linspace(0.26, 0.34, 3)[:, None]
    assert limits.kappa_max_at_s(PAPER, s, phi).shape == (3, 5)
    assert limits.kappa_max_at_s(TENDON_4C[0], s, phi).shape == (3, 5)
    lo, hi = limits.s_range(AIR_OCTOR[0], np.ones((2, 1, 1)), phi)
    assert lo.shape == hi.shape == (2, 1, 5)
    assert np.ndim(limits.kappa_max_at(PAPER, 0.3)) == 0
    assert isinstance(limits.kappa_max(PAPER), float)
    f_min, f_max = limits.f_extremes(INTRINSIC_4, phi)
    assert f_min.shape == f_max.shape == (5,) and np.all(f_min < 0) and np.all(f_max > 0)


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: limits.s_range(PAPER, -1.0, 0.0), "kappa: curvature must be >= 0"),
        (lambda: limits.s_range(PAPER, np.nan, 0.0), "kappa: all values must be finite"),
        (lambda: limits.s_range(PAPER, 1.0, np.inf), "phi: all values must be finite"),
        (lambda: limits.kappa_max_at(PAPER, "north"), "phi: expected an array of numbers"),
        (lambda: limits.kappa_max_at_s(PAPER, 0.0, 0.0), "s: trunk length must be > 0"),
        (lambda: limits.kappa_max_at_s(AIR_OCTOR[0], -0.3, 0.0), "s: trunk length must be > 0"),
        (lambda: limits.kappa_max_at_s(PAPER, [0.3, 0.31], [0.0, 0.1, 0.2]), "do not broadcast"),
        (lambda: limits.kappa_max(planner.load_model("paper-section")), "section: expected a planner.Section"),
        (lambda: limits.limits_summary(None), "section: expected a planner.Section"),
        (lambda: limits.f_extremes(PAPER, [0.0, np.nan]), "phi: all values must be finite"),
        (lambda: limits.theta_max_at(PAPER, None), "phi"),
    ],
)
def test_bad_input_raises_invalid_input_error(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call()


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------


def test_cli_limits_json(capsys):
    assert cli.main(["limits", "--model", "paper-section", "--phi", "30", "--deg", "--kappa", "10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["sections"]
    assert row["kappa_max"] == pytest.approx(limits.kappa_max(PAPER))
    assert row["at_phi"]["kappa_max"] == pytest.approx(limits.kappa_max(PAPER))
    assert row["at_kappa"]["achievable"] is True
    assert row["at_kappa"]["s_lo"] == pytest.approx(0.25 / 0.95)
    assert row["at_kappa"]["s_hi"] == pytest.approx(0.35 / 1.1)
    # the same direction in rad, as every angle option takes by default
    assert cli.main(["limits", "--model", "paper-section", "--phi", str(np.radians(30)), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)["sections"][0]
    assert again["at_phi"]["kappa_max"] == pytest.approx(row["at_phi"]["kappa_max"], rel=1e-12)


def test_cli_limits_text(capsys):
    argv = ["limits", "--model", "air-octor", "--section", "distal", "--phi", "90", "--deg", "--kappa", "40"]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "section distal" in text and "proximal" not in text
    assert "kappa_max" in text and "not achievable" in text
    assert cli.main(["limits", "--model", "tendon-4c", "--section", "2"]) == 0
    text = capsys.readouterr().out
    assert "section distal" in text and "kappa_2max" in text


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["limits", "--model", "paper-section", "--phi", "0", "--kappa", "-1"], "kappa"),
        (["limits", "--model", "paper-section", "--kappa", "1"], "--kappa needs --phi"),
        (["limits", "--model", "air-octor", "--section", "3"], "not a section of air-octor"),
        (["limits", "--model", "paper-section", "--phi", "nan"], "phi"),
        (["limits", "--model", "paper-section", "--phi", "30"], "looks like degrees? give --deg"),
        (["limits", "--model", "no-such-model"], "no such model"),
    ],
)
def test_cli_limits_bad_input_exits_2(argv, match, capsys):
    assert cli.main(argv) == 2
    assert match in capsys.readouterr().err
