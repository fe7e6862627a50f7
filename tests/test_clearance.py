"""The closed-form clearances against dense brute force of the real tube (independent of the formulas).

The mount: the trunk's surface itself, points ``p + r (cos a e1 + sin a e2)`` around the tangent at thousands
of backbone points per piece (the backbone by chained homogeneous transforms, :func:`arc_backbone`) and
dozens of angles, the least height. Spheres: the least distance of dense backbone samples. The closed form
must be at least the brute-force minimum less that brute force's own discretisation bound, and within that
bound of it; never NaN. Seeded random shapes on every shipped model, kappa = 0 exactly and at its maximum,
phi at +-pi, tilted and offset planes, shapes crossing the plane, the base-on-mount exemption.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import planner
from oracles import rot_y, rot_z
from planner import Capsule, Environment, Plane, Sphere
from planner.clearance import clear_shapes, clearances, least_clearances, single

SEED = 20261224
ALONG = 3000  # backbone points per piece
AROUND = 48  # surface points around each


def _rot_y_many(angles):
    """:func:`oracles.rot_y` of every angle, (n, 3, 3)."""
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((len(angles), 3, 3))
    out[:, 0, 0], out[:, 0, 2], out[:, 1, 1], out[:, 2, 0], out[:, 2, 2] = c, s, 1.0, -s, c
    return out


def arc_backbone(robot, config, along=ALONG):
    """Dense backbone (points, tangents, radius, arc from the base) by chained transforms: arc ``u`` of a section
    is ``Rz(phi) Ry(-kappa u) Rz(-phi)`` with the position of a circle of radius 1/kappa (a line at kappa 0)."""
    rot, pos, arc = np.eye(3), np.zeros(3), 0.0
    points, tangents, radii, arcs = [], [], [], []
    for (s, kappa, phi), section in zip(config, robot.sections):
        u = np.linspace(0.0, s, along)
        if kappa == 0.0:
            local = np.stack([np.zeros(along), np.zeros(along), u], axis=1)
        else:
            bend = -(1 - np.cos(kappa * u)) / kappa
            local = np.stack([bend * math.cos(phi), bend * math.sin(phi), np.sin(kappa * u) / kappa], axis=1)
        turn = rot_z(phi) @ _rot_y_many(-kappa * u) @ rot_z(-phi)  # (along, 3, 3)
        points.append(pos + local @ rot.T)
        tangents.append(turn[:, :, 2] @ rot.T)
        radii.append(np.full(along, section.outer_radius))
        arcs.append(arc + u)
        end = rot_z(phi) @ rot_y(-kappa * s) @ rot_z(-phi)
        pos, rot = points[-1][-1], rot @ end
        arc += s
        if section.connector:
            u = np.linspace(0.0, section.connector, max(2, along // 10))
            points.append(pos + u[:, None] * rot[:, 2])
            tangents.append(np.broadcast_to(rot[:, 2], (len(u), 3)))
            radii.append(np.full(len(u), section.outer_radius))
            arcs.append(arc + u)
        pos, arc = pos + section.connector * rot[:, 2], arc + section.connector
    return np.concatenate(points), np.concatenate(tangents), np.concatenate(radii), np.concatenate(arcs)


def brute_mount(robot, config, plane, exempt):
    """Least height of the tube's surface over the plane (dense), and the discretisation bound of that."""
    points, tangents, radii, arcs = arc_backbone(robot, config)
    e1 = np.cross(tangents, [0.3, 0.5, 0.7])
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(tangents, e1)
    angles = np.linspace(0.0, 2 * math.pi, AROUND, endpoint=False)
    n = np.asarray(plane.normal)
    h = (points - plane.point) @ n
    ring = (e1 @ n)[:, None] * np.cos(angles) + (e2 @ n)[:, None] * np.sin(angles)
    lowest = (h[:, None] + radii[:, None] * ring).min(axis=1)
    keep = arcs >= exempt
    step = max(s for s, _, _ in config) / (ALONG - 1)
    kappa = max(k for _, k, _ in config)
    # between backbone samples the height moves at most step (1 + kappa r); around, r (1 - cos(pi / AROUND))
    bound = step * (1.0 + kappa * radii.max()) + radii.max() * (1 - math.cos(math.pi / AROUND)) + 1e-12
    first = np.flatnonzero(keep)[0]  # the exemption ends within a step of a sample
    return float(lowest[first:].min()), bound


def shapes(robot, rng, count):
    out = []
    for _ in range(count):
        config = np.zeros((robot.n_sections, 3))
        for j, section in enumerate(robot.sections):
            config[j] = [
                rng.uniform(section.length_min, section.length_max),
                rng.choice([0.0, robot.kappa_max[j], rng.uniform(0.0, robot.kappa_max[j])], p=[0.2, 0.2, 0.6]),
                rng.choice([math.pi, -math.pi, rng.uniform(-math.pi, math.pi)], p=[0.15, 0.15, 0.7]),
            ]
        out.append(config)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", planner.available_models())
def test_the_mount_in_closed_form_matches_the_dense_tube(name):
    robot = planner.load_robot(name)
    rng = np.random.default_rng(SEED + len(name))
    planes = [planner.environment.BASE_PLANE]
    for _ in range(3):  # tilted and offset, below the base (the trunk may cross them)
        normal = rng.normal(size=3) * [0.5, 0.5, 1.0]
        normal[2] = abs(normal[2]) + 0.2
        normal /= np.linalg.norm(normal)
        planes.append(Plane(normal * -rng.uniform(0.0, 0.3 * robot.reach), normal))
    configs = shapes(robot, rng, 6)
    configs[0][:, 1] = 0.0  # straight
    configs[1][:, 1] = robot.kappa_max  # every section at its largest curvature
    for plane in planes:
        environment = Environment((), plane)
        exempt = robot.sections[0].outer_radius if plane is planes[0] else 0.0
        batch = clearances(robot, environment, np.stack(configs))["mount"]
        for k, config in enumerate(configs):
            mine = float(clearances(robot, environment, config)["mount"])
            assert not math.isnan(mine)
            assert mine == pytest.approx(float(batch[k]), abs=1e-12)
            brute, bound = brute_mount(robot, config, plane, exempt)
            assert brute - bound <= mine <= brute + 1e-12, (name, plane, config, mine, brute, bound)


@pytest.mark.slow
def test_shapes_crossing_the_mount_are_negative_and_the_exemption_is_the_first_trunk_radius():
    robot = planner.load_robot("octarm")
    r = robot.sections[0].outer_radius
    # bent flat at the largest curvature toward the ground: the trunk crosses the base plane
    down = np.array(robot.straight_config)
    down[:, 1] = robot.kappa_max
    value = float(clearances(robot, Environment(), down)["mount"])
    brute, bound = brute_mount(robot, down, planner.environment.BASE_PLANE, r)
    assert value < 0 and brute - bound <= value <= brute + 1e-12
    # straight up: the lowest point checked is at arc r, exactly r above the plane (the disc is horizontal)
    up = np.array(robot.straight_config)
    assert float(clearances(robot, Environment(), up)["mount"]) == pytest.approx(r, abs=1e-15)
    # the same plane not through the base (1 mm below): nothing is exempt, the base's disc is 1 mm above
    lower = Environment((), Plane((0.0, 0.0, -1e-3), (0.0, 0.0, 1.0)))
    assert float(clearances(robot, lower, up)["mount"]) == pytest.approx(1e-3, abs=1e-15)


@pytest.mark.slow
@pytest.mark.parametrize("name", planner.available_models())
def test_spheres_in_closed_form_match_dense_backbone_distances(name):
    robot = planner.load_robot(name)
    rng = np.random.default_rng(SEED + 7 * len(name))
    configs = shapes(robot, rng, 8)
    configs[0][:, 1] = 0.0
    for config in configs:
        points, _, radii, _ = arc_backbone(robot, config, 2000)
        step = max(s for s, _, _ in config) / 1999
        for _ in range(3):
            center = points[rng.integers(len(points))] + rng.normal(size=3) * 0.05
            sphere = Sphere(center, rng.uniform(0.005, 0.05))
            environment = Environment((sphere,), None, 0.0)
            mine = float(clearances(robot, environment, config)["sphere #0"])
            assert not math.isnan(mine)
            brute = float(np.min(np.linalg.norm(points - center, axis=1) - radii)) - sphere.radius
            assert brute - step / 2 - 1e-12 <= mine <= brute + 1e-12, (name, mine, brute)
            # the batch path agrees
            batch = clearances(robot, environment, np.stack([config, config]))["sphere #0"]
            np.testing.assert_allclose(batch, mine, atol=1e-12)


@pytest.mark.slow
def test_capsules_and_boxes_stay_below_the_dense_truth_and_the_batch_functions_agree():
    rng = np.random.default_rng(SEED + 99)
    for name in planner.available_models():
        robot = planner.load_robot(name)
        configs = np.stack(shapes(robot, rng, 40))
        obstacles = []
        for k in range(4):
            points, _, _, _ = arc_backbone(robot, configs[k], 50)
            c = points[rng.integers(len(points))] + rng.normal(size=3) * 0.04
            axis = rng.normal(size=3) * 0.05
            obstacles.append(Capsule(c - axis, c + axis, rng.uniform(0.005, 0.03)))
            obstacles.append(planner.Box(c + rng.normal(size=3) * 0.02, rng.uniform(0.005, 0.03, 3)))
        environment = Environment(tuple(obstacles))
        values = clearances(robot, environment, configs)
        total = np.min(np.stack(list(values.values())), axis=0)
        for k in range(8):
            points, _, radii, _ = arc_backbone(robot, configs[k], 1500)
            for i, obstacle in enumerate(obstacles):
                truth = float(np.min(obstacle.distance(points) - radii)) - environment.margin_of(obstacle)
                assert float(values[environment.label(i)][k]) <= truth + 1e-12
        least = least_clearances(robot, environment, configs)
        assert np.all(least <= total + 1e-12) and np.array_equal(least >= 0, total >= 0)
        np.testing.assert_array_equal(clear_shapes(robot, environment, configs, chunk=7), least >= 0)


@pytest.mark.slow
def test_the_mount_stays_exact_where_kappa_r_reaches_1():
    # beyond any shipped model's kappa_max (the check takes any kappa >= 0): minima at half turns exist then
    robot = planner.load_robot("air-octor")
    rng = np.random.default_rng(SEED + 5)
    plane = Plane((0.0, 0.0, -0.05), (0.0, 0.0, 1.0))
    for config in shapes(robot, rng, 4):
        config[:, 1] = [rng.uniform(1.0, 1.6) / s.outer_radius for s in robot.sections]
        mine = float(clearances(robot, Environment((), plane), config)["mount"])
        brute, bound = brute_mount(robot, config, plane, 0.0)
        assert brute - bound <= mine <= brute + 1e-12, (config, mine, brute, bound)


def test_a_half_turn_minimum_where_kappa_r_exceeds_1_is_found():
    # a short arc bending away from a plane whose normal lies almost in its bending plane: psi runs through pi,
    # where f = const - (r - 1 / kappa) cos(psi - pi) has its least value when kappa r > 1
    robot = planner.load_robot("paper-section")
    r = robot.sections[0].outer_radius
    normal = np.array([1.0, 0.0, 0.3]) / math.hypot(1.0, 0.3)
    plane = Plane(-0.05 * normal, normal)
    config = np.array([[0.004, 1.5 / r, 0.0]])
    mine = float(clearances(robot, Environment((), plane), config)["mount"])
    brute, bound = brute_mount(robot, config, plane, 0.0)
    assert brute - bound <= mine <= brute + 1e-12
    points, tangents, radii, _ = arc_backbone(robot, config)
    across = np.sqrt(1.0 - (tangents[[0, -1]] @ normal) ** 2)
    ends = float(np.min((points[[0, -1]] - plane.point) @ normal - radii[[0, -1]] * across))
    assert mine < ends - 5e-5  # the least is inside, not at an end
    batch = clearances(robot, Environment((), plane), np.stack([config] * 9))["mount"]  # the numpy path
    np.testing.assert_allclose(batch, mine, atol=1e-12)


@pytest.mark.parametrize("name", planner.available_models())
def test_the_tip_of_the_pieces_is_the_end_of_the_backbone_built_by_rotations(name):
    """The plain-math tip the reach planner checks its answers with, against the backbone chained from
    rotation matrices (straight, fully bent, nearly straight and random sections, every phi branch)."""
    robot = planner.load_robot(name)
    rng = np.random.default_rng(SEED + 7 * len(name))
    configs = shapes(robot, rng, 300)
    nearly = configs[0].copy()
    nearly[:, 1] = 1e-9  # (the series branch of sinc)
    configs.append(nearly)
    for config in configs:
        points, tangents, _, _ = arc_backbone(robot, config, along=2)
        point, tangent = single.tip_from_pieces(single.pieces_from_rows(robot, config.tolist()))
        assert all(map(math.isfinite, point + tangent))
        # (1 nm: the oracle's (1 - cos(kappa u)) / kappa cancels at kappa = 1e-9)
        np.testing.assert_allclose(point, points[-1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(tangent, tangents[-1], rtol=0, atol=1e-9)
        T = planner.tip_transform(robot, config)
        np.testing.assert_allclose(point, T[:3, 3], rtol=0, atol=1e-12)
