"""planner.workspace: the eq. (13) boundary, uniform sampling, the occupancy envelope and the reachability test.

References are independent of the code under test: the paper's printed eqs. (5), (10), (13) and
numbers (in cm), the rigid-disc construction and the limit checks of ``tests/oracles.py``, dense
sampling of the length box, brute-force distances, and the reach planner (IPOPT) as the truth for
reachability. Everything is seeded.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import BuiltOnFirstUse

import planner
from oracles import backbone_oracle, disc_poses, feasible_mask, sample_configs
from planner.errors import InvalidInputError
from planner.workspace import (
    STATED_RATES,
    TOLERANCE,
    ReachabilityMap,
    Verdict,
    boundary_from_grid,
    occupancy_grid,
    reachability,
    sample_workspace,
    workspace_boundary,
)

SEED = 20061013
CM = 0.01
PAPER = planner.load_model("paper-section").sections[0]
MODELS = planner.available_models()
MULTI = [n for n in MODELS if planner.load_model(n).n_sections > 1]


@pytest.fixture(scope="module")
def maps() -> dict:
    return BuiltOnFirstUse(lambda name: ReachabilityMap.build(planner.load_robot(name)), MODELS)


def _paper_f(phi):
    """The paper's f(phi) of eq. (5): [-sin phi, sin(pi/3 + phi), -cos(pi/6 + phi)]."""
    return np.stack([-np.sin(phi), np.sin(np.pi / 3 + phi), -np.cos(np.pi / 6 + phi)], axis=-1)


def _paper_kappa_at_s(s_cm, phi, lmin=25.0, lmax=35.0, d=1.0):
    """Eq. (13) as printed (1/cm), switching at s_kappa_max of eq. (10)."""
    f = _paper_f(phi)
    fmin, fmax = f.min(axis=-1), f.max(axis=-1)
    s_star = (fmax * lmin - fmin * lmax) / (fmax - fmin)
    return np.where(s_cm >= s_star, (lmax - s_cm) / (s_cm * d * fmax), (lmin - s_cm) / (s_cm * d * fmin))


# ---------------------------------------------------------------------------
# the single-section boundary (eq. 13 -> eq. 15)
# ---------------------------------------------------------------------------


def test_boundary_is_the_printed_eq_13_and_reaches_the_printed_numbers():
    b = workspace_boundary(PAPER, 61, 41, phi_range=(0.0, 2 * math.pi))
    expected = _paper_kappa_at_s(b.s[None, :] / CM, b.phi[:, None]) / CM
    np.testing.assert_allclose(b.kappa, expected, rtol=1e-12, atol=1e-9)
    # kappa_max = 0.235 /cm at phi = 30 deg, s = 28.3 cm; 0.2105 /cm at 90 deg, s = 31.7 cm (eqs. 3, 4, 10).
    for phi_deg, s_cm, kappa_cm in ((30.0, 28.3333, 0.2353), (90.0, 31.6667, 0.2105)):
        kappa, _ = boundary_from_grid(PAPER, s_cm * CM, math.radians(phi_deg))
        assert abs(kappa * CM - kappa_cm) < 1e-4
    assert b.kappa.shape == (61, 41) and b.points.shape == (61, 41, 3) and not b.points.flags.writeable
    np.testing.assert_allclose(b.kappa[:, [0, -1]], 0.0, atol=1e-9)  # straight at l_min and l_max


def test_boundary_points_are_the_tips_of_the_disc_construction():
    b = workspace_boundary(PAPER, 13, 9, phi_range=(math.radians(30), math.radians(150)))
    for i, phi in enumerate(b.phi):
        for j, s in enumerate(b.s):
            _, p = disc_poses(float(s), float(b.kappa[i, j]), float(phi), 8)
            np.testing.assert_allclose(b.points[i, j], p[-1], atol=1e-12)
    np.testing.assert_allclose(b.theta, b.kappa * b.s, rtol=0)
    np.testing.assert_array_equal(np.stack([b.x, b.y, b.z], -1), b.points)


def test_boundary_configurations_are_feasible_and_tight_by_the_printed_eq_5():
    b = workspace_boundary(PAPER, 37, 21, phi_range=(0.0, 2 * math.pi))
    inner = b.kappa[:, 1:-1] > 0
    s, kappa, phi = b.s[None, 1:-1] / CM, b.kappa[:, 1:-1] * CM, b.phi[:, None]
    f = _paper_f(np.broadcast_to(phi, kappa.shape))
    lengths = s[..., None] * (1 + kappa[..., None] * 1.0 * f)  # eq. (5), cm
    assert np.all(lengths[inner] >= 25.0 - 1e-9) and np.all(lengths[inner] <= 35.0 + 1e-9)
    at_limit = np.min(np.minimum(np.abs(lengths - 25.0), np.abs(lengths - 35.0)), axis=-1)
    assert np.all(at_limit[inner] < 1e-9)  # one actuator at a limit: no more bend at this (s, phi)
    more = s[..., None] * (1 + 1.001 * kappa[..., None] * f)  # 1e-3 more curvature breaks a limit
    assert np.all(np.any((more < 25.0) | (more > 35.0), axis=-1)[inner])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-section", "air-octor", "tendon-4c"])
def test_dense_sampling_of_the_length_box_never_exceeds_the_boundary_and_reaches_it(name):
    section = planner.load_model(name).sections[0]
    rng = np.random.default_rng(SEED)
    N, lo, hi = section.n_cables, section.length_min, section.length_max
    count = 300_000 if not section.is_tendon else 120_000  # tendon: eq. (13) is a bisection
    lengths = rng.uniform(lo, hi, (count, N))
    faces = rng.uniform(lo, hi, (count, N))
    which = rng.integers(0, N, len(faces))
    faces[np.arange(len(faces)), which] = np.where(rng.random(len(faces)) < 0.5, lo, hi)
    if N > 3:  # only lengths an arc produces: l = m + a cos psi + b sin psi, kept inside the box
        u = rng.random((3, 2 * count))
        m, a, b = lo + (hi - lo) * u[0], (hi - lo) * (2 * u[1] - 1), (hi - lo) * (2 * u[2] - 1)
        arcs = m[:, None] + a[:, None] * section.cos_psi + b[:, None] * section.sin_psi
        lengths = arcs[np.all((arcs >= lo) & (arcs <= hi), axis=1)]
        # the box surface: along the ray from the centre (straight, an arc) through each sample (arcs stay arcs)
        mid = 0.5 * (lo + hi)
        dev = lengths - mid
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dev > 0, (hi - mid) / dev, np.where(dev < 0, (lo - mid) / dev, np.inf)).min(axis=1)
        faces = mid + t[:, None] * dev
    for sample, on_faces in ((lengths, False), (faces, True)):
        config = planner.config_from_lengths(section, sample)
        s, k, phi = config[:, 0], config[:, 1], config[:, 2]
        bound, _ = boundary_from_grid(section, s, phi)
        assert np.all(np.isfinite(bound))
        assert np.all(k <= bound * (1 + 1e-9) + 1e-9), "a box sample bends more than eq. (13)"
        if on_faces:
            span = hi - lo
            inner = (s > lo + 0.02 * span) & (s < hi - 0.02 * span) & (bound > 0)
            ratio = k[inner] / bound[inner]
            key = np.floor((s[inner] - lo) / span * 10) * 100 + np.floor((phi[inner] + np.pi) / (2 * np.pi) * 36)
            best = {}
            for kk, r in zip(key.tolist(), ratio.tolist()):
                best[kk] = max(best.get(kk, 0.0), r)
            assert len(best) >= 250
            assert min(best.values()) > 1 - 1e-3, "eq. (13) is not reached in some (s, phi) bin"


def test_boundary_refuses_bad_input():
    with pytest.raises(InvalidInputError, match="n_phi"):
        workspace_boundary(PAPER, 1)
    with pytest.raises(InvalidInputError, match="phi_range"):
        workspace_boundary(PAPER, phi_range=(1.0, 0.5))
    with pytest.raises(InvalidInputError, match="phi_range"):
        workspace_boundary(PAPER, phi_range=(0.0, 30.0))  # degrees typed as rad
    with pytest.raises(InvalidInputError, match="Section"):
        workspace_boundary(planner.load_model("paper-section"))


# ---------------------------------------------------------------------------
# uniform sampling
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", MODELS)
def test_every_sampled_point_is_the_tip_of_a_feasible_configuration(name):
    model = planner.load_model(name)
    sample = sample_workspace(planner.Robot(model), 3000, np.random.default_rng(SEED))
    assert sample.points.shape == (3000, 3) and sample.configs.shape == (3000, model.n_sections, 3)
    assert np.all(feasible_mask(model, sample.configs))
    for i in range(0, 3000, 60):  # the rigid-disc construction of the whole chain
        tip = backbone_oracle(model, sample.configs[i], points_per_section=2)[0][-1]
        np.testing.assert_allclose(sample.points[i], tip, atol=1e-12)
    assert 0.5 < sample.acceptance <= 1.0


def test_sampling_is_uniform_in_the_length_box():
    from scipy import stats  # (here, not at the top: only this test needs it, and it takes about 1 s to import)

    robot = planner.load_robot("octarm")  # intrinsic, no coupling: every draw is kept
    sample = sample_workspace(robot, 20000, np.random.default_rng(SEED))
    lengths = planner.section_lengths_from_configs(robot, sample.configs)
    assert sample.acceptance == 1.0
    for j, sec in enumerate(robot.sections):
        for i in range(3):
            u = (lengths[:, j, i] - sec.length_min) / (sec.length_max - sec.length_min)
            assert stats.kstest(u, "uniform").pvalue > 1e-3
    # four cables: uniform on the arc lengths in the box (l1 + l3 = l2 + l4), against a slab-rejection sampler
    robot = planner.load_robot("tendon-4c")
    ours = planner.section_lengths_from_configs(robot, sample_workspace(robot, 8000, np.random.default_rng(1)).configs)
    rng = np.random.default_rng(2)
    sec = robot.sections[0]
    box = rng.uniform(sec.length_min, sec.length_max, (2_000_000, 4))
    box = box[np.abs(box[:, 0] + box[:, 2] - box[:, 1] - box[:, 3]) < 4e-4]  # a thin slab about the arcs' plane
    assert len(box) > 3000
    for column in range(4):
        assert stats.ks_2samp(ours[:, 0, column], box[:, column]).pvalue > 1e-3


def test_sampling_is_reproducible_read_only_and_refuses_bad_input(capsys):
    robot = planner.load_robot("air-octor")
    a = sample_workspace(robot, 500, np.random.default_rng(3))
    b = sample_workspace(robot, 500, np.random.default_rng(3))
    np.testing.assert_array_equal(a.points, b.points)
    assert not a.points.flags.writeable and not a.configs.flags.writeable and len(a) == 500
    empty = sample_workspace(robot, 0, np.random.default_rng(3))
    assert empty.points.shape == (0, 3) and empty.configs.shape == (0, 2, 3)
    sample_workspace(robot, 2000, np.random.default_rng(3), progress=True)
    assert "air-octor workspace" in capsys.readouterr().err
    with pytest.raises(InvalidInputError, match="n"):
        sample_workspace(robot, -1, np.random.default_rng(3))
    with pytest.raises(InvalidInputError, match="Generator"):
        sample_workspace(robot, 10, 42)
    with pytest.raises(InvalidInputError, match="robot"):
        sample_workspace("air-octor", 10, np.random.default_rng(3))


# ---------------------------------------------------------------------------
# the occupancy envelope
# ---------------------------------------------------------------------------


def test_occupancy_grid_counts_every_point_once():
    robot = planner.load_robot("tendon-3s")
    points = sample_workspace(robot, 20000, np.random.default_rng(SEED)).points
    grid = occupancy_grid(points, 0.02)
    assert grid.counts.sum() == len(points) and np.all(grid.contains(points))
    index = grid.index_of(points[:100])
    centres = np.stack([grid.centers(a)[index[:, a]] for a in range(3)], axis=1)
    assert np.all(np.abs(centres - points[:100]) <= 0.01 + 1e-12)
    assert grid.slice(1, 0.0).shape == (grid.shape[0], grid.shape[2])
    assert grid.projection(2).sum() == len(points)
    assert 0 < grid.volume < (2 * robot.reach) ** 3
    assert not grid.contains([[10.0, 0.0, 0.0]])[0]
    clipped = occupancy_grid(points, 0.05, bounds=([-1, -1, 0.0], [1, 1, 1]))
    assert clipped.counts.sum() == np.sum(points[:, 2] >= 0.0)
    with pytest.raises(InvalidInputError, match="voxel"):
        occupancy_grid(points, 1e-5)
    with pytest.raises(InvalidInputError, match="voxel"):
        occupancy_grid(points, -0.1)
    with pytest.raises(InvalidInputError, match="outside the grid"):
        grid.slice(0, 5.0)


# ---------------------------------------------------------------------------
# reachability: a "no" is a proof
# ---------------------------------------------------------------------------


def _extreme_configs(model, rng, count):
    """Shapes at the workspace's extremes: every section at a corner of its length box; and the first section
    on a face of its box with the others straight at length_max (their tips lie exactly at the distance the
    certified bound allows from the first section's end)."""
    out = []
    for k in range(count):
        lengths = np.stack(
            [np.where(rng.random(model.n_cables) < 0.5, s.length_min, s.length_max) for s in model.sections]
        )
        if k % 2:
            first = model.sections[0]
            lengths[0] = rng.uniform(first.length_min, first.length_max, model.n_cables)
            lengths[0, rng.integers(model.n_cables)] = first.length_min if rng.random() < 0.5 else first.length_max
            lengths[1:] = np.array([s.length_max for s in model.sections[1:]])[:, None]
        if model.n_cables > 3:  # an arc: l4 follows from l1 + l3 = l2 + l4
            lengths[:, 3] = lengths[:, 0] + lengths[:, 2] - lengths[:, 1]
        out.append(np.stack([planner.config_from_lengths(s, lengths[j]) for j, s in enumerate(model.sections)]))
    configs = np.array(out)
    return configs[feasible_mask(model, configs)]


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_no_reachable_point_is_ever_called_outside(name, maps):
    model = planner.load_model(name)
    rng = np.random.default_rng(SEED)
    configs = np.concatenate([sample_configs(model, rng, 150), _extreme_configs(model, rng, 200)])
    tips = np.array([backbone_oracle(model, c, points_per_section=2)[0][-1] for c in configs])
    rmap = maps[name]
    # the tips themselves, and points within the goal tolerance of them (a reach solve would succeed there)
    near = tips + 0.9 * TOLERANCE * _unit(rng, len(tips))
    for p in np.concatenate([tips, near]):
        answer = rmap.check(p)
        assert answer.verdict != Verdict.OUTSIDE, f"reachable point {p} called outside"
        assert answer.lower_bound <= TOLERANCE
    if model.n_sections == 1:  # the surface of a single section's workspace itself
        b = workspace_boundary(model.sections[0], 25, 15)
        for p in b.points.reshape(-1, 3):
            assert rmap.check(p).lower_bound <= 1e-12


def _unit(rng, count):
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.slow
@pytest.mark.parametrize("name", MULTI)
def test_the_lower_bound_is_below_brute_force_distances_and_above_the_reach_sphere(name, maps):
    robot = planner.load_robot(name)
    tips = sample_workspace(robot, 50_000, np.random.default_rng(5)).points
    rng = np.random.default_rng(6)
    points = _unit(rng, 150) * 1.5 * robot.reach * rng.random(150)[:, None] ** (1 / 3)
    for p in points:
        answer = maps[name].check(p)
        sampled = float(np.sqrt(np.min(np.sum((tips - p) ** 2, axis=1))))
        assert answer.lower_bound <= sampled + 1e-12  # the true distance lies in between
        assert answer.lower_bound >= np.linalg.norm(p) - robot.reach - 1e-12
        assert answer.lower_bound <= answer.upper_bound
        np.testing.assert_allclose(planner.tip_position(robot, answer.nearest_config), answer.nearest_tip, atol=1e-12)
        assert abs(np.linalg.norm(answer.nearest_tip - p) - answer.upper_bound) < 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("name", ["air-octor", "tendon-3s"])
def test_reachability_agrees_with_the_reach_planner_at_the_stated_rates(name, maps):
    robot = planner.load_robot(name)
    # every seed, no mount plane (the workspace is the kinematic one): the truth
    reach = planner.ReachPlanner(robot, reachability=False, environment=planner.Environment.none())
    rng = np.random.default_rng(SEED)
    points = _unit(rng, 100) * 1.2 * robot.reach * rng.random(100)[:, None] ** (1 / 3)
    outside = maybe = covered = unreachable = maybe_wrong = 0
    for p in points:
        answer = maps[name].check(p)
        truth = reach.solve(planner.TipGoal(p))
        solved = truth.status == planner.ReachStatus.SOLVED
        if answer.outside:
            outside += 1
            assert not solved, f"{p} called outside, but the reach planner reaches it"
            assert truth.position_error >= answer.lower_bound - 1e-9  # no feasible tip is closer
        if answer.verdict == Verdict.PROBABLY_INSIDE:
            maybe += 1
            maybe_wrong += not solved
        unreachable += not solved
        covered += answer.outside and not solved
    sd = math.sqrt(0.25 / max(unreachable, 1))
    assert covered / unreachable >= STATED_RATES["coverage"] - 3 * sd
    assert maybe_wrong / max(maybe, 1) <= STATED_RATES["probably_inside_error"] + 3 * math.sqrt(0.25 / max(maybe, 1))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["octarm", "tendon-4c"])
def test_the_reach_planner_answers_proved_goals_after_one_solve_and_reaches_every_reachable_one(name):
    robot = planner.load_robot(name)
    none = planner.Environment.none()  # the workspace is the kinematic one
    fast = planner.ReachPlanner(robot, environment=none)
    full = planner.ReachPlanner(robot, reachability=False, environment=none)
    rng = np.random.default_rng(SEED + 1)
    # reachable: tips of seeded random and extreme feasible shapes (independent sampler)
    model = planner.load_model(name)
    configs = np.concatenate([sample_configs(model, rng, 15), _extreme_configs(model, rng, 10)])
    for config in configs:
        tip = backbone_oracle(model, config, points_per_section=2)[0][-1]
        result = fast.solve(planner.TipGoal(tip))
        assert result.status == planner.ReachStatus.SOLVED, (tip, result.message)
    # beyond the reach: proved after one solve (two when the fast path does not converge and IPOPT decides),
    # and the closest shape is as close as every seed finds
    points = _unit(rng, 12) * robot.reach * rng.uniform(1.05, 1.4, 12)[:, None]
    for p in points:
        quick, slow = fast.solve(planner.TipGoal(p)), full.solve(planner.TipGoal(p))
        assert quick.status == slow.status == planner.ReachStatus.UNREACHABLE
        assert quick.attempts in (1, 2) and "proved" in quick.message
        assert not planner.config_violations(robot, quick.config)
        assert quick.position_error <= slow.position_error + 0.02 * robot.reach
        assert quick.position_error >= np.linalg.norm(p) - robot.reach - 1e-9  # the reach sphere (closed form)


def test_inside_witness_convenience_function_and_bad_input(maps):
    rmap = maps["tendon-3s"]
    tip = rmap.sample.points[17]
    answer = rmap.check(tip)
    assert answer.verdict == Verdict.INSIDE and answer.upper_bound == 0.0
    np.testing.assert_array_equal(answer.nearest_config, rmap.sample.configs[17])
    assert not answer.nearest_config.flags.writeable
    same = reachability(rmap, [0.1, 0.2, 0.3])
    fresh = reachability(planner.load_robot("tendon-3s"), [0.1, 0.2, 0.3])
    assert same.verdict == fresh.verdict and same.lower_bound == fresh.lower_bound
    far = rmap.check([0.0, 0.0, -2.0])
    assert far.outside and far.lower_bound > 1.0 and str(far.verdict) == "outside"
    with pytest.raises(InvalidInputError, match="point"):
        rmap.check([0.1, 0.2])
    with pytest.raises(InvalidInputError, match="tolerance"):
        rmap.check([0.1, 0.2, 0.3], tolerance=0.0)
    with pytest.raises(InvalidInputError, match="metres"):
        rmap.check([0.0, 0.0, 800.0])
    with pytest.raises(InvalidInputError, match="robot"):
        reachability("tendon-3s", [0.1, 0.2, 0.3])
