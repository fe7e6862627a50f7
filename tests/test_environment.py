"""The robot's surroundings: obstacles and the mount plane in every reach, trajectory and grasp.

Every returned shape and trajectory sample is judged by an independent computation
(``oracles.environment_clearance_oracle``: the rigid-disc backbone, brute-force distances to the segment of a
capsule, clamped box distances, finite-difference tangents for the mount), never by the planner's own check.
Environments are seeded random.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

import planner
from oracles import environment_clearance_oracle, feasible_mask, random_environment, sample_configs
from oracles import section_lengths as section_lengths_of
from planner import Box, Capsule, Environment, Plane, ReachStatus, Sphere, TipGoal
from planner.clearance import check_base_clear, clearances, environment_clearance, environment_violations
from planner.environment import BASE_PLANE, MAX_OBSTACLES
from planner.errors import InvalidInputError

SEED = 20061206
#: The product's check subtracts a bound on the dip between its samples: its clearance >= 0 is a proof.
ORACLE_SLACK = 1e-9


# ---------------------------------------------------------------------------
# the description
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_shape_distances_match_brute_force():
    rng = np.random.default_rng(SEED)
    points = rng.uniform(-0.5, 0.5, (400, 3))
    sphere = Sphere((0.1, -0.05, 0.2), 0.15)
    np.testing.assert_allclose(
        sphere.distance(points), np.linalg.norm(points - sphere.center, axis=1) - 0.15, atol=1e-12
    )
    capsule = Capsule((-0.2, 0.1, 0.0), (0.25, -0.1, 0.3), 0.07)
    t = np.linspace(0, 1, 20001)[:, None]
    seg = np.array(capsule.a) + t * (np.array(capsule.b) - np.array(capsule.a))
    brute = np.array([np.min(np.linalg.norm(seg - p, axis=1)) for p in points]) - 0.07
    np.testing.assert_allclose(capsule.distance(points), brute, atol=2e-5)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    box = Box((0.05, 0.0, 0.1), (0.2, 0.1, 0.05), rotation=q)
    # brute force: the surface sampled densely; the sign from the inside test in the box frame
    u = np.linspace(-1, 1, 81)
    faces = []
    for axis in range(3):
        a, b = np.meshgrid(u, u)
        for sign in (-1.0, 1.0):
            face = np.zeros((a.size, 3))
            others = [k for k in range(3) if k != axis]
            face[:, axis] = sign
            face[:, others[0]], face[:, others[1]] = a.ravel(), b.ravel()
            faces.append(face * np.array(box.half_extents))
    surface = np.concatenate(faces) @ q.T + np.array(box.center)
    unsigned = np.array([np.min(np.linalg.norm(surface - p, axis=1)) for p in points])
    inside = np.all(np.abs((points - box.center) @ q) < box.half_extents, axis=1)
    np.testing.assert_allclose(box.distance(points), np.where(inside, -unsigned, unsigned), atol=3e-3)
    assert np.all((box.distance(points) < 0) == inside)
    plane = Plane((0, 0, 0.1), (0, 0, 2))
    np.testing.assert_allclose(plane.height(points), points[:, 2] - 0.1)


def test_environment_files_messages_and_refusals(tmp_path):
    env = Environment(
        [Sphere((0.2, 0, 0.4), 0.05, name="ball"), Capsule((0, 0.2, 0.1), (0, 0.2, 0.6), 0.02, margin=0.0)],
        mount=Plane((0, 0, -0.01), (0, 0, 1)),
        margin=0.015,
    )
    again = Environment.from_dict(json.loads(json.dumps(env.to_dict())))
    assert again == env
    assert env.label(0) == "sphere 'ball'" and env.label(1) == "capsule #1"
    assert env.margin_of(env.obstacles[1]) == 0.0 and env.margin_of(env.obstacles[0]) == 0.015
    (tmp_path / "env.json").write_text(json.dumps(env.to_dict()))
    assert planner.load_environment(tmp_path / "env.json") == env
    (tmp_path / "env.toml").write_text(
        'margin = 0.02\n[[obstacles]]\ntype = "box"\ncenter = [0.3, 0.0, 0.3]\nhalf_extents = [0.05, 0.05, 0.2]\n'
    )
    loaded = planner.load_environment(tmp_path / "env.toml")
    assert loaded.mount == BASE_PLANE and isinstance(loaded.obstacles[0], Box) and loaded.margin == 0.02
    assert Environment.from_dict({"mount": None}).mount is None
    assert Environment.from_dict({"mount": False}).mount is None
    bad = [
        ({"obstacles": [{"type": "cone"}]}, "type"),
        ({"obstacles": [{"type": "sphere", "center": [0, 0, 1]}]}, "radius"),
        ({"obstacles": [{"type": "sphere", "center": [0, 0, 1], "radius": -1}]}, "radius"),
        ({"obstacles": [{"type": "sphere", "center": [0, 0, 1], "radius": 0.1, "colour": 3}]}, "colour"),
        ({"obstacles": [{"type": "sphere", "center": [0, "x", 1], "radius": 0.1}]}, "center"),
        ({"obstacles": [{"type": "box", "center": [0, 0, 1], "half_extents": [1, 1, 0]}]}, "half_extents"),
        (
            {"obstacles": [{"type": "box", "center": [0, 0, 1], "half_extents": [1, 1, 1], "rotation": [[2, 0, 0]]}]},
            "rotation",
        ),
        ({"mount": {"point": [0, 0, 0.1], "normal": [0, 0, 1]}}, "below the mount"),
        ({"mount": {"point": [0, 0, 0], "normal": [0, 0, 0]}}, "normal"),
        ({"margin": -0.1}, "margin"),
        ({"obstacle": []}, "unknown key"),
        ({"obstacles": [{"type": "sphere", "center": [0, 0, 1], "radius": 0.1}] * (MAX_OBSTACLES + 1)}, "at most"),
        ([], "table"),
    ]
    for data, match in bad:
        with pytest.raises(InvalidInputError, match=match):
            Environment.from_dict(data)
    robot = planner.load_robot("air-octor")
    with pytest.raises(InvalidInputError, match="covers the robot's base"):
        check_base_clear(robot, Environment([Sphere((0, 0.05, 0), 0.02)]))
    with pytest.raises(InvalidInputError, match="covers the robot's base"):
        planner.ReachPlanner(robot, environment=Environment([Sphere((0, 0, 0.02), 0.01)]), jit=False)
    with pytest.raises(InvalidInputError, match="environment"):
        planner.ReachPlanner(robot, environment={"obstacles": []}, jit=False)


@pytest.mark.slow
def test_a_model_file_carries_its_environment(tmp_path):
    text = (planner.available_models() and open(planner.load_model("tendon-4c").source).read()) + (
        '\n[environment]\nmargin = 0.005\n[[environment.obstacles]]\ntype = "sphere"\n'
        "center = [0.1, 0.0, 0.2]\nradius = 0.03\n"
    )
    path = tmp_path / "robot.toml"
    path.write_text(text)
    model = planner.load_model(path)
    assert model.environment.margin == 0.005 and model.environment.obstacles[0] == Sphere((0.1, 0, 0.2), 0.03)
    assert planner.ReachPlanner(model, jit=False).environment == model.environment
    path.write_text(text.replace('type = "sphere"', 'type = "torus"'))
    with pytest.raises(InvalidInputError, match=r"environment\.obstacles\[0\]\.type"):
        planner.load_model(path)


@pytest.mark.slow
def test_the_numpy_check_agrees_with_the_oracle_on_random_shapes():
    rng = np.random.default_rng(SEED + 1)
    for name in ("air-octor", "octarm", "tendon-3s"):
        robot, model = planner.load_robot(name), planner.load_model(name)
        for _ in range(3):
            env = random_environment(rng, robot, 4)
            obstacles, mount = Environment(env.obstacles, None, env.margin), Environment()
            for config in sample_configs(model, rng, 5):
                mine = float(environment_clearance(robot, obstacles, config))
                theirs = environment_clearance_oracle(model, obstacles, config)
                assert abs(mine - theirs) < 5e-4, (name, mine, theirs)
                # the mount: its clearance just above the base is about the arc length of the first sample
                mine, theirs = (
                    float(environment_clearance(robot, mount, config)),
                    environment_clearance_oracle(model, mount, config),
                )
                assert (mine < 0) == (theirs < 0) or min(abs(mine), abs(theirs)) < 3e-3, (name, mine, theirs)
                assert (environment_violations(robot, env, config) == []) == (
                    float(environment_clearance(robot, env, config)) >= -1e-9
                )
    assert environment_clearance(robot, Environment.none(), robot.straight_config) == math.inf


# ---------------------------------------------------------------------------
# reach
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def reach():
    return {name: planner.ReachPlanner(planner.load_robot(name)) for name in ("air-octor", "tendon-3s")}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["air-octor", "tendon-3s"])
def test_no_reach_answer_comes_within_the_margin_of_a_random_environment(reach, name):
    robot, model, planner_ = planner.load_robot(name), planner.load_model(name), reach[name]
    rng = np.random.default_rng(SEED + len(name))
    solved = total = 0
    for _ in range(4):
        env = random_environment(rng, robot, int(rng.integers(2, 7)))
        for config in sample_configs(model, rng, 5):
            goal = TipGoal(planner.tip_position(model, config))
            result = planner_.solve(goal, environment=env)
            total += 1
            if result.status == ReachStatus.FAILED:
                continue
            solved += result.status == ReachStatus.SOLVED
            truth = environment_clearance_oracle(model, env, result.config)
            assert truth >= -ORACLE_SLACK, (result.status, truth, result.message)
            # (where the mount is nearest, one trunk radius above the base, the value rises at about 1 m/m: the
            # two sample spacings, 2 mm and about 1 mm, give values up to ~2 mm apart)
            assert result.clearance >= 0.0 and abs(result.clearance - truth) < 2e-3
            assert not planner.config_violations(robot, result.config)
            if result.status == ReachStatus.SOLVED:
                assert result.position_error <= goal.position_tolerance
    assert solved >= 0.4 * total  # random goals: some lie inside obstacles or need the trunk where one is


def test_the_default_mount_keeps_the_trunk_above_the_base_plane(reach):
    robot, model = planner.load_robot("air-octor"), planner.load_model("air-octor")
    below = TipGoal((0.3, 0.1, -0.026))  # a tip just under the base plane: reachable without the mount
    free = reach["air-octor"].solve(below, environment=Environment.none())
    assert free.status == ReachStatus.SOLVED
    assert environment_clearance_oracle(model, Environment(), free.config) < 0
    mounted = reach["air-octor"].solve(below)
    assert mounted.status == ReachStatus.UNREACHABLE and mounted.attempts == 0, mounted.message
    assert mounted.message.startswith("proved: the goal is 26.0 mm below the mount plane")
    assert mounted.message.endswith("the shape returned is the start")
    np.testing.assert_allclose(mounted.config, robot.straight_config, atol=1e-12)
    assert environment_clearance_oracle(model, Environment(), mounted.config) >= -ORACLE_SLACK
    assert mounted.position_error >= 0.026 - 1e-9  # the tip itself stays above the plane
    assert reach["air-octor"].environment == Environment() == Environment(mount=BASE_PLANE)
    assert robot.model.environment is None


def test_a_goal_inside_an_obstacle_is_proved_unreachable_at_once(reach):
    model = planner.load_model("air-octor")
    ball = Sphere((0.15, 0.0, 0.45), 0.08)
    env = Environment([ball])
    result = reach["air-octor"].solve(TipGoal(ball.center), environment=env)
    assert result.status == ReachStatus.UNREACHABLE and result.attempts == 0
    assert environment_clearance_oracle(model, env, result.config) >= -ORACLE_SLACK
    # the tip keeps the ball's radius, the margin and the trunk radius from the centre
    assert result.message.startswith(
        "proved: the goal is 80.0 mm inside sphere #0 and the tip must stay 55.0 mm from its surface (the trunk "
        "radius at the tip, 45.0 mm, plus the margin, 10.0 mm), so every clear tip is at least 135.0 mm from the goal"
    )
    assert result.position_error >= ball.radius + env.margin + model.sections[-1].outer_radius - 1e-9


@pytest.mark.slow
def test_a_goal_reachable_only_around_an_obstacle_is_reached(reach):
    """A goal reached by a known shape C; a sphere put where the planner's own answer S runs (and C does not):
    with the sphere, the goal is still reached, clear of it."""
    robot, model, reach_ = planner.load_robot("air-octor"), planner.load_model("air-octor"), reach["air-octor"]
    rng = np.random.default_rng(SEED + 7)
    cases = 0
    for config in sample_configs(model, rng, 60):
        tip = planner.tip_position(model, config)
        if environment_clearance_oracle(model, Environment(), config) < 0.0:
            continue
        first = reach_.solve(TipGoal(tip))
        if first.status != ReachStatus.SOLVED:
            continue
        path_c = planner.backbone(robot, config, points_per_section=60).reshape(-1, 3)
        path_s = planner.backbone(robot, first.config, points_per_section=60).reshape(-1, 3)
        gap = np.array([np.min(np.linalg.norm(path_c - p, axis=1)) for p in path_s])
        k = int(np.argmax(gap))
        r = robot.sections[0].outer_radius
        radius = 0.5 * (gap[k] - 2 * r - 0.01)
        if radius < 0.02 or path_s[k, 2] < radius + 0.05 or np.linalg.norm(path_s[k]) < 0.25:
            continue
        env = Environment([Sphere(path_s[k], radius)], margin=0.005)
        assert environment_clearance_oracle(model, env, config) > 0  # C keeps clear: the goal is reachable
        assert environment_clearance_oracle(model, env, first.config) < 0  # S runs through the sphere
        around = reach_.solve(TipGoal(tip), environment=env)
        assert around.status == ReachStatus.SOLVED, around.message
        assert environment_clearance_oracle(model, env, around.config) >= -ORACLE_SLACK
        cases += 1
        if cases == 3:
            break
    assert cases == 3


# ---------------------------------------------------------------------------
# goals proved out of reach without a solve
# ---------------------------------------------------------------------------


def _unit(rng, size=3):
    u = rng.normal(size=size)
    return u / np.linalg.norm(u)


def _frame(u):
    """A rotation (3, 3) whose first column is the unit vector ``u``."""
    q, _ = np.linalg.qr(np.column_stack([u, np.eye(3)[np.argsort(np.abs(u))[:2]].T]))
    q[:, 0] *= np.sign(q[:, 0] @ u)
    return q * np.sign(np.linalg.det(q))


def _touching(rng, tip, tangent, keep):
    """A sphere, capsule or box whose signed distance from ``tip`` is exactly ``keep`` (m), in front of the tip."""
    u = _unit(rng)
    u = u if u @ tangent >= 0 else -u
    size = rng.uniform(0.01, 0.1)
    kind = rng.integers(3)
    if kind == 0:
        return Sphere(tip + u * (size + keep), size)
    frame = _frame(u)
    center = tip + u * (size + keep)
    if kind == 1:  # the segment across u through the centre: its nearest point to the tip is the centre
        w = frame[:, 1] * rng.uniform(0.01, 0.2)
        return Capsule(center - w, center + w, size)
    half = np.array([size, rng.uniform(0.01, 0.1), rng.uniform(0.01, 0.1)])
    return Box(center, half, rotation=frame)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["air-octor", "tendon-3s", "octarm"])
def test_no_goal_a_clear_shape_reaches_is_proved_unreachable(name):
    """Random feasible shapes in scenes built around their tips -- obstacles whose keep-out (trunk radius plus
    margin) the tip just touches, mount planes the tip just stands on, pointing into them -- and random scenes:
    wherever the independent oracle finds the whole shape clear, no goal within the tolerance of its tip is
    proved unreachable, in whichever direction it lies."""
    from planner.reach import unreachable_tip

    robot, model = planner.load_robot(name), planner.load_model(name)
    rng = np.random.default_rng(SEED + 11 + len(name))
    radius = robot.sections[-1].outer_radius
    checked = below_radius = 0
    for config in sample_configs(model, rng, 25):
        tip = planner.tip_position(model, config)
        tangent = planner.tip_transform(model, config)[:3, 2]
        margin = float(rng.uniform(0.0, 0.02))
        gap = float(rng.choice([0.0, 1e-7, rng.uniform(0.0, 2e-3)]))  # beyond what the tip must keep
        obstacles = [_touching(rng, tip, tangent, radius + margin + gap) for _ in range(2)]
        normal = -tangent  # the tip pointing straight into the plane: its end disc lies flat on it
        scenes = [
            Environment(obstacles, mount=None, margin=margin),
            random_environment(rng, robot, 4),
        ]
        if gap - float(normal @ tip) >= 0.0:  # the base on the free side
            scenes.append(Environment((), mount=Plane(tip - gap * normal, normal)))
        for env in scenes:
            if environment_clearance_oracle(model, env, config) < 0.0:
                continue
            checked += 1
            if env.mount is not None and env.mount.height(tip) < radius:
                below_radius += 1  # the trunk radius is not what the tip keeps from the mount
            for tolerance in (1e-4, 1e-6):
                towards = [np.asarray(o.center if o.kind != "capsule" else o.a) - tip for o in env.obstacles]
                if env.mount is not None:
                    towards.append(-np.asarray(env.mount.normal))
                towards += [_unit(rng) for _ in range(2)]
                goals = [tip] + [tip + (1 - 1e-6) * tolerance * d / np.linalg.norm(d) for d in towards]
                for goal in goals:
                    proof = unreachable_tip(robot, env, goal, tolerance)
                    assert proof is None, (name, tolerance, proof and proof.message)
    assert checked >= 25 and below_radius >= 3, (checked, below_radius)


def test_goals_just_beyond_the_proof_threshold_are_proved():
    from planner.reach import unreachable_tip

    robot = planner.load_robot("tendon-3s")
    radius = robot.sections[-1].outer_radius
    rng = np.random.default_rng(SEED + 12)
    eps = 1e-7  # above the proof's rounding slack (1 nm)
    for tolerance in (1e-4, 1e-3, 0.0):
        mount = Environment()
        for height, proved in ((-(tolerance + eps), True), (-(tolerance - eps), False), (0.5 * radius, False)):
            if tolerance == 0.0 and not proved and height < 0:
                continue
            proof = unreachable_tip(robot, mount, (0.1, 0.05, height), tolerance)
            assert (proof is not None) == proved, (tolerance, height)
        for _ in range(10):
            u = _unit(rng)
            margin = float(rng.uniform(0.0, 0.02))
            keep = radius + margin
            center = np.array([0.1, 0.0, 0.4])
            frame = _frame(u)
            shapes = [
                (Sphere(center, 0.05, margin=margin), center, 0.05),
                (Capsule(center - 0.1 * frame[:, 1], center + 0.1 * frame[:, 1], 0.03, margin=margin), center, 0.03),
                (Box(center, (0.04, 0.1, 0.1), rotation=frame, margin=margin), center, 0.04),
            ]
            for obstacle, middle, surface in shapes:
                env = Environment([obstacle], mount=None, margin=0.5)  # the obstacle's own margin counts
                for distance, proved in ((keep - tolerance - eps, True), (keep - tolerance + eps, False)):
                    goal = middle + u * (surface + distance)
                    assert abs(float(obstacle.distance(goal)) - distance) < 1e-12
                    proof = unreachable_tip(robot, env, goal, tolerance)
                    assert (proof is not None) == proved, (obstacle.kind, tolerance, distance)
                    if proved:
                        assert proof.what == f"{obstacle.kind} #0" and proof.keep == pytest.approx(keep)
                        assert proof.depth == pytest.approx(tolerance + eps, abs=1e-12)
                assert unreachable_tip(robot, env, middle, tolerance).distance == pytest.approx(-surface)
    message = unreachable_tip(robot, Environment(), (0.1, 0.0, -0.042), 1e-4).message
    assert message == (
        "proved: the goal is 42.0 mm below the mount plane and the tip cannot go below it, so no clear shape comes "
        "within the goal's tolerance of 0.1 mm"
    )


@pytest.mark.slow
@pytest.mark.parametrize("name", ["air-octor", "tendon-3s"])
def test_goals_under_the_mount_or_inside_obstacles_are_answered_without_a_solve(reach, name):
    robot, model, reach_ = planner.load_robot(name), planner.load_model(name), reach[name]
    rng = np.random.default_rng(SEED + 13 + len(name))
    env = random_environment(rng, robot, 5)
    clear = (  # clear by the planner's own check (it allows for the dip between its samples) and by the oracle
        c
        for c in [robot.straight_config, *sample_configs(model, rng, 60)]
        if environment_clearance(robot, env, c) >= 0.0 and environment_clearance_oracle(model, env, c) >= 0.0
    )
    starts = list(itertools.islice(clear, 4))
    assert len(starts) == 4
    inside = [o.center if o.kind != "capsule" else 0.5 * (np.array(o.a) + np.array(o.b)) for o in env.obstacles]
    for k, start in enumerate(starts):
        under = (*(rng.uniform(-0.6, 0.6, 2) * robot.reach), -rng.uniform(1.001e-4, 0.2))
        for position, what in ((under, "below the mount plane"), (inside[k % len(inside)], "inside")):
            goal = TipGoal(position, direction=(0.0, 0.0, 1.0) if k % 2 else None)
            result = reach_.solve(goal, start, environment=env)
            assert result.status == ReachStatus.UNREACHABLE and result.attempts == result.iterations == 0, (
                what,
                result.message,
            )
            assert result.message.startswith("proved: the goal is") and what in result.message
            assert result.message.endswith("the shape returned is the start") and result.solver == "start"
            lengths = section_lengths_of(model, start)
            np.testing.assert_allclose(result.section_lengths, lengths, atol=1e-12)
            assert not planner.limit_violations(robot, result.cable_lengths)
            assert feasible_mask(model, np.asarray(result.config)[None])[0]
            assert result.clearance >= 0.0 and environment_clearance_oracle(model, env, result.config) >= 0.0
            assert result.solve_time < 0.05  # (no solve: a fraction of a millisecond on an idle machine)
            if (k, what) not in ((0, "below the mount plane"), (3, "inside")):
                continue  # tracked (a warm solve of about a second) for a goal of each kind, one with a direction
            tracked = reach_.track(goal, result, environment=env)
            assert tracked.status == ReachStatus.UNREACHABLE and "proved" in tracked.message
            # (its warm solve may leave the trunk lying on the mount: the oracle's finite-difference tangents
            # need 2000 points per section to agree within a micrometre there)
            assert environment_clearance_oracle(model, env, tracked.config, 2000) >= -1e-6


# ---------------------------------------------------------------------------
# trajectories
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def motion(reach):
    return planner.MotionPlanner(planner.load_robot("air-octor"), rate_hz=100.0, reach=reach["air-octor"])


def _trajectory_clearance(model, env, traj, every=3):
    configs = np.asarray(traj.config)
    picks = sorted({*range(0, len(configs), every), len(configs) - 1})
    return min(environment_clearance_oracle(model, env, configs[k], 150) for k in picks)


@pytest.mark.slow
def test_a_leg_through_an_obstacle_goes_around_it(motion):
    model = planner.load_model("air-octor")
    pole = Capsule((0.25, -0.05, 0.3), (0.25, -0.05, 0.9), 0.03, name="pole")
    env = Environment([pole])
    goal = TipGoal((0.4, 0.0, 0.5))
    straight = motion.plan(None, [goal], environment=Environment())
    assert straight.status == ReachStatus.SOLVED and straight.via == 0
    assert float(np.min(clearances(motion.robot, env, straight.trajectory.config)["capsule 'pole'"])) < 0
    around = motion.plan(None, [goal], environment=env)
    assert around.status == ReachStatus.SOLVED and around.via >= 1, around.message
    assert "intermediate shape" in around.message
    assert _trajectory_clearance(model, env, around.trajectory) >= -ORACLE_SLACK
    assert around.clearance >= 0.0
    np.testing.assert_allclose(around.trajectory.tip_position[-1], goal.position, atol=1e-4)
    assert not planner.limit_violations(motion.robot, around.trajectory.cable_lengths)


@pytest.mark.slow
def test_random_environments_never_get_a_colliding_trajectory(motion):
    robot, model = motion.robot, planner.load_model("air-octor")
    rng = np.random.default_rng(SEED + 3)
    planned = 0
    for _ in range(4):
        env = random_environment(rng, robot, 3)
        for config in sample_configs(model, rng, 3):
            plan = motion.plan(None, [TipGoal(planner.tip_position(model, config))], environment=env)
            if plan.trajectory is None:
                assert plan.status != ReachStatus.SOLVED or plan.trajectory_status is not None
                continue
            planned += 1
            # the oracle on every 20th sample, and on the samples the planner itself finds closest
            least = planner.clearance.least_clearances(robot, env, plan.trajectory.config)
            assert least.min() >= 0.0
            closest = np.argsort(least)[:5]
            configs = np.asarray(plan.trajectory.config)
            for k in sorted({*range(0, len(configs), 20), *closest.tolist()}):
                assert environment_clearance_oracle(model, env, configs[k], 150) >= -ORACLE_SLACK
    assert planned >= 4


@pytest.mark.slow
def test_a_start_inside_an_obstacle_gets_no_trajectory(motion):
    env = Environment([Sphere((0.0, 0.0, 0.5), 0.1, name="ball")])
    plan = motion.plan(None, [TipGoal((0.3, 0.2, 0.6))], environment=env)  # the straight start runs through it
    assert plan.trajectory is None and plan.status == ReachStatus.FAILED
    assert plan.trajectory_status == "collision" and "start itself collides" in plan.message


# ---------------------------------------------------------------------------
# grasp
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_a_grasp_keeps_its_wrap_and_approach_clear_of_the_environment():
    model = planner.load_model("tendon-4c")
    grasp = planner.GraspPlanner(model, jit=False)
    goal = planner.GraspGoal((0.12, 0.0, 0.2), (0.0, 1.0, 0.0), 0.03)
    env = Environment([Sphere((-0.1, 0.0, 0.3), 0.04, name="lamp")])
    result = grasp.solve(goal, environment=env)
    assert result.status in (planner.GraspStatus.GRASPED, planner.GraspStatus.PARTIAL), result.reason
    assert environment_clearance_oracle(model, env, result.config) >= -ORACLE_SLACK
    assert result.environment_clearance >= 0.0
    if result.approach is not None:
        assert _trajectory_clearance(model, env, result.approach, every=10) >= -ORACLE_SLACK


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_the_commands_take_an_environment_file(tmp_path, capsys):
    from service.cli.main import main

    env_file = tmp_path / "pole.toml"
    env_file.write_text(
        'margin = 0.01\n[[obstacles]]\ntype = "capsule"\nname = "pole"\n'
        "a = [0.25, -0.05, 0.3]\nb = [0.25, -0.05, 0.9]\nradius = 0.03\n"
    )
    assert main(["environment", "check", str(env_file), "--model", "air-octor"]) == 0
    assert "1 capsule, a mount plane, margin 10 mm" in capsys.readouterr().out
    assert main(["reach", "--x", "0.25", "--y", "-0.05", "--z", "0.6", "--environment", str(env_file), "--json"]) == 1
    reply = json.loads(capsys.readouterr().out)
    assert reply["status"] == "unreachable" and reply["clearance"] >= 0.0
    model = planner.load_model("air-octor")
    env = planner.load_environment(env_file)
    assert environment_clearance_oracle(model, env, np.array(reply["config"])) >= -ORACLE_SLACK
    assert main(["reach", "--x", "0.3", "--y", "0.1", "--z", "-0.026", "--environment", "none"]) == 0
    capsys.readouterr()
    bad = tmp_path / "bad.toml"
    bad.write_text('[[obstacles]]\ntype = "sphere"\ncenter = [0, 0, 0.01]\nradius = 0.02\n')
    out = tmp_path / "never.csv"
    goals = tmp_path / "goals.toml"
    goals.write_text('model = "air-octor"\n[[goals]]\nposition = [0.4, 0.0, 0.5]\n')
    assert main(["trajectory", "--goals", str(goals), "-o", str(out), "--environment", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "covers the robot's base" in err[0] and not out.exists()
    assert main(["environment", "check", str(tmp_path / "missing.toml")]) == 2
