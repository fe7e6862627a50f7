"""Whole-arm grasps: wraps at least as far as a known wrapping shape, never into the object, inside every
limit (all judged independently: the oracle backbone, the oracle feasibility mask), the paper's grasp mode,
the infeasible and partial cases, the approach trajectory, the CLI and the protocol."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from conftest import BuiltOnFirstUse
from streams import assert_in_order, subscribe

import planner
from oracles import backbone_oracle, feasible_mask, sample_configs
from planner.grasp import CONTACT_BAND, GRASPED_ANGLE, GraspGoal, GraspPlanner, GraspStatus, grasp_mode

TENDON = ["air-octor", "tendon-3s", "tendon-4c"]


@pytest.fixture(scope="module")
def planners():
    # the references (known wrapping shapes) ignore the mount plane: plan without one; the environment tests add it
    return BuiltOnFirstUse(
        lambda name: GraspPlanner(planner.load_robot(name), jit=False, environment=planner.Environment.none()),
        ("octarm", *TENDON, "paper-section"),
    )


def _geometry(model, config, goal, per_section=400):
    """(clearance, wrap angle) of a shape around a cylinder, from the oracle backbone and this test's own sums."""
    points, radii = backbone_oracle(model, config, per_section)
    a, c = np.asarray(goal.axis), np.asarray(goal.center)
    w = points - c
    along = w @ a
    dist = np.linalg.norm(w - np.outer(along, a), axis=1)
    gap = dist - goal.radius - radii
    contact = gap <= CONTACT_BAND
    e1 = np.cross(a, [0.3, 0.5, 0.7])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    ang = np.unwrap(np.arctan2(w @ e2, w @ e1))
    best, run_start = 0.0, None
    for k in range(len(points)):
        if contact[k] and run_start is None:
            run_start = k
        if run_start is not None and (not contact[k] or k == len(points) - 1):
            end = k if contact[k] else k - 1
            best = max(best, abs(ang[end] - ang[run_start]))
            run_start = None
    return float(gap.min()), best


def _in_plane_wrap(model, rng, wrapping):
    """A feasible shape whose wrapping sections share one curvature and one direction (a planar arc)."""
    while True:
        config = sample_configs(model, rng, 1)[0]
        kappa = rng.uniform(0.5, 0.95) * min(planner.kappa_max(model.sections[j]) for j in wrapping)
        phi = rng.uniform(-np.pi, np.pi)
        ranges = [planner.s_range(model.sections[j], kappa, phi) for j in wrapping]
        if any(lo > hi for lo, hi in ranges):
            continue
        for j, (lo, hi) in zip(wrapping, ranges):
            config[j] = [rng.uniform(lo, hi), kappa, phi]
        if feasible_mask(model, config[None])[0]:
            return config


#: How far (rad) a wrap may fall short of a known wrapping shape's. The references clear their cylinder by
#: exactly the goal's 2 mm; an answer keeps at least that everywhere, proved (less the check's 0.02 mm dip
#: allowance), and its last repair leaves it up to 0.2 mm farther out, which costs up to a few degrees of wrap
#: (2.5 deg on the air-octor's third reference).
WRAP_SHORTFALL = math.radians(3.0)


def _fitted_cylinder(model, config, wrapping):
    """The largest cylinder about an axis through the wrap's centre of curvature (or moved off it, for tapered
    trunks whose thicker junctions would otherwise keep the thinner sections off the surface) that the shape
    clears by 2 mm, with the largest wrap; None if it wraps less than 20 deg. Only cylinders thick enough
    for every wrapping section to lie on them at the clearance (bend radius within kappa_max)."""
    frames = planner.section_frames(model, config)
    base = frames[wrapping[0]]
    kappa, phi = config[wrapping[0], 1], config[wrapping[0], 2]
    inward = base[:3, :3] @ -np.array([np.cos(phi), np.sin(phi), 0.0])
    center = base[:3, 3] + inward / kappa
    axis = base[:3, :3] @ np.array([np.sin(phi), -np.cos(phi), 0.0])
    best = None
    for offset in np.linspace(0.0, 0.5 / kappa, 11):
        probe = GraspGoal(center + offset * inward, axis, 1e-3)
        gap, _ = _geometry(model, config, probe, 150)
        radius = 1e-3 + gap - 0.002
        if radius < 0.005:
            continue
        goal = GraspGoal(center + offset * inward, axis, radius)
        if 1.0 / (radius + min(model.sections[j].outer_radius for j in wrapping) + goal.clearance) > min(
            planner.kappa_max(model.sections[j]) for j in wrapping
        ):
            continue  # too thin for the trunk to lie on (see the too-thin test)
        _, wrap = _geometry(model, config, goal, 150)
        if best is None or wrap > best[0]:
            best = (wrap, goal)
    return None if best is None or best[0] < math.radians(20) else best[1]


def _assert_sound(model, result, goal):
    """Inside every limit and out of the object, judged independently; the reported figures match."""
    assert feasible_mask(model, np.asarray(result.config)[None])[0]
    clearance, wrap = _geometry(model, result.config, goal)
    assert clearance >= -1e-6, clearance
    assert result.clearance == pytest.approx(clearance, abs=2e-4)
    assert result.wrap_angle == pytest.approx(wrap, abs=math.radians(1.5))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["octarm", *TENDON])
def test_the_planner_wraps_at_least_as_far_as_a_known_wrapping_shape(planners, name):
    model, grasp = planner.load_robot(name), planners[name]
    wrapping = tuple(range(1, model.n_sections))
    rng = np.random.default_rng(70 + len(name))
    checked = 0
    while checked < 2:  # (each a full multi-seed grasp: seconds)
        config = _in_plane_wrap(model, rng, wrapping)
        goal = _fitted_cylinder(model, config, wrapping)
        if goal is None:
            continue
        checked += 1
        _, reference = _geometry(model, config, goal)
        # a wrap the known shape proves possible (less the shortfall) is asked for: the planner must grasp it
        goal = dataclasses.replace(goal, min_wrap=reference - WRAP_SHORTFALL)
        result = grasp.solve(goal)
        assert result.status == GraspStatus.GRASPED, result.reason
        assert result.wrap_angle >= reference - WRAP_SHORTFALL, (
            math.degrees(result.wrap_angle),
            math.degrees(reference),
        )
        _assert_sound(model, result, goal)


@pytest.mark.slow
def test_the_reported_clearance_is_the_least_and_keeps_the_requested_one(planners):
    """The clearance a grasp asks for holds everywhere along the trunk (not only at the NLP's sample points,
    nor only on the wrapping sections), and the reported one is the least: within 0.1 mm of this test's
    own point-to-cylinder distances on 1000 oracle points per section."""
    cases = [("tendon-3s", _full_wrap_goal(planner.load_robot("tendon-3s")))]
    model = planner.load_robot("air-octor")
    rng = np.random.default_rng(79)
    while len(cases) < 3:
        goal = _fitted_cylinder(model, _in_plane_wrap(model, rng, (1,)), (1,))
        if goal is not None:  # (grasped at a wrap of 155 deg: the planner stops at the first seed that gives it)
            cases.append(("air-octor", dataclasses.replace(goal, min_wrap=math.radians(155))))
    cases.append(("air-octor", dataclasses.replace(cases[-1][1], clearance=0.003)))  # a larger one is kept too
    for name, goal in cases:
        model = planner.load_robot(name)
        result = planners[name].solve(goal)
        assert result.status in (GraspStatus.GRASPED, GraspStatus.PARTIAL), result.reason
        assert result.wrap_angle > math.radians(150)
        truth, _ = _geometry(model, result.config, goal, per_section=1000)
        assert result.clearance == pytest.approx(truth, abs=1e-4), (name, result.clearance, truth)
        assert result.clearance >= goal.clearance and truth >= goal.clearance, (name, result.clearance, truth)


@pytest.mark.parametrize("name", ["air-octor", "tendon-3s", "octarm"])
def test_the_dense_grasp_clearance_never_exceeds_the_true_least_gap(name):
    """:func:`planner.grasp.least_clearance_of` is a lower bound (it subtracts a bound on the dip between its
    samples): at or below this test's point-to-axis gaps on 4000 oracle points per section, for random shapes
    and cylinders near the trunk, and within 0.1 mm of them near contact."""
    model = planner.load_robot(name)
    rng = np.random.default_rng(2006)
    near = 0
    for config in sample_configs(model, rng, 12):
        points, radii = backbone_oracle(model, config, 50)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        away = rng.normal(size=3)
        away -= (away @ axis) * axis
        away /= np.linalg.norm(away)
        k = rng.integers(len(points))  # a cylinder touching the trunk there, or a few mm off
        center = points[k] + away * (0.03 + radii[k] + rng.uniform(-0.002, 0.01))
        goal = GraspGoal(center=center, axis=axis, radius=0.03)
        truth, _ = _geometry(model, config, goal, per_section=4000)
        bound = float(planner.grasp.least_clearance_of(model, config, goal))
        assert bound <= truth + 1e-12, (name, bound, truth)
        if truth > -0.005:  # near contact (where a grasp's clearance lives), tight
            assert bound >= truth - 1e-4, (name, bound, truth)
            near += 1
    assert near >= 3


@pytest.mark.slow
def test_a_cylinder_that_admits_a_full_wrap_is_grasped(planners):
    model, grasp = planner.load_robot("tendon-3s"), planners["tendon-3s"]
    # two wrapping sections at the tightest bend in one direction (eq. 10, 11): about 190 deg each
    phi = planner.limits_summary(model.sections[1])["phi_kappa_max"][0]
    config = np.array(model.straight_config)
    for j in (1, 2):
        s, kappa, _ = grasp_mode(model.sections[j], phi)
        config[j] = [s, 0.97 * kappa, phi]
    goal = _fitted_cylinder(model, config, (1, 2))
    result = grasp.solve(goal)
    assert result.status == GraspStatus.GRASPED, result.reason
    assert result.wrap_angle >= math.radians(350)
    _assert_sound(model, result, goal)
    traj = result.approach
    assert traj is not None and planner.limit_violations(model, traj.cable_lengths) == []
    np.testing.assert_allclose(traj.config[-1], result.config, atol=1e-9)
    np.testing.assert_allclose(traj.section_lengths[0], model.straight_lengths, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize(
    "change",
    [
        {"radius": 1 + 1e-9},
        {"radius": 1 - 1e-9},
        {"center": (1e-4, 0.0, 0.0)},
        {"center": (0.0, -1e-4, 0.0)},
        {"center": (0.0, 0.0, 1e-4)},
    ],
)
def test_the_full_wrap_is_found_for_tiny_changes_of_the_cylinder(planners, change):
    """The full wrap of the test cylinder is no knife edge: a radius 1e-9 larger or smaller, or the axis moved
    by 0.1 mm, is wrapped a full turn too (these flipped between full and partial wraps before the grasp-mode
    seeds)."""
    model, grasp = planner.load_robot("tendon-3s"), planners["tendon-3s"]
    goal = _full_wrap_goal(model)
    goal = dataclasses.replace(
        goal,
        radius=goal.radius * change.get("radius", 1.0),
        center=tuple(np.asarray(goal.center) + change.get("center", 0.0)),
    )
    result = grasp.solve(goal)
    assert result.status == GraspStatus.GRASPED, result.reason
    assert result.wrap_angle >= math.radians(350)
    _assert_sound(model, result, goal)


def test_an_object_far_out_of_reach_in_metres_says_in_which_units_it_is_within_reach(planners):
    grasp = planners["air-octor"]  # reach 1.13 m; the same check as a reach goal's
    with pytest.raises(planner.InvalidInputError) as info:
        grasp.solve(GraspGoal([480.0, 0.0, 300.0], [0, 1, 0], 40.0))  # millimetres
    assert str(info.value) == (
        "center: the object's surface is 526 m from the base, 466 times the robot's reach (1.13 m); it looks like "
        "millimetres: in millimetres it is 0.526 m from the base, within reach; in centimetres 5.26 m, out of reach; "
        "give the object (center, radius, height) in metres"
    )
    with pytest.raises(planner.InvalidInputError) as info:
        grasp.solve(GraspGoal([48.0, 0.0, 30.0], [0, 1, 0], 4.0))  # centimetres
    assert str(info.value) == (
        "center: the object's surface is 52.6 m from the base, 47 times the robot's reach (1.13 m); it looks like "
        "centimetres or millimetres: in centimetres it is 0.526 m from the base and in millimetres 0.0526 m, both "
        "within reach; give the object (center, radius, height) in metres"
    )


def test_impossible_objects_are_infeasible_with_the_reason(planners):
    model, grasp = planner.load_robot("air-octor"), planners["air-octor"]
    # 1 mm + 45 mm trunk radius + 2 mm clearance = 48 mm bend radius; the tightest is 1/14.8 = 67.5 mm
    thin = grasp.solve(GraspGoal([0.1, 0.0, 0.5], [0, 1, 0], 0.001))
    assert thin.status == GraspStatus.INFEASIBLE and "bend radius" in thin.reason and "kappa_max" in thin.reason
    assert "0.048 m" in thin.reason and "14.81" in thin.reason
    far = grasp.solve(GraspGoal([10.0, 0.0, 0.5], [0, 1, 0], 0.05))
    assert far.status == GraspStatus.INFEASIBLE and "out of reach" in far.reason
    base = grasp.solve(GraspGoal([0.0, 0.0, 0.0], [0, 1, 0], 0.05))
    assert base.status == GraspStatus.INFEASIBLE and "base" in base.reason
    for result in (thin, far, base):
        assert result.approach is None and result.wrap_angle == 0.0
        np.testing.assert_allclose(result.section_lengths, model.straight_lengths, atol=1e-12)


@pytest.mark.slow
def test_an_object_reachable_only_in_part_is_partial_with_the_right_angle(planners):
    model, grasp = planner.load_robot("air-octor"), planners["air-octor"]
    rng = np.random.default_rng(81)
    while True:
        config = _in_plane_wrap(model, rng, (1,))
        goal = _fitted_cylinder(model, config, (1,))
        if goal is not None:
            break
    result = grasp.solve(goal)
    # one distal section of at most 285 deg cannot close a full turn
    assert result.status == GraspStatus.PARTIAL and "wraps only" in result.reason
    assert math.radians(20) < result.wrap_angle < math.radians(300)
    _assert_sound(model, result, goal)


def test_single_section_grasp_mode_is_the_papers():
    section = planner.load_robot("paper-section").sections[0]
    cm = 0.01
    s, kappa, phi = grasp_mode(section, math.radians(35.0))  # snapped to the nearest maximal direction
    assert kappa == pytest.approx(0.2353 / cm, rel=2e-4)  # eq. (3), the paper's printed value
    assert s == pytest.approx(28.33 * cm, rel=2e-4)  # eq. (10) at that direction
    assert math.degrees(kappa * s) == pytest.approx(381.97, abs=0.02)  # eq. (12), Fig. 10 at d = 1 cm
    assert planner.kappa_max_at(section, phi) == pytest.approx(kappa, rel=1e-12)
    # Fig. 8(a): s and kappa from eqs. (10) and (11) bend the section into almost a full circle in every
    # direction of [30, 150] deg of the paper's frame
    for offset in np.linspace(0.0, 2 * np.pi / 3, 25):
        s_, kappa_ = planner.s_at_kappa_max(section, phi + offset), planner.kappa_max_at(section, phi + offset)
        assert math.degrees(s_ * kappa_) > 330.0
    with pytest.raises(planner.InvalidInputError):
        grasp_mode(section, float("nan"))


def test_bad_goals_are_refused():
    for kwargs, words in (
        ({"center": [0, 0], "axis": [0, 0, 1], "radius": 0.02}, "center"),
        ({"center": [0, 0, 0.5], "axis": [0, 0, 0], "radius": 0.02}, "axis"),
        ({"center": [0, 0, 0.5], "axis": [0, 0, 1], "radius": -1}, "radius"),
        ({"center": [0, 0, 0.5], "axis": [0, 0, 1], "radius": 0.02, "height": 0}, "height"),
        ({"center": [0, 0, 0.5], "axis": [0, 0, 1], "radius": 0.02, "sections": [0, 2]}, "consecutive"),
        ({"center": [0, 0, 0.5], "axis": [0, 0, 1], "radius": 0.02, "clearance": -0.1}, "clearance"),
        ({"center": [0, 0, 0.5], "axis": [0, 0, 1], "radius": 0.02, "clearance": 0.005}, "never in contact"),
    ):
        with pytest.raises(planner.InvalidInputError, match=words):
            GraspGoal(**kwargs)
    goal = GraspGoal([0.1, 0, 0.5], [0, 1, 0], 0.02, sections=[0])
    with pytest.raises(planner.InvalidInputError, match="last one"):
        GraspPlanner(planner.load_robot("air-octor"), jit=False).solve(goal)


def test_a_smallest_wrap_beyond_the_largest_is_refused_with_both_values():
    cylinder = {"center": [0.1, 0.0, 0.4], "axis": [0, 1, 0], "radius": 0.03}
    with pytest.raises(planner.InvalidInputError) as info:
        GraspGoal(**cylinder, min_wrap=4.0, max_wrap=3.0)
    message = str(info.value)
    assert message.startswith("min_wrap: must be at most max_wrap")
    assert "min_wrap = 4.0 rad (229.183 deg)" in message and "max_wrap = 3.0 rad (171.887 deg)" in message
    # (one below the other by a hair is refused too: nothing is rounded away)
    with pytest.raises(planner.InvalidInputError, match=r"min_wrap = 3\.0000001 rad"):
        GraspGoal(**cylinder, min_wrap=3.0000001, max_wrap=3.0)
    assert GraspGoal(**cylinder, min_wrap=3.0, max_wrap=3.0).min_wrap == 3.0
    # without min_wrap, a largest wrap under the default smallest one is what counts as grasped
    assert GraspGoal(**cylinder, max_wrap=3.0).min_wrap == 3.0
    assert GraspGoal(**cylinder).min_wrap == GRASPED_ANGLE
    from service.protocol import messages

    request = {"id": "w", "kind": "grasp", "object": {**cylinder, "min_wrap": 6.0, "max_wrap": 3.0}}
    with pytest.raises(planner.InvalidInputError, match=r"object\.min_wrap: must be at most max_wrap"):
        messages.parse_plan_request(json.dumps(request).encode())


@pytest.mark.slow
def test_cli_grasp_writes_a_plot_and_json(tmp_path, capsys):
    from service.cli.main import main

    model = planner.load_robot("tendon-3s")
    phi = planner.limits_summary(model.sections[1])["phi_kappa_max"][0]
    config = np.array(model.straight_config)
    for j in (1, 2):
        s, kappa, _ = grasp_mode(model.sections[j], phi)
        config[j] = [s, 0.97 * kappa, phi]
    goal = _fitted_cylinder(model, config, (1, 2))
    png = tmp_path / "grasp.png"
    argv = [
        "grasp",
        "--model",
        "tendon-3s",
        "--center",
        *map(str, goal.center),
        "--axis",
        *map(str, goal.axis),
        "--radius",
        str(goal.radius),
        "--plot",
        str(png),
        "--json",
    ]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "grasped" and out["wrap_angle"] >= math.radians(350)
    assert out["clearance"] >= goal.clearance
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(argv[: argv.index("--plot")]) == 0
    line = f"clearance:         {out['clearance'] * 1e3:.2f} mm (trunk surface to object surface, the least along "
    assert line + "the trunk; asked 2 mm)" in capsys.readouterr().out.splitlines()
    far = ["grasp", "--model", "tendon-3s", "--center", "5", "0", "0.5", "--axis", "0", "1", "0", "--radius", "0.05"]
    assert main(far) == 1  # 6.4 reaches away: out of reach
    assert "infeasible" in capsys.readouterr().out
    far[4] = "10"  # 13 reaches away: refused as input, saying in which units it would be within reach
    assert main(far) == 2
    assert "it looks like centimetres or millimetres" in capsys.readouterr().err


def _full_wrap_goal(model):
    phi = planner.limits_summary(model.sections[1])["phi_kappa_max"][0]
    config = np.array(model.straight_config)
    for j in (1, 2):
        s, kappa, _ = grasp_mode(model.sections[j], phi)
        config[j] = [s, 0.97 * kappa, phi]
    return _fitted_cylinder(model, config, (1, 2))


@pytest.mark.integration
def test_a_grasp_requested_over_zenoh_is_planned_and_streamed_inside_every_limit():
    import threading
    import time

    from service.cli.demo import free_port
    from service.node.server import PlannerService
    from service.protocol import messages
    from service.protocol.client import PlannerClient
    from service.protocol.transport import make_config, open_session
    from service.sim.controller import ControllerSim

    model = planner.load_robot("tendon-3s")
    goal = _full_wrap_goal(model)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sessions = [open_session(make_config(listen=[endpoint]))]
    sessions += [open_session(make_config(connect=[endpoint])) for _ in range(2)]
    service = PlannerService(model, sessions[0], rate_hz=500.0, status_period=0.2).start()
    sim = ControllerSim(model, sessions[1]).start()
    got, lock = [], threading.Lock()

    def record(sample):
        with lock:
            got.append(messages.decode(sample.payload.to_bytes()))

    sub = subscribe(sessions[2], f"{service.prefix}/setpoints", record)
    client = PlannerClient(sessions[2], service.prefix, timeout=60.0)
    try:
        deadline = time.monotonic() + 10
        while not client.alive(timeout=0.5) or client.status()["measured_state_age"] is None:
            assert time.monotonic() < deadline, "service or controller never came up"
        bad = client.request_raw(b'{"id": "g0", "kind": "grasp", "object": {"center": [0, 0, 0.5], "axis": [0, 1, 0]}}')
        assert bad["status"] == "rejected" and "object.radius" in bad["message"]
        thin = client.grasp([0.1, 0.0, 0.4], [0, 1, 0], 0.001, request_id="g1")
        assert thin["status"] == "unreachable" and "kappa_max" in thin["message"] and thin["trajectory"] is None
        reply = client.grasp(goal.center, goal.axis, goal.radius, execute=True, request_id="g2")
        assert reply["status"] == "solved", reply["message"]
        assert reply["wrap_angle"] >= math.radians(350) and reply["clearance"] >= -1e-6
        samples = reply["trajectory"]["samples"]
        deadline = time.monotonic() + reply["trajectory"]["duration"] + 10
        while True:
            with lock:
                mine = [m for m in got if m["trajectory"] == "g2"]
            if mine and mine[-1]["final"]:
                break
            assert time.monotonic() < deadline, "the approach was not streamed to the end"
            time.sleep(0.05)
        # (all but a few on a starved machine: the stream is published with congestion control "drop")
        assert_in_order([m["seq"] for m in mine], samples)
        cables = np.array([m["cable_lengths"] for m in mine])
        assert np.all(np.isfinite(cables)) and planner.limit_violations(model, cables) == []
        np.testing.assert_allclose(cables[-1], reply["cable_lengths"], atol=1e-9)
        # the streamed wrap, judged by the oracle: out of the object
        final = planner.configs_from_section_lengths(model, planner.untangle(model, cables[-1]))
        assert _geometry(model, final, goal)[0] >= -1e-6
    finally:
        sub.undeclare()
        sim.close()
        service.close()
        for s in sessions:
            s.close()


def test_self_clearance_sees_a_trunk_that_curls_through_itself():
    from planner.grasp import self_clearance_of

    model = planner.load_robot("paper-section")
    section = model.sections[0]
    s, kappa, phi = grasp_mode(section)  # 382 deg of bend: the tip runs back into the base
    overlap = self_clearance_of(model, np.array([[s, kappa, phi]]))
    # a closed circle of radius 1 / kappa: points a full turn apart coincide (distance 0 < two trunk radii)
    assert overlap == pytest.approx(-2 * section.outer_radius, abs=2e-3)
    # 300 deg of bend: clear of itself; the nearest pair far enough apart along the backbone (1.6 trunk
    # diameters of arc) is at that arc, the chord 2 R sin(arc / 2R) (within one sample spacing)
    s300 = math.radians(300) / kappa
    gap = self_clearance_of(model, np.array([[s300, kappa, phi]]))
    diameter, radius = 2 * section.outer_radius, 1 / kappa
    chord = 2 * radius * math.sin(1.6 * diameter / (2 * radius))
    assert 0 < gap and gap == pytest.approx(chord - diameter, abs=s300 / 99)


def test_trunk_sample_arc_bounds_never_exceed_the_true_separation():
    from planner.nlp import shape_variables, trunk_samples

    rng = np.random.default_rng(5)
    for name in ("octarm", *TENDON):
        model = planner.load_robot(name)
        v = shape_variables(planner.Robot(model) if not isinstance(model, planner.Robot) else model)
        samples = trunk_samples(v, [7] * model.n_sections, 0.01)
        labels = [sample.label for sample in samples]
        lower = np.array([sample.arc_lower for sample in samples])
        for config in sample_configs(model, rng, 20):
            true = []  # arc length from the base of every sample, from the configuration itself
            at = 0.0
            for j, sec in enumerate(model.sections):
                true += [at + config[j, 0] * k / 6 for k in range(7)]
                at += config[j, 0]
                if sec.connector and j + 1 < model.n_sections:
                    pieces = math.ceil(sec.connector / 0.01)
                    true += [at + sec.connector * k / pieces for k in range(1, pieces)]
                at += sec.connector
            true = np.array(true)
            assert len(true) == len(labels)
            gap_lower = lower[None, :] - lower[:, None]
            gap_true = true[None, :] - true[:, None]
            upper = np.triu(np.ones_like(gap_true, dtype=bool), 1)
            assert np.all(gap_lower[upper] <= gap_true[upper] + 1e-12), name
