"""Tangle / untangle against the paper's printed example and an independent cable-path construction
(:func:`oracles.geometric_cable_lengths`), and the safety check that guards every setpoint."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import planner
from oracles import geometric_cable_lengths
from planner import LENGTH_TOLERANCE as LIMIT_TOLERANCE
from planner import InvalidInputError, limit_violations, section_length_violations
from planner.kinematics import config_from_lengths, lengths_from_config

ALL_MODELS = planner.available_models()
TENDON_MODELS = [n for n in ALL_MODELS if planner.load_model(n).is_tendon]
INTRINSIC_MODELS = [n for n in ALL_MODELS if not planner.load_model(n).is_tendon]
CM = 0.01


def random_feasible_config(rng, model):
    """(s, kappa, phi) per section with every own cable length inside the section's length box,
    judged by the geometric construction itself (rejection sampling)."""
    config = np.empty((model.n_sections, 3))
    for j, sec in enumerate(model.sections):
        single = planner.RobotModel(name="one", sections=(sec,))
        kmax = 2.0 * (sec.length_max - sec.length_min) / (sec.radius * (sec.length_max + sec.length_min))
        while True:
            c = [rng.uniform(sec.length_min, sec.length_max), rng.uniform(0.0, kmax), rng.uniform(-np.pi, np.pi)]
            if rng.random() < 0.05:
                c[1] = 0.0
            _, own = geometric_cable_lengths(single, np.array([c]))
            if own.min() >= sec.length_min and own.max() <= sec.length_max:
                break
        config[j] = c
    return config


def test_geometric_construction_reproduces_the_printed_formulas():
    """Sanity of the reference itself: one section, chords of a circle, checked by hand."""
    model = planner.load_model("air-octor")
    sec = model.sections[0]
    s, kappa, phi = 0.4, 2.5, 0.7
    d, n = sec.radius, sec.guides
    _, own = geometric_cable_lengths(planner.RobotModel(name="one", sections=(sec,)), np.array([[s, kappa, phi]]))
    # eq. (17): l = 2n sin(kappa s / 2n) (1/kappa - d sin phi), ... for cables at (-90, 30, 150) deg
    chord = 2 * n * math.sin(kappa * s / (2 * n))
    eq17 = chord * np.array(
        [
            1 / kappa - d * math.sin(phi),
            1 / kappa + d * math.sin(math.pi / 3 + phi),
            1 / kappa - d * math.cos(math.pi / 6 + phi),
        ]
    )
    np.testing.assert_allclose(own[0], eq17, rtol=1e-13)
    # straight: every cable is exactly s long
    _, own = geometric_cable_lengths(planner.RobotModel(name="one", sections=(sec,)), np.array([[s, 0.0, phi]]))
    np.testing.assert_allclose(own[0], s, rtol=1e-15)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "count"), [("tendon-3s", 300), ("air-octor", 200), ("tendon-4c", 200)])
def test_tangle_matches_geometric_cable_paths(name, count):
    """Hundreds of random feasible configurations: planner's section lengths equal the chord sums
    of each cable through its own section, and planner.tangle equals the chord sums from the base
    to each cable's end disc, through every proximal section and connector, to 1e-9 m."""
    model = planner.load_model(name)
    rng = np.random.default_rng(100 + len(name))
    configs = np.array([random_feasible_config(rng, model) for _ in range(count)])
    section_lengths = np.stack(
        [lengths_from_config(sec, configs[:, j]) for j, sec in enumerate(model.sections)], axis=-2
    )
    tangled = planner.tangle(model, section_lengths)
    untangled = planner.untangle(model, tangled)
    worst = 0.0
    for config, own_code, tangled_code, untangled_code in zip(configs, section_lengths, tangled, untangled):
        ref_tangled, ref_own = geometric_cable_lengths(model, config)
        np.testing.assert_allclose(own_code, ref_own, rtol=0, atol=1e-9)
        np.testing.assert_allclose(tangled_code, ref_tangled, rtol=0, atol=1e-9)
        np.testing.assert_allclose(untangled_code, ref_own, rtol=0, atol=1e-9)
        worst = max(worst, np.abs(tangled_code - ref_tangled).max())
    assert worst < 1e-12  # in fact it agrees to rounding


def eq17(s, kappa, phi, d, n):
    """The paper's eq. (17) as printed: cable lengths of a section whose cables sit at (-90, 30, 150) deg."""
    if kappa == 0.0:
        return np.full(3, s)
    chord = 2 * n * math.sin(kappa * s / (2 * n))
    return chord * np.array(
        [
            1 / kappa - d * math.sin(phi),
            1 / kappa + d * math.sin(math.pi / 3 + phi),
            1 / kappa - d * math.cos(math.pi / 6 + phi),
        ]
    )


@pytest.mark.slow
def test_tangle_matches_relative_rotation_rule_and_not_the_printed_pseudo_code():
    """The common-frame rule (the paper's Appendix B rotation is off for three sections), checked with
    the paper's own equations in each section's own cable frame.

    tendon-3s: section k's cables sit at (-90, 30, 150) deg - 40 deg (k - 1) in the common frame, so in
    section j's own frame phi_own = phi + 40 deg (j - 1), and the cables of section k cross section j
    at eq. (17) evaluated at phi_own + 40 deg (k - j). The Appendix B pseudo-code rotates by
    120 deg (k - 1)/n = 40 deg (k - 1) instead: the same for j = 1, wrong for j = 2 < k = 3.
    """
    model = planner.load_model("tendon-3s")
    step = math.radians(40.0)
    for j, sec in enumerate(model.sections):
        np.testing.assert_allclose(sec.psi, np.radians([-90.0, 30.0, 150.0]) - step * j, atol=1e-12)
    rng = np.random.default_rng(7)
    worst_paper = 0.0
    for _ in range(50):
        config = random_feasible_config(rng, model)
        own = []
        for j, sec in enumerate(model.sections):
            s, kappa, phi = config[j]
            own.append(eq17(s, kappa, phi + step * j, sec.radius, sec.guides))
            np.testing.assert_allclose(lengths_from_config(sec, config[j]), own[-1], rtol=1e-13)
        right = [o.copy() for o in own]
        paper = [o.copy() for o in own]
        for j in range(3):
            s, kappa, phi = config[j]
            sec = model.sections[j]
            for k in range(j + 1, 3):
                right[k] += eq17(s, kappa, phi + step * j + step * (k - j), sec.radius, sec.guides) + sec.connector
                paper[k] += eq17(s, kappa, phi + step * j + step * k, sec.radius, sec.guides) + sec.connector
        tangled = planner.tangle(model, np.array(own))
        np.testing.assert_allclose(tangled, np.array(right), rtol=1e-13)
        np.testing.assert_allclose(tangled[:2], np.array(paper)[:2], rtol=1e-13)
        worst_paper = max(worst_paper, np.abs(tangled[2] - paper[2]).max())
    assert worst_paper > 1e-3  # the printed rule misplaces the third section by millimetres


# ---------------------------------------------------------------------------
# The paper's printed Air-Octor example (Sec. III), cm -> m
# ---------------------------------------------------------------------------


def _cm(x):
    return np.asarray(x) * CM


def _within(value, printed, tol):
    return abs(value - printed) <= tol


def test_air_octor_printed_example():
    """Jones & Walker 2006, Sec. III: d = 4.5 cm, n = 8 guides, 3 cm rigid connector.

    Printed and checked here, each to half a unit of its last printed digit unless stated:

    * proximal (35.8, 30.9, 40.9) cm -> phi = 179 deg, kappa = 0.0358 /cm, s = 35.9 cm.
    * tangled distal (91.0, 69.2, 63.5) cm. The physically consistent untangle (the cable runs
      straight through the 3 cm connector, whose length is subtracted) gives (47.2, 35.4, 24.6) cm.
      The published untangled lengths (53.2, 41.3, 30.6) cm equal ours + 2 * 3 cm, i.e.
      l - l_p + 3 cm: the paper adds the connector where it should be subtracted. Our computation
      gives 41.37 cm for the printed 41.3 (so that one is checked to 0.07 cm, the printed value is
      truncated rather than rounded).
    * the printed distal configuration phi = -122 deg (common frame; the section's own cable frame,
      cables at (-90, 30, 150) deg, gives -62 deg), kappa = 0.0696 /cm, s = 41.9 cm comes from the
      printed lengths (53.2, 41.3, 30.6).
    * naive subtraction of the proximal lengths gives (55.2, 38.3, 22.6) cm -> phi = -121 deg,
      kappa = 0.108 /cm, s = 39.1 cm. Ours gives s = 39.155 cm, which rounds to 39.2: the printed 39.1
      is checked to 0.06 cm (truncated, or rounded from unrounded lengths).
    """
    model = planner.load_model("air-octor")
    prox, dist = model.sections
    assert (prox.radius, prox.guides, prox.connector) == pytest.approx((4.5 * CM, 8, 3 * CM))
    tangled = _cm([[35.8, 30.9, 40.9], [91.0, 69.2, 63.5]])

    # proximal section
    s, kappa, phi = config_from_lengths(prox, tangled[0])
    assert _within(math.degrees(phi), 179, 0.5)
    assert _within(kappa * CM, 0.0358, 0.00005)
    assert _within(s / CM, 35.9, 0.05)

    # physically consistent untangle
    untangled = planner.untangle(model, tangled)
    np.testing.assert_array_equal(untangled[0], tangled[0])  # proximal: identical by definition
    ours = untangled[1] / CM
    for got, printed in zip(ours, [47.2, 35.4, 24.6]):
        assert _within(got, printed, 0.05)
    # ... and tangling it back gives the measured lengths
    np.testing.assert_allclose(planner.tangle(model, untangled), tangled, rtol=1e-13)

    # the published figures: ours + 2 c (c added instead of subtracted)
    published = ours + 2 * 3.0
    assert _within(published[0], 53.2, 0.05)
    assert _within(published[1], 41.3, 0.07)  # 41.37 computed
    assert not _within(published[1], 41.3, 0.05)  # the stated discrepancy is real
    assert _within(published[2], 30.6, 0.05)
    # the same without planner.untangle: the path of the distal cables through the proximal section
    # from the geometric construction, l_p; published = l - l_p + c, ours = l - l_p - c
    through = planner.RobotModel(name="through", sections=(replace(prox, cable_angles=dist.cable_angles),))
    _, l_p = geometric_cable_lengths(through, np.array([[s, kappa, phi]]))
    np.testing.assert_allclose(tangled[1] - l_p[0] - prox.connector, untangled[1], atol=1e-12)
    np.testing.assert_allclose(tangled[1] - l_p[0] + prox.connector, published * CM, atol=1e-12)

    # the printed distal configuration comes from the printed lengths
    printed_lengths = _cm([53.2, 41.3, 30.6])
    s2, kappa2, phi2 = config_from_lengths(dist, printed_lengths)
    assert _within(math.degrees(phi2), -122, 0.5)
    assert _within(kappa2 * CM, 0.0696, 0.00005)
    assert _within(s2 / CM, 41.9, 0.05)
    own_frame = replace(dist, cable_angles=prox.cable_angles)
    s2o, kappa2o, phi2o = config_from_lengths(own_frame, printed_lengths)
    assert _within(math.degrees(phi2o), -62, 0.5)
    assert (s2o, kappa2o) == pytest.approx((s2, kappa2), rel=1e-12)

    # naive subtraction
    naive = tangled[1] - tangled[0]
    for got, printed in zip(naive / CM, [55.2, 38.3, 22.6]):
        assert _within(got, printed, 1e-9)
    s3, kappa3, phi3 = config_from_lengths(dist, naive)
    assert _within(math.degrees(phi3), -121, 0.5)
    assert _within(kappa3 * CM, 0.108, 0.0005)
    assert _within(s3 / CM, 39.1, 0.06)  # 39.155 computed
    assert not _within(s3 / CM, 39.1, 0.05)  # the rounding discrepancy stated above is real


def test_straight_proximal_section_adds_its_length_and_the_connector():
    """Appendix B: with the proximal section straight every distal cable gets l_2 = s_p (+ connector) + l_d."""
    model = planner.load_model("air-octor")
    s_p = 0.37
    l_d = np.array([0.5, 0.41, 0.33])
    tangled = planner.tangle(model, np.array([[s_p] * 3, l_d]))
    np.testing.assert_allclose(tangled[1], s_p + 0.03 + l_d, rtol=1e-15)
    np.testing.assert_array_equal(tangled[0], s_p)


# ---------------------------------------------------------------------------
# Round trips, identities, shapes
# ---------------------------------------------------------------------------


def _random_section_lengths(rng, model, batch):
    """Per-section lengths of random arcs in each section's length box (N = 3: any box point)."""
    out = np.empty((*batch, model.n_sections, model.n_cables))
    for j, sec in enumerate(model.sections):
        if sec.n_cables == 3:
            out[..., j, :] = rng.uniform(sec.length_min, sec.length_max, (*batch, 3))
        else:  # N > 3: lengths of arcs, by rejection into the box
            flat = out[..., j, :].reshape(-1, sec.n_cables)
            for i in range(len(flat)):
                while True:
                    s = rng.uniform(sec.length_min, sec.length_max)
                    kappa = rng.uniform(0, 2 * (sec.length_max - sec.length_min) / (sec.radius * sec.length_max))
                    cand = lengths_from_config(sec, [s, kappa, rng.uniform(-np.pi, np.pi)])
                    if cand.min() >= sec.length_min and cand.max() <= sec.length_max:
                        flat[i] = cand
                        break
            out[..., j, :] = flat.reshape(out[..., j, :].shape)
    flat = out.reshape(-1, model.n_sections, model.n_cables)
    flat[0] = model.length_min[:, None]  # all straight
    flat[1, 0] = model.sections[0].length_mid  # straight proximal, bent distal
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL_MODELS)
def test_tangle_untangle_round_trips(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(200)
    L = _random_section_lengths(rng, model, (500,))
    cables = planner.tangle(model, L)
    np.testing.assert_allclose(planner.untangle(model, cables), L, rtol=1e-12)
    np.testing.assert_allclose(planner.tangle(model, planner.untangle(model, cables)), cables, rtol=1e-12)
    if model.is_tendon:
        # distal cables are longer than their own section part: they cross every proximal section
        assert np.all(cables[:, 1:] > L[:, 1:] + 0.5 * model.length_min[0])
    # batch shape (..., n_sections, N) preserved and equal to row-by-row
    L2 = L[:12].reshape(3, 4, model.n_sections, model.n_cables)
    T2 = planner.tangle(model, L2)
    assert T2.shape == L2.shape
    assert planner.untangle(model, T2).shape == L2.shape
    np.testing.assert_allclose(T2[2, 1], planner.tangle(model, L2[2, 1]), rtol=1e-15)


@pytest.mark.parametrize("name", INTRINSIC_MODELS)
def test_intrinsic_tangle_is_the_identity(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(300)
    L = _random_section_lengths(rng, model, (50,))
    out = planner.tangle(model, L)
    np.testing.assert_array_equal(out, L)
    np.testing.assert_array_equal(planner.untangle(model, L), L)
    out[...] = 1.0  # a copy, not a view of the input
    assert not np.any(L == 1.0)


def test_tangle_is_invariant_under_a_rotation_of_the_whole_robot():
    """Turning every cable angle and every phi by the same angle about the base z axis changes nothing."""
    model = planner.load_model("tendon-3s")
    turn = 0.77
    rotated = planner.RobotModel(
        name="turned",
        sections=tuple(replace(s, cable_angles=tuple(a + turn for a in s.cable_angles)) for s in model.sections),
    )
    rng = np.random.default_rng(400)
    for _ in range(20):
        config = random_feasible_config(rng, model)
        turned = config.copy()
        turned[:, 2] += turn
        a = planner.tangle(model, np.stack([lengths_from_config(s, c) for s, c in zip(model.sections, config)]))
        b = planner.tangle(rotated, np.stack([lengths_from_config(s, c) for s, c in zip(rotated.sections, turned)]))
        np.testing.assert_allclose(a, b, rtol=1e-13)


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("fn", [planner.tangle, planner.untangle])
@pytest.mark.parametrize("name", ["tendon-3s", "octarm"])
def test_bad_lengths_raise(fn, name):
    model = planner.load_model(name)
    good = planner.tangle(model, np.full((model.n_sections, model.n_cables), 0.3))
    fn(model, good)
    what = "section_lengths" if fn is planner.tangle else "cable_lengths"
    cases = []
    for value, words in [(np.nan, "finite"), (np.inf, "finite"), (0.0, "> 0"), (-0.2, "> 0")]:
        bad = good.copy()
        bad[-1, 1] = value
        cases.append((bad, words))
    cases += [(good[:-1], "shape"), (good[:, :-1], "shape"), (good[0], "dimensions"), ("x", "numbers")]
    for bad, words in cases:
        with pytest.raises(InvalidInputError, match=what) as info:
            fn(model, bad)
        assert words in str(info.value)


def test_untangle_rejects_lengths_no_configuration_explains():
    model = planner.load_model("tendon-3s")
    L = np.full((3, 3), 0.2)
    cables = planner.tangle(model, L)
    # the distal cables are shorter than the path through the proximal sections
    bad = cables.copy()
    bad[2] = 0.3
    with pytest.raises(InvalidInputError, match="section 3") as info:
        planner.untangle(model, bad)
    assert "take more cable than was measured" in str(info.value)
    bad = cables.copy()
    bad[1] = 0.15
    with pytest.raises(InvalidInputError, match="section 2"):
        planner.untangle(model, bad)
    # proximal lengths whose differences no arc through 10 guides allows
    bad = cables.copy()
    bad[0] = [0.01, 1.0, 1.0]
    with pytest.raises(InvalidInputError, match="too large"):
        planner.untangle(model, bad)
    with pytest.raises(InvalidInputError, match="too large"):
        planner.tangle(model, bad)


# ---------------------------------------------------------------------------
# Safety check
# ---------------------------------------------------------------------------


def _feasible_cables(model, rng, n):
    L = np.empty((n, model.n_sections, model.n_cables))
    for i in range(n):
        while True:
            cand = _random_section_lengths(rng, model, (3,))[2]
            cables = planner.tangle(model, cand)
            ok = all(
                (sec.actuator_min is None or cables[j].min() >= sec.actuator_min)
                and (sec.actuator_max is None or cables[j].max() <= sec.actuator_max)
                for j, sec in enumerate(model.sections)
            )
            if ok:
                L[i] = cand
                break
    return planner.tangle(model, L), L


@pytest.mark.parametrize("name", ALL_MODELS)
def test_limit_violations_empty_for_feasible_setpoints(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(500)
    cables, L = _feasible_cables(model, rng, 30)
    assert limit_violations(model, cables) == []
    assert limit_violations(model, cables[0]) == []
    assert section_length_violations(model, L) == []
    # the box corners themselves are feasible (within the tolerance)
    corner = np.broadcast_to(model.length_min[:, None], L.shape[1:]).copy()
    corner[-1] = model.sections[-1].length_max
    if all(s.actuator_min is None for s in model.sections):
        assert section_length_violations(model, corner) == []


def test_limit_violations_finds_every_kind():
    model = planner.load_model("tendon-3s")
    rng = np.random.default_rng(600)
    cables, L = _feasible_cables(model, rng, 5)

    out = limit_violations(model, cables[..., :2])
    assert len(out) == 1 and "shape" in out[0]
    out = limit_violations(model, cables[0, 0])
    assert len(out) == 1 and "shape" in out[0]

    bad = cables.copy()
    bad[3, 1, 2] = np.nan
    out = limit_violations(model, bad)
    assert len(out) == 1 and "non-finite" in out[0] and "(3, 1, 2)" in out[0]
    bad[3, 1, 2] = np.inf
    assert "non-finite" in limit_violations(model, bad)[0]

    # section length box (untangled), proximal section: no actuator limits there
    sec = model.sections[0]
    bad_L = L.copy()
    bad_L[2, 0, 1] = sec.length_max + 1e-6
    out = limit_violations(model, planner.tangle(model, bad_L))
    assert any("section 1 length 2" in v and ">" in v and "(2,)" in v for v in out), out
    bad_L = L.copy()
    bad_L[4, 0] = sec.length_min - 1e-6
    out = limit_violations(model, planner.tangle(model, bad_L))
    assert any("section 1 length" in v and "<" in v for v in out), out
    # a violation inside the tolerance is not reported
    bad_L = L.copy()
    bad_L[4, 0] = sec.length_min - 0.5 * LIMIT_TOLERANCE
    assert limit_violations(model, planner.tangle(model, bad_L)) == []

    # the distal section's own length box
    bad_L = L.copy()
    bad_L[1, 2, 0] = model.sections[2].length_max + 1e-4
    out = limit_violations(model, planner.tangle(model, bad_L))
    assert any("section 3 length 1" in v for v in out), out

    # actuator travel box on the tangled lengths
    bad = cables.copy()
    bad[0, 1, 0] = model.sections[1].actuator_max + 1e-6
    out = limit_violations(model, bad)
    assert any("section 2 actuator 1" in v and ">" in v for v in out), out
    bad = cables.copy()
    bad[0, 2, 1] = model.sections[2].actuator_min - 1e-6
    out = limit_violations(model, bad)
    assert any("section 3 actuator 2" in v and "<" in v for v in out), out

    # setpoints that do not untangle at all
    bad = cables.copy()
    bad[0, 2] = 0.05
    out = limit_violations(model, bad)
    assert any("do not untangle" in v for v in out), out

    # section_length_violations: the same, from untangled lengths
    bad_L = L.copy()
    bad_L[0, 1, 1] = np.nan
    assert section_length_violations(model, bad_L) != []
    bad_L = L.copy()
    bad_L[0, 1, 1] = model.sections[1].length_min - 1e-6
    assert any("section 2 length 2" in v for v in section_length_violations(model, bad_L))


def test_limit_violations_intrinsic_box():
    model = planner.load_model("octarm")
    L = np.broadcast_to(model.straight_config()[:, :1], (3, 3)).copy()
    assert limit_violations(model, L) == []
    L[2, 0] = model.sections[2].length_max + 1e-6
    out = limit_violations(model, L)
    assert len(out) == 1 and "section 3 length 1" in out[0]
    L[2, 0] = model.sections[2].length_min - 1e-6
    assert "<" in limit_violations(model, L)[0]
