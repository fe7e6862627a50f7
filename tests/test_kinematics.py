"""Constant-curvature kinematics checked against independent references.

Every expected value here comes from something other than the code under test:
the paper's printed equations (1), (5), (15), (16), (17) written out by hand,
closed-form circle geometry, rotation matrices built by hand or with scipy,
finite differences and Taylor series. SI units throughout.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import planner
from oracles import rot_y, rot_z
from planner import InvalidInputError
from planner.kinematics import config_from_lengths, lengths_from_config, section_transform

SQRT3 = math.sqrt(3.0)
ALL_MODELS = planner.available_models()


# ---------------------------------------------------------------------------
# Independent references
# ---------------------------------------------------------------------------


def homogeneous(R, p):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def trans_z(c):
    T = np.eye(4)
    T[2, 3] = c
    return T


def arc_by_hand(s, kappa, phi):
    """Rz(phi) Ry(-kappa s) Rz(-phi) as explicit matrices, translation as printed in eq. (15)."""
    R = rot_z(phi) @ rot_y(-kappa * s) @ rot_z(-phi)
    if kappa == 0.0:
        p = np.array([0.0, 0.0, s])
    else:
        ks = kappa * s
        p = np.array(
            [
                math.cos(phi) * (math.cos(ks) - 1) / kappa,
                math.sin(phi) * (math.cos(ks) - 1) / kappa,
                math.sin(ks) / kappa,
            ]
        )
    return homogeneous(R, p)


def arc_by_series(s, kappa, phi, terms=12):
    """The arc's tip position from Taylor series of (1 - cos t)/t and sin t/t (valid for small t)."""
    t = kappa * s
    one_minus_cos_over_t = sum((-1) ** (m + 1) * t ** (2 * m - 1) / math.factorial(2 * m) for m in range(1, terms))
    sin_over_t = sum((-1) ** m * t ** (2 * m) / math.factorial(2 * m + 1) for m in range(terms))
    return np.array(
        [-math.cos(phi) * s * one_minus_cos_over_t, -math.sin(phi) * s * one_minus_cos_over_t, s * sin_over_t]
    )


def random_configs(rng, n, s_range=(0.1, 0.5), kappa_max=6.0):
    s = rng.uniform(*s_range, n)
    kappa = rng.uniform(0.0, kappa_max, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.stack([s, kappa, phi], axis=-1)


def random_model_config(rng, model, batch=()):
    """Feasible-looking (s, kappa, phi) per section: lengths in the box, bends well inside the limits."""
    out = np.empty((*batch, model.n_sections, 3))
    for j, sec in enumerate(model.sections):
        out[..., j, 0] = rng.uniform(sec.length_min, sec.length_max, batch)
        out[..., j, 1] = rng.uniform(0.0, 0.5 / sec.radius * (sec.length_max - sec.length_min) / sec.length_max, batch)
        out[..., j, 2] = rng.uniform(-np.pi, np.pi, batch)
    return out


def wrap(a):
    """Angle difference wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------------------
# One arc: closed forms
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("s", [0.05, 0.3, 1.7])
@pytest.mark.parametrize("phi", [0.0, 1.0, -2.5, np.pi])
def test_straight_section_is_a_pure_translation_along_z(s, phi):
    T = section_transform([s, 0.0, phi])
    expected = np.eye(4)
    expected[2, 3] = s
    np.testing.assert_array_equal(T, expected)


@pytest.mark.parametrize("phi", [0.0, np.pi / 2, np.pi, -np.pi / 2, 0.7, -2.2])
def test_quarter_half_and_full_circle(phi):
    s = 0.3
    r = 2 * s / np.pi  # quarter circle: kappa s = pi/2
    out = np.array([math.cos(phi), math.sin(phi), 0.0])  # the arc bends toward -out (eq. 15)
    T = section_transform([s, 1 / r, phi])
    np.testing.assert_allclose(T[:3, 3], -r * out + [0, 0, r], atol=1e-15)
    np.testing.assert_allclose(T[:3, 2], -out, atol=1e-15)  # tangent turned by 90 deg toward -out
    axis = np.array([math.sin(phi), -math.cos(phi), 0.0])
    np.testing.assert_allclose(T[:3, :3] @ axis, axis, atol=1e-15)  # the bending axis is fixed
    np.testing.assert_allclose(T[:3, :3] @ out, [0, 0, 1], atol=1e-15)  # no twist: out turns up
    # half circle: tip at 2r toward -out, pointing down
    T = section_transform([s, np.pi / s, phi])
    r = s / np.pi
    np.testing.assert_allclose(T[:3, 3], -2 * r * out, atol=1e-15)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-15)
    # full circle: back at the base with the base orientation
    T = section_transform([s, 2 * np.pi / s, phi])
    np.testing.assert_allclose(T, np.eye(4), atol=1e-15)


def test_section_transform_matches_hand_built_rz_ry_rz_and_eq15():
    rng = np.random.default_rng(1)
    configs = random_configs(rng, 300, kappa_max=20.0)
    T = section_transform(configs)
    for c, Tc in zip(configs, T):
        np.testing.assert_allclose(Tc, arc_by_hand(*c), rtol=0, atol=1e-14)


def test_rotation_matches_scipy_rotation_about_the_bending_axis():
    """The arc's rotation is a turn by kappa s about the axis (sin phi, -cos phi, 0)."""
    from scipy.spatial.transform import Rotation  # (imported where used: collecting the suite stays fast)

    rng = np.random.default_rng(2)
    configs = random_configs(rng, 200, kappa_max=20.0)
    axis = np.stack([np.sin(configs[:, 2]), -np.cos(configs[:, 2]), np.zeros(len(configs))], axis=-1)
    R = Rotation.from_rotvec(axis * (configs[:, 0] * configs[:, 1])[:, None]).as_matrix()
    np.testing.assert_allclose(section_transform(configs)[:, :3, :3], R, rtol=0, atol=1e-14)


def test_points_of_an_arc_lie_on_its_circle():
    """Every point of the arc is 1/kappa from the centre of curvature, in the bending plane."""
    rng = np.random.default_rng(3)
    for s, kappa, phi in random_configs(rng, 50, kappa_max=20.0):
        if kappa < 1e-3:
            continue
        centre = -np.array([math.cos(phi), math.sin(phi), 0.0]) / kappa
        t = np.linspace(0, s, 17)
        T = section_transform(np.stack([t[1:], np.full(16, kappa), np.full(16, phi)], axis=-1))
        p = T[:, :3, 3]
        np.testing.assert_allclose(np.linalg.norm(p - centre, axis=-1), 1 / kappa, rtol=1e-12)
        np.testing.assert_allclose(p @ [-math.sin(phi), math.cos(phi), 0.0], 0.0, atol=1e-14)


def test_frames_are_orthonormal_with_det_one():
    rng = np.random.default_rng(4)
    T = section_transform(random_configs(rng, 500, kappa_max=40.0))
    R = T[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(T), 4)))
    for name in ALL_MODELS:
        model = planner.load_model(name)
        F = planner.section_frames(model, random_model_config(rng, model, (50,)))
        R = F[..., :3, :3]
        np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-13)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-13)


def test_tip_z_axis_is_the_finite_difference_backbone_tangent_and_its_derivative_is_kappa():
    rng = np.random.default_rng(5)
    h = 1e-5
    for s, kappa, phi in random_configs(rng, 100, kappa_max=10.0):

        def p(t, kappa=kappa, phi=phi):
            return section_transform([t, kappa, phi])[:3, 3]

        def z(t, kappa=kappa, phi=phi):
            return section_transform([t, kappa, phi])[:3, 2]

        tangent = (p(s + h) - p(s - h)) / (2 * h)
        np.testing.assert_allclose(section_transform([s, kappa, phi])[:3, 2], tangent, atol=1e-8)
        # Frenet: dz/ds = kappa * (unit normal), the normal pointing toward the centre of curvature
        dz = (z(s + h) - z(s - h)) / (2 * h)
        np.testing.assert_allclose(np.linalg.norm(dz), kappa, atol=1e-7)
        if kappa > 1e-2:
            centre = -np.array([math.cos(phi), math.sin(phi), 0.0]) / kappa
            normal = centre - p(s)
            np.testing.assert_allclose(dz / kappa, normal / np.linalg.norm(normal), atol=1e-7)


def test_tip_tangent_of_a_multi_section_robot_is_the_finite_difference_tangent():
    rng = np.random.default_rng(6)
    h = 1e-6
    for name in ("tendon-3s", "octarm"):  # neither has a connector after its last section
        model = planner.load_model(name)
        assert model.sections[-1].connector == 0.0
        for config in random_model_config(rng, model, (20,)):
            plus, minus = config.copy(), config.copy()
            plus[-1, 0] += h
            minus[-1, 0] -= h
            tangent = (planner.tip_position(model, plus) - planner.tip_position(model, minus)) / (2 * h)
            np.testing.assert_allclose(planner.tip_transform(model, config)[:3, 2], tangent, atol=1e-8)


@pytest.mark.parametrize("theta", [1e-300, 1e-12, 1e-8, 1e-5, 9.99e-4, 1e-3, 1.001e-3, 3e-3, 1e-2, 0.1])
def test_small_bends_against_taylor_series(theta):
    """Both sides of the series/closed-form switch agree with an independent series to rounding."""
    for s, phi in [(0.3, 0.4), (0.15, -2.9), (1.2, np.pi)]:
        kappa = theta / s
        T = section_transform([s, kappa, phi])
        np.testing.assert_allclose(T[:3, 3], arc_by_series(s, kappa, phi), rtol=0, atol=1e-15 * s)
        R = rot_z(phi) @ rot_y(-theta) @ rot_z(-phi)
        np.testing.assert_allclose(T[:3, :3], R, rtol=0, atol=1e-15)


def test_continuity_across_zero_curvature():
    """kappa = 0, 1e-12 agree to rounding; 1e-6 and 1e-4 differ from kappa = 0 by the first-order term only."""
    for s, phi in [(0.3, 0.0), (0.2, 2.0), (0.45, -np.pi + 1e-9)]:
        T0 = section_transform([s, 0.0, phi])
        # kappa = 1e-12: the difference is the first-order term kappa s ~ 3e-13, nothing more
        np.testing.assert_allclose(section_transform([s, 1e-12, phi]), T0, rtol=0, atol=1e-12)
        out = np.array([math.cos(phi), math.sin(phi), 0.0])
        skew = np.array([[0, 0, -out[0]], [0, 0, -out[1]], [out[0], out[1], 0]])  # dR/d(kappa s) at 0
        for kappa in (1e-9, 1e-6, 1e-4):
            T = section_transform([s, kappa, phi])
            first = np.zeros((4, 4))
            first[:3, :3] = kappa * s * skew
            first[:3, 3] = -kappa * s * s / 2 * out
            residual = np.abs(T - T0 - first).max()
            assert residual <= 2 * (kappa * s) ** 2 * max(s, 1.0) + 2e-16
            assert np.abs(T - T0).max() >= 0.4 * kappa * s * min(s, 1.0)  # the first-order term is really there


def test_compose_two_arcs_of_equal_curvature_and_direction():
    """Two arcs with the same kappa and phi make one arc of the summed length (a circle is a circle)."""
    rng = np.random.default_rng(7)
    for s1, kappa, phi in random_configs(rng, 100, kappa_max=20.0):
        s2 = rng.uniform(0.05, 0.5)
        np.testing.assert_allclose(
            section_transform([s1, kappa, phi]) @ section_transform([s2, kappa, phi]),
            section_transform([s1 + s2, kappa, phi]),
            atol=1e-13,
        )


# ---------------------------------------------------------------------------
# Multi-section chaining
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL_MODELS)
def test_chaining_matches_hand_built_matrices_with_connectors(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(8)
    configs = random_model_config(rng, model, (40,))
    frames = planner.section_frames(model, configs)
    tips = planner.tip_transform(model, configs)
    assert frames.shape == (40, model.n_sections + 1, 4, 4)
    for config, F, tip in zip(configs, frames, tips):
        T = np.eye(4)
        np.testing.assert_array_equal(F[0], T)
        for j, section in enumerate(model.sections):
            T = T @ arc_by_hand(*config[j]) @ trans_z(section.connector)
            np.testing.assert_allclose(F[j + 1], T, atol=1e-13)
        np.testing.assert_allclose(tip, T, atol=1e-13)
        np.testing.assert_allclose(planner.tip_position(model, config), T[:3, 3], atol=1e-13)


def test_straight_robot_tip_is_the_sum_of_lengths_and_connectors():
    for name in ALL_MODELS:
        model = planner.load_model(name)
        config = model.straight_config()
        config[:, 2] = [0.3, -1.0, 2.0][: model.n_sections]  # phi is irrelevant when straight
        expected = sum(sec.length_mid + sec.connector for sec in model.sections)
        np.testing.assert_allclose(planner.tip_position(model, config), [0.0, 0.0, expected], atol=1e-15)
        np.testing.assert_allclose(planner.tip_transform(model, config)[:3, :3], np.eye(3), atol=1e-15)


def test_air_octor_planar_two_quarter_circles_closed_form():
    """Proximal quarter circle, 3 cm connector, distal quarter circle in the same plane: a U shape."""
    model = planner.load_model("air-octor")
    c = model.sections[0].connector
    s1, s2 = 0.3, 0.4
    r1, r2 = 2 * s1 / np.pi, 2 * s2 / np.pi
    config = [[s1, 1 / r1, 0.0], [s2, 1 / r2, 0.0]]
    # proximal ends at (-r1, 0, r1) pointing -x, connector to (-r1 - c, 0, r1),
    # the distal quarter turns from -x to -z: ends r2 further in -x and r2 lower.
    np.testing.assert_allclose(planner.tip_position(model, config), [-r1 - c - r2, 0.0, r1 - r2], atol=1e-15)
    np.testing.assert_allclose(planner.tip_transform(model, config)[:3, 2], [0, 0, -1], atol=1e-15)


# ---------------------------------------------------------------------------
# Backbone
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ALL_MODELS)
@pytest.mark.parametrize("pps", [2, 7, 40])
def test_backbone_counts_endpoints_and_arc_length(name, pps):
    model = planner.load_model(name)
    rng = np.random.default_rng(9)
    config = random_model_config(rng, model)
    config[0, 1] = 0.0  # one straight section among bent ones
    pts = planner.backbone(model, config, points_per_section=pps)
    n_conn = sum(1 for sec in model.sections if sec.connector > 0)
    assert pts.shape == (model.n_sections * pps + n_conn, 3)
    np.testing.assert_array_equal(pts[0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(pts[-1], planner.tip_position(model, config), atol=1e-14)
    # Sum of straight segments = exact chord sum of each circle + connectors (+ zero-length joins).
    expected = 0.0
    for (s, kappa, _), sec in zip(config, model.sections):
        m = pps - 1
        expected += s if kappa == 0 else m * 2 * math.sin(kappa * s / (2 * m)) / kappa
        expected += sec.connector
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=-1)
    np.testing.assert_allclose(seg.sum(), expected, rtol=1e-13)


def test_backbone_dense_sampling_length_tends_to_s_and_points_are_equally_spaced():
    model = planner.load_model("tendon-3s")
    config = np.array([[0.2, 8.0, 0.3], [0.18, 12.0, -2.0], [0.22, 5.0, 2.9]])
    pts = planner.backbone(model, config, points_per_section=2001)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=-1)
    total = config[:, 0].sum() + sum(sec.connector for sec in model.sections)
    np.testing.assert_allclose(seg.sum(), total, rtol=1e-7)
    first = seg[:2000]
    np.testing.assert_allclose(first, first[0], rtol=1e-10)
    # the section ends sit on the section frames
    F = planner.section_frames(model, config)
    np.testing.assert_allclose(pts[2000], (F[1] @ np.linalg.inv(trans_z(0.01)))[:3, 3], atol=1e-14)
    np.testing.assert_allclose(pts[2001], F[1][:3, 3], atol=1e-14)


def test_batch_shapes_and_batched_equals_loop():
    rng = np.random.default_rng(10)
    for name in ALL_MODELS:
        model = planner.load_model(name)
        ns, nc = model.n_sections, model.n_cables
        configs = random_model_config(rng, model, (3, 4))
        assert planner.tip_transform(model, configs).shape == (3, 4, 4, 4)
        assert planner.tip_position(model, configs).shape == (3, 4, 3)
        assert planner.section_frames(model, configs).shape == (3, 4, ns + 1, 4, 4)
        bb = planner.backbone(model, configs, points_per_section=5)
        P = ns * 5 + sum(1 for sec in model.sections if sec.connector > 0)
        assert bb.shape == (3, 4, P, 3)
        for a in range(3):
            for b in range(4):
                np.testing.assert_array_equal(
                    planner.tip_transform(model, configs[a, b]), planner.tip_transform(model, configs)[a, b]
                )
                np.testing.assert_array_equal(planner.backbone(model, configs[a, b], 5), bb[a, b])
        sec = model.sections[0]
        one = configs[..., 0, :]
        L = lengths_from_config(sec, one)
        assert L.shape == (3, 4, nc)
        assert config_from_lengths(sec, L).shape == (3, 4, 3)
        assert section_transform(one).shape == (3, 4, 4, 4)
        np.testing.assert_array_equal(L[1, 2], lengths_from_config(sec, one[1, 2]))
        np.testing.assert_array_equal(section_transform(one)[2, 3], section_transform(one[2, 3]))


# ---------------------------------------------------------------------------
# Lengths <-> configuration against the printed equations
# ---------------------------------------------------------------------------


def test_intrinsic_lengths_match_printed_eq5_and_inverse_matches_eq1():
    section = planner.load_model("paper-section").sections[0]
    d = section.radius
    rng = np.random.default_rng(11)
    for s, kappa, phi in random_configs(rng, 300, s_range=(0.25, 0.35), kappa_max=20.0):
        expected = s * np.array(
            [
                1 - kappa * d * math.sin(phi),
                1 + kappa * d * math.sin(np.pi / 3 + phi),
                1 - kappa * d * math.cos(np.pi / 6 + phi),
            ]
        )
        L = lengths_from_config(section, [s, kappa, phi])
        np.testing.assert_allclose(L, expected, rtol=1e-14)
        l1, l2, l3 = L
        g = l1 * l1 + l2 * l2 + l3 * l3 - l1 * l2 - l2 * l3 - l1 * l3
        eq1 = [
            (l1 + l2 + l3) / 3,
            2 * math.sqrt(g) / (d * (l1 + l2 + l3)),
            math.atan2(l3 + l2 - 2 * l1, SQRT3 * (l2 - l3)),
        ]
        got = config_from_lengths(section, L)
        np.testing.assert_allclose(got[:2], eq1[:2], rtol=1e-11, atol=1e-9)
        if kappa * s > 1e-3:
            assert abs(wrap(got[2] - eq1[2])) < 1e-9


def test_tendon_lengths_match_printed_eq17_and_inverse_matches_eq16():
    model = planner.load_model("air-octor")
    section = model.sections[0]  # cables at (-90, 30, 150) deg, as in the paper's equations
    d, n = section.radius, section.guides
    rng = np.random.default_rng(12)
    for s, kappa, phi in random_configs(rng, 300, s_range=(0.25, 0.5), kappa_max=6.0):
        chord = 2 * n * math.sin(kappa * s / (2 * n))
        if kappa == 0:
            continue
        expected = chord * np.array(
            [
                1 / kappa - d * math.sin(phi),
                1 / kappa + d * math.sin(np.pi / 3 + phi),
                1 / kappa - d * math.cos(np.pi / 6 + phi),
            ]
        )
        L = lengths_from_config(section, [s, kappa, phi])
        np.testing.assert_allclose(L, expected, rtol=1e-13)
        l1, l2, l3 = L
        g = l1 * l1 + l2 * l2 + l3 * l3 - l1 * l2 - l2 * l3 - l1 * l3
        s16 = n * d * (l1 + l2 + l3) / math.sqrt(g) * math.asin(math.sqrt(g) / (3 * n * d))
        got = config_from_lengths(section, L)
        np.testing.assert_allclose(got[0], s16, rtol=1e-10)
        np.testing.assert_allclose(got[0], s, rtol=1e-10)
        np.testing.assert_allclose(got[1], kappa, rtol=1e-9)
    # the distal section's cables are rotated by -60 deg: eq. (17) evaluated at phi + 60 deg
    distal = model.sections[1]
    s, kappa, phi = 0.4, 3.0, 0.5
    np.testing.assert_allclose(
        lengths_from_config(distal, [s, kappa, phi]),
        lengths_from_config(section, [s, kappa, phi + np.pi / 3]),
        rtol=1e-14,
    )


def test_paper_kappa_max_at_the_box_corner():
    """Eq. (3), checked in the paper: l = 25..35 cm, d = 1 cm gives kappa_max = 0.235 /cm at (l_min, l_min, l_max)."""
    section = planner.load_model("paper-section").sections[0]
    s, kappa, _ = config_from_lengths(section, [0.25, 0.25, 0.35])
    assert abs(kappa / 100 - 0.235) <= 0.0005
    assert abs(s * 100 - 28.3) <= 0.05  # s = (25 + 25 + 35)/3 = 28.33 cm


def test_four_cable_inverse_is_the_least_squares_arc():
    """For N = 4 an arbitrary length vector is generally not an arc; the inverse returns the arc whose
    lengths are the least-squares fit of l in span{1, cos psi, sin psi} (the first Fourier mode)."""
    section = planner.load_model("tendon-4c").sections[1]
    psi = section.psi
    A = np.stack([np.ones(4), np.cos(psi), np.sin(psi)], axis=-1)
    rng = np.random.default_rng(13)
    for _ in range(200):
        L = rng.uniform(section.length_min, section.length_max, 4)
        coef, *_ = np.linalg.lstsq(A, L, rcond=None)
        back = lengths_from_config(section, config_from_lengths(section, L))
        np.testing.assert_allclose(back, A @ coef, rtol=1e-12)


# ---------------------------------------------------------------------------
# Round trips, every shipped model
# ---------------------------------------------------------------------------


def _special_configs(section):
    s = section.length_mid
    pi = np.pi
    rows = [
        [s, 0.0, 0.0],
        [s, 0.0, 2.0],  # kappa = 0 with a non-zero phi: phi carries no information
        [0.1, 0.0, 0.0],  # 3 * 0.1 / 3 != 0.1 in floating point
        [s, 1e-300, 1.0],
        [s, 1e-12, -1.0],
        [s, 1e-9, 3.0],
        [s, 1e-6, pi],
        [s, 2.0, pi],
        [s, 2.0, -pi],
        [s, 2.0, pi - 1e-12],
        [s, 2.0, -pi + 1e-12],
        [s, 2.0, np.nextafter(pi, 0)],
        [s, 2.0, np.nextafter(-pi, 0)],
        [s, 2.0, 0.0],
        [s, 2.0, -1e-15],
    ]
    return np.array(rows)


def _random_section_configs(rng, section, n):
    s = rng.uniform(section.length_min, section.length_max, n)
    kmax = 0.9 * (section.length_max - section.length_min) / (section.radius * section.length_max)
    kappa = rng.uniform(0.0, kmax, n)
    kappa[::7] = 0.0
    kappa[3::7] = 10.0 ** rng.uniform(-15, -4, len(kappa[3::7]))
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.stack([s, kappa, phi], axis=-1)


def _assert_same_config(got, want, section):
    """Round-trip agreement to 1e-12 relative: s relative; the curvature vector kappa (cos phi, sin phi)
    absolutely to 1e-12 of its natural scale 1/d; phi itself where it is well conditioned."""
    got, want = np.asarray(got), np.asarray(want)
    np.testing.assert_allclose(got[..., 0], want[..., 0], rtol=1e-12)
    kx = lambda c: c[..., 1] * np.cos(c[..., 2])  # noqa: E731
    ky = lambda c: c[..., 1] * np.sin(c[..., 2])  # noqa: E731
    scale = 1e-12 / section.radius
    np.testing.assert_allclose(kx(got), kx(want), rtol=0, atol=scale)
    np.testing.assert_allclose(ky(got), ky(want), rtol=0, atol=scale)
    np.testing.assert_allclose(got[..., 1], want[..., 1], rtol=1e-12, atol=scale)
    well = want[..., 1] > 1e-3 / section.radius
    assert np.all(np.abs(wrap(got[..., 2] - want[..., 2]))[well] < 1e-11)
    assert np.all(got[..., 2] > -np.pi) and np.all(got[..., 2] <= np.pi)
    zero = want[..., 1] == 0.0
    assert np.all(got[..., 1][zero] == 0.0), "kappa = 0 must come back exactly"
    assert np.all(got[..., 2][zero] == 0.0), "phi must be 0 when kappa = 0"


@pytest.mark.parametrize("name", ALL_MODELS)
def test_round_trip_config_lengths_config(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(14)
    for section in model.sections:
        configs = np.concatenate([_special_configs(section), _random_section_configs(rng, section, 400)])
        L = lengths_from_config(section, configs)
        back = config_from_lengths(section, L)
        _assert_same_config(back, configs, section)
        np.testing.assert_allclose(lengths_from_config(section, back), L, rtol=1e-12)
        # row by row gives the same as the batch
        for c, b in zip(configs[:20], back[:20]):
            np.testing.assert_allclose(
                config_from_lengths(section, lengths_from_config(section, c)), b, rtol=1e-14, atol=1e-15
            )


@pytest.mark.parametrize("name", ALL_MODELS)
def test_round_trip_lengths_config_lengths(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(15)
    for section in model.sections:
        if section.n_cables == 3:  # any 3 lengths in the box are an arc
            L = rng.uniform(section.length_min, section.length_max, (400, 3))
        else:  # N > 3: lengths of arcs (arbitrary ones are projected, see the least-squares test)
            L = lengths_from_config(section, _random_section_configs(rng, section, 400))
        L[0] = section.length_mid
        L[1] = 0.1
        if section.n_cables == 3:
            L[2] = [section.length_min, section.length_min, section.length_max]
        config = config_from_lengths(section, L)
        np.testing.assert_allclose(lengths_from_config(section, config), L, rtol=1e-12)
        assert np.all(config[..., 1] >= 0)
        assert np.all((config[..., 2] > -np.pi) & (config[..., 2] <= np.pi))
        np.testing.assert_array_equal(config[:2, 1:], 0.0)  # equal lengths: kappa = 0 and phi = 0 exactly


@pytest.mark.slow
def test_round_trip_with_hypothesis():
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    models = [planner.load_model(n) for n in ALL_MODELS]

    @hypothesis.settings(max_examples=150, deadline=None, derandomize=True, database=None)
    @hypothesis.given(
        st.integers(0, len(models) - 1),
        st.floats(0.0, 1.0),
        st.floats(0.0, 0.9),
        st.floats(-np.pi, np.pi),
    )
    def check(m, u, v, phi):
        section = models[m].sections[-1]
        s = section.length_min + u * (section.length_max - section.length_min)
        kappa = v * (section.length_max - section.length_min) / (section.radius * section.length_max)
        config = np.array([s, kappa, phi])
        back = config_from_lengths(section, lengths_from_config(section, config))
        _assert_same_config(back, config, section)

    check()


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------


TENDON = planner.load_model("tendon-3s")
INTRINSIC = planner.load_model("octarm")


@pytest.mark.parametrize(
    ("config", "words"),
    [
        ([0.2, np.nan, 0.0], "finite"),
        ([0.2, 1.0, np.inf], "finite"),
        ([-np.inf, 1.0, 0.0], "finite"),
        ([0.2, 1.0], "shape"),
        ([[0.2, 1.0, 0.0, 1.0]], "shape"),
        (0.2, "dimensions"),
        ("abc", "numbers"),
        ([[0.2, 1.0, 0.0], [0.2, 1.0]], "numbers"),
        ([0.2, -1e-9, 0.0], "kappa"),
        ([0.0, 1.0, 0.0], "s must be > 0"),
        ([-0.1, 1.0, 0.0], "s must be > 0"),
    ],
)
def test_bad_configs_raise(config, words):
    for fn in (
        lambda c: section_transform(c),
        lambda c: lengths_from_config(TENDON.sections[0], c),
        lambda c: lengths_from_config(INTRINSIC.sections[0], c),
    ):
        with pytest.raises(InvalidInputError, match="config") as info:
            fn(config)
        assert words in str(info.value)


def test_bad_multi_section_configs_raise():
    good = TENDON.straight_config()
    for fn in (planner.tip_transform, planner.tip_position, planner.section_frames, planner.backbone):
        fn(TENDON, good)
        with pytest.raises(InvalidInputError, match="shape"):
            fn(TENDON, good[:2])
        with pytest.raises(InvalidInputError, match="shape"):
            fn(TENDON, good[:, :2])
        bad = good.copy()
        bad[1, 1] = np.nan
        with pytest.raises(InvalidInputError, match="finite"):
            fn(TENDON, bad)
        bad = good.copy()
        bad[2, 1] = -1.0
        with pytest.raises(InvalidInputError, match="kappa"):
            fn(TENDON, bad)
        bad = good.copy()
        bad[0, 0] = 0.0
        with pytest.raises(InvalidInputError, match="s must be > 0"):
            fn(TENDON, bad)
    for pps, words in [(1, ">= 2"), (0, ">= 2"), (2.5, "integer"), (True, "integer"), ("3", "integer")]:
        with pytest.raises(InvalidInputError, match="points_per_section") as info:
            planner.backbone(TENDON, good, points_per_section=pps)
        assert words in str(info.value)


def test_impossible_configs_raise():
    tendon = TENDON.sections[0]  # n = 10 guides: at most 90 deg of bend between guides
    with pytest.raises(InvalidInputError, match="guides"):
        lengths_from_config(tendon, [0.2, 1.01 * np.pi * 10 / 0.2, 0.0])
    # curvature beyond 1/d toward a cable would need a negative length for it (phi + pi = -90 deg = cable 1)
    section = INTRINSIC.sections[0]
    assert lengths_from_config(section, [0.3, 0.99 / section.radius, np.pi / 2]).min() > 0
    with pytest.raises(InvalidInputError, match="length <= 0"):
        lengths_from_config(section, [0.3, 1.01 / section.radius, np.pi / 2])


PHI_IN_DEGREES = (
    "rad is more than a full turn (angles are in rad, at most 2 pi in magnitude); looks like degrees? "
    "convert with math.radians: 45 deg = 0.785398 rad"
)


def test_a_phi_of_more_than_a_full_turn_is_refused_as_degrees_by_every_api_function():
    robot = planner.load_robot("air-octor")
    section = robot.sections[0]
    bent = [0.3, 1.0, 0.5]
    calls = [
        (lambda: lengths_from_config(section, [0.3, 1.0, 45.0]), "config[2] (phi)"),
        (lambda: planner.tip_transform(robot, [bent, [0.3, 1.0, 45.0]]), "config[1, 2] (phi of section 2)"),
        (
            lambda: planner.Waypoints.from_configs(robot, [[bent, bent], [[0.3, 1.0, 45.0], bent]]),
            "waypoints[1, 0, 2] (phi of section 1)",
        ),
        (lambda: planner.kappa_max_at(section, 45.0), "phi"),
        (lambda: planner.s_range(section, 2.0, [0.5, 45.0]), "phi[1]"),
        (lambda: planner.grasp_mode(section, 45.0), "phi"),
    ]
    for call, where in calls:
        with pytest.raises(InvalidInputError) as info:
            call()
        assert str(info.value) == f"{where}: 45 {PHI_IN_DEGREES}"
    with pytest.raises(InvalidInputError) as info:
        planner.tip_transform(robot, [[0.3, 1.0, -45.0], bent])
    assert str(info.value) == (
        "config[0, 2] (phi of section 1): -45 rad is more than a full turn (angles are in rad, at most 2 pi in "
        "magnitude); looks like degrees? convert with math.radians: -45 deg = -0.785398 rad"
    )


def test_the_phi_rule_allows_a_full_turn_either_way_and_is_the_command_lines():
    from service.cli.common import angle

    robot = planner.load_robot("air-octor")
    section = robot.sections[0]
    # a full turn either way, and a hair more (what arithmetic on angles leaves), is still radians
    for phi in (2 * np.pi, -2 * np.pi, 2 * np.pi + 1e-10, np.pi + np.pi):
        T = planner.tip_transform(robot, [[0.3, 1.0, phi], [0.3, 1.0, -phi]])
        np.testing.assert_allclose(T, planner.tip_transform(robot, [[0.3, 1.0, 0.0], [0.3, 1.0, 0.0]]), atol=1e-9)
        assert planner.kappa_max_at(section, phi) == pytest.approx(planner.kappa_max_at(section, 0.0), rel=1e-9)
    # the API and the command line draw the line at the same place (planner.errors.ANGLE_MAX)
    for phi in (6.2, 2 * np.pi + 1e-10, 2 * np.pi + 1e-8, 7.0, 30.0, -6.3):
        refused_api = refused_cli = False
        try:
            lengths_from_config(section, [0.3, 1.0, phi])
        except InvalidInputError:
            refused_api = True
        try:
            angle(phi, "phi", False)
        except InvalidInputError:
            refused_cli = True
        assert refused_api == refused_cli == (abs(phi) > planner.errors.ANGLE_MAX), phi


def _one_guide_section():
    return planner.Section(
        actuation="tendon",
        radius=0.02,
        cable_angles=(-np.pi / 2, np.pi / 6, 5 * np.pi / 6),
        length_min=0.1,
        length_max=0.3,
        velocity_max=1.0,
        acceleration_max=1.0,
        jerk_max=1.0,
        guides=1,
    )


def test_lengths_no_arc_explains_raise():
    """Through n guides the mean cable length is s sinc(kappa s / 2n) >= (2n/kappa) sin(...) <= 2n/kappa:
    cable differences that need kappa * mean / (2n) > 1 have no arc."""
    section = _one_guide_section()
    s, kappa = 0.2, 0.95 * np.pi / 0.2  # bend of 171 deg through one guide: still an arc
    _assert_same_config(
        config_from_lengths(section, lengths_from_config(section, [s, kappa, 0.3])), [s, kappa, 0.3], section
    )
    for bad in ([0.01, 1.0, 1.0], [0.05, 0.12, 0.12]):
        with pytest.raises(InvalidInputError, match="lengths") as info:
            config_from_lengths(section, bad)
        assert "too large" in str(info.value) and "guides" in str(info.value)
    with pytest.raises(InvalidInputError, match="too large"):
        config_from_lengths(TENDON.sections[0], [0.01, 1.0, 1.0])
