"""The reach planner's compiled fast path: against closed forms, against IPOPT, and tracking a moving goal.

The fast path (:class:`planner.nlp.FastSolver`) is checked three ways: on goals whose answer is known in
closed form (a straight section on its axis, a goal on the workspace's outer sphere); against today's IPOPT
path on the same seeded random targets (both reach the goal, both keep every limit, both find the same
distance for goals out of reach); and tracking a tip path made from a smooth path of feasible lengths
(convex boxes in length space, so every point of it is reachable) at 200 Hz for 10 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import MULTI_SECTION_MODELS, BuiltOnFirstUse

import planner
from oracles import backbone_oracle, feasible_mask, sample_configs, section_lengths
from planner import ReachPlanner, ReachStatus, TipGoal
from planner.errors import InvalidInputError
from planner.nlp import FastSolver
from planner.reach import fast_parameters, reach_least_squares

TOL = 1e-4


@pytest.fixture(scope="module")
def ipopt_planners(robots):
    """Today's IPOPT-only planners (the fast path off), no environment."""
    return BuiltOnFirstUse(lambda name: ReachPlanner(robots[name], environment=planner.Environment.none(), fast=False))


def _inside(model, config) -> bool:
    return bool(feasible_mask(model, np.asarray(config)[None])[0])


def test_a_straight_section_on_its_axis_is_the_closed_form(reach_planners):
    """One intrinsic section: a goal on the axis at height z is the straight trunk of length z."""
    reach = reach_planners["paper-section"]
    for z in (0.25, 0.26, 0.32, 0.34, 0.35):  # (0.30: the straight start itself)
        result = reach.solve(TipGoal((0.0, 0.0, z)))
        assert result.status == ReachStatus.SOLVED
        assert result.solver == "fast"
        s, kappa, _ = result.config[0]
        assert s == pytest.approx(z, abs=1e-6)
        assert kappa * s < 1e-6


@pytest.mark.parametrize("name", ["octarm", "tendon-3s"])
def test_goals_beyond_the_outer_sphere_end_at_the_fully_extended_trunk(reach_planners, name):
    """Beyond the longest reach on the axis, the closest shape is straight with every length at its maximum:
    the distance is |goal| - sum(l_max + connector) exactly."""
    reach, model = reach_planners[name], planner.load_model(name)
    longest = sum(sec.length_max + sec.connector for sec in model.sections)
    for factor in (1.5, 2.0):
        result = reach.solve(TipGoal((0.0, 0.0, factor * longest)))
        assert result.status == ReachStatus.UNREACHABLE
        assert result.solver == "fast"
        assert result.position_error == pytest.approx((factor - 1.0) * longest, abs=1e-6)
        assert _inside(model, result.config)


@pytest.mark.slow
@pytest.mark.parametrize("name", MULTI_SECTION_MODELS)
def test_the_fast_path_and_ipopt_agree_on_random_targets(reach_planners, ipopt_planners, name):
    """Seeded random reachable targets, with and without a tip direction: both paths reach every one within
    its tolerances and inside every limit; the fast path answers most of them itself."""
    model = planner.load_model(name)
    fast, ipopt = reach_planners[name], ipopt_planners[name]
    rng = np.random.default_rng(41)
    configs = sample_configs(model, rng, 30)
    T = planner.tip_transform(model, configs)
    answered_fast = 0
    for i in range(len(configs)):
        for direction in (None, T[i, :3, 2]):
            goal = TipGoal(T[i, :3, 3], direction=direction)
            a, b = fast.solve(goal), ipopt.solve(goal)
            assert a.status == b.status == ReachStatus.SOLVED, (a.message, b.message)
            for result in (a, b):
                assert result.position_error <= TOL
                assert np.linalg.norm(planner.tip_position(model, result.config) - goal.position) <= TOL
                if direction is not None:
                    assert result.direction_error <= goal.direction_tolerance
                assert _inside(model, result.config)
                np.testing.assert_allclose(result.section_lengths, section_lengths(model, result.config), atol=1e-12)
            assert b.solver == "ipopt"
            answered_fast += a.solver == "fast"
    assert answered_fast >= 0.9 * 2 * len(configs)


@pytest.mark.slow
def test_a_fast_solve_out_of_iterations_is_run_on_before_ipopt_is_asked(reach_planners):
    """Air-octor pose goals from the straight pose (seeded): some need more than the fast path's 60 iterations
    from every seed; the best of those solves is run on from where it stopped, and it reaches the goal (the
    answer is the fast path's, after the start, the 6 seeds and the run-on: 8 solves), within the tolerances
    (the tip by the independent backbone) and inside every limit. Without the run-on they went to IPOPT."""
    model, reach = planner.load_model("air-octor"), reach_planners["air-octor"]
    rng = np.random.default_rng(7)
    configs = sample_configs(model, rng, 300)
    T = planner.tip_transform(model, configs)
    run_on = by_ipopt = 0
    for i in range(len(configs)):
        goal = TipGoal(T[i, :3, 3], direction=T[i, :3, 2])
        result = reach.solve(goal)
        assert result.status == ReachStatus.SOLVED, result.message
        points, _ = backbone_oracle(model, result.config)
        assert np.linalg.norm(points[-1] - goal.position) <= goal.position_tolerance + 1e-9
        assert result.direction_error <= goal.direction_tolerance
        assert _inside(model, result.config)
        run_on += result.solver == "fast" and result.attempts == 2 + reach.options.max_seeds
        by_ipopt += result.solver == "ipopt"
    assert run_on >= 1 and by_ipopt <= 3, (run_on, by_ipopt)


@pytest.mark.parametrize("name", MULTI_SECTION_MODELS)
def test_the_fast_path_and_ipopt_find_the_same_closest_shape_out_of_reach(reach_planners, ipopt_planners, name):
    model = planner.load_model(name)
    fast, ipopt = reach_planners[name], ipopt_planners[name]
    rng = np.random.default_rng(42)
    for _ in range(12):
        d = rng.normal(size=3)
        d[2] = abs(d[2])
        goal = TipGoal(d / np.linalg.norm(d) * fast.robot.reach * rng.uniform(1.5, 2.0))
        a, b = fast.solve(goal), ipopt.solve(goal)
        assert a.status == b.status == ReachStatus.UNREACHABLE
        assert a.position_error == pytest.approx(b.position_error, abs=1e-5)
        assert _inside(model, a.config)


@pytest.mark.slow
def test_compiled_and_interpreted_iterations_agree(robots):
    """The C library and CasADi's virtual machine run the same iteration (to rounding)."""
    robot = robots["tendon-3s"]
    problem = reach_least_squares(robot, planner.ReachOptions())
    compiled, interpreted = FastSolver(problem, jit=True), FastSolver(problem, jit=False)
    assert compiled.compiled and not interpreted.compiled
    v = problem.variables
    rng = np.random.default_rng(43)
    for config in sample_configs(robot.model, rng, 5):
        params = fast_parameters(TipGoal(planner.tip_position(robot, config)), robot.straight_lengths)
        a = compiled.solve(v.to_z(robot.straight_config), params)
        b = interpreted.solve(v.to_z(robot.straight_config), params)
        assert a.status == b.status == "Fast_Reached"
        assert a.iterations == b.iterations
        np.testing.assert_allclose(a.z, b.z, atol=1e-9)


def test_a_start_outside_the_rows_is_reported_not_solved(robots):
    robot = robots["tendon-3s"]
    problem = reach_least_squares(robot, planner.ReachOptions())
    solver = FastSolver(problem, jit=False)
    v = problem.variables
    z = np.array(v.ubx, dtype=float)  # every variable on its upper bound: a slack is zero
    outcome = solver.solve(z, fast_parameters(TipGoal((0.1, 0.0, 0.5)), robot.straight_lengths))
    assert outcome.status == "Fast_Infeasible_Start" and not outcome.converged
    np.testing.assert_array_equal(outcome.z, z)


def test_a_start_on_a_limit_is_solved_from_just_inside(reach_planners):
    """A start exactly on a length limit (legal as a start) still gets a fast answer inside the limits."""
    model, reach = planner.load_model("octarm"), reach_planners["octarm"]
    start = np.array([[sec.length_max, 0.0, 0.0] for sec in model.sections])
    goal = TipGoal(planner.tip_position(model, sample_configs(model, np.random.default_rng(44), 1)[0]))
    result = reach.solve(goal, start)
    assert result.status == ReachStatus.SOLVED and result.solver == "fast"
    assert _inside(model, result.config)


# ---------------------------------------------------------------------------
# tracking
# ---------------------------------------------------------------------------


def _smooth_length_path(model, rng, seconds, rate_hz, waypoints=5):
    """Section lengths (K, n, N) along a minimum-jerk blend of random feasible lengths, and the times (s).

    Every limit is a box or a linear inequality in the lengths, so every blend of feasible lengths is
    feasible (checked below with the oracle)."""
    points = section_lengths(model, sample_configs(model, rng, waypoints))
    t = np.arange(int(seconds * rate_hz) + 1) / rate_hz
    u = t / seconds * (waypoints - 1)
    k = np.minimum(u.astype(int), waypoints - 2)
    w = u - k
    blend = (10 * w**3 - 15 * w**4 + 6 * w**5)[:, None, None]
    return points[k] * (1 - blend) + points[k + 1] * blend, t


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tendon-3s", "octarm"])
def test_tracking_a_smooth_tip_path_at_200_hz_for_10_s(reach_planners, name):
    model, reach = planner.load_model(name), reach_planners[name]
    rng = np.random.default_rng(45)
    lengths, _ = _smooth_length_path(model, rng, 10.0, 200.0)
    configs = np.stack([planner.config_from_lengths(sec, lengths[:, j]) for j, sec in enumerate(model.sections)], 1)
    assert feasible_mask(model, configs).all()  # the path is reachable everywhere
    path = planner.tip_position(model, configs)
    previous = reach.solve(TipGoal(path[0]))
    answers, fallbacks = [], 0
    for target in path[1:]:
        result = reach.track(TipGoal(target), previous)
        fallbacks += result.attempts > 1
        answers.append(result)
        previous = result
    # every setpoint the ticks gave, checked at once with the oracle (limits) and the kinematics (tip)
    configs = np.array([r.config for r in answers])
    cables = np.array([r.cable_lengths for r in answers])
    assert np.all(np.isfinite(cables))
    assert feasible_mask(model, configs).all()
    np.testing.assert_allclose(cables, planner.tangle(model, section_lengths(model, configs)), atol=1e-12)
    errors = np.linalg.norm(planner.tip_position(model, configs) - path[1:], axis=1)
    assert errors.max() <= 1e-3
    assert np.median(errors) <= 1e-4
    assert fallbacks <= 0.01 * len(errors)


@pytest.mark.slow
def test_tracking_a_path_that_leaves_the_workspace_keeps_the_limits_and_recovers(reach_planners):
    """Part of the path lies 20 % beyond the trunk's reach: there the answer is the closest shape inside the
    limits; once the path is back, the tip is on it again."""
    model, reach = planner.load_model("tendon-3s"), reach_planners["tendon-3s"]
    longest = sum(sec.length_max + sec.connector for sec in model.sections)
    t = np.linspace(0.0, 4.0, 801)
    radius = np.where((t > 1.0) & (t < 2.0), 1.2 * longest, 0.8 * longest)
    angle = 0.6 * np.sin(t)
    path = np.stack([radius * np.sin(angle), 0.1 * radius * np.cos(t), radius * np.cos(angle)], axis=1)
    path = np.array([p for p in path])
    previous = reach.solve(TipGoal(path[0]))
    assert previous.success
    for k, target in enumerate(path[1:], 1):
        result = reach.track(TipGoal(target), previous)
        assert _inside(model, result.config)
        beyond = np.linalg.norm(target) > longest
        if beyond:
            assert result.status == ReachStatus.UNREACHABLE
        elif t[k] > 2.5:  # back inside for a while
            assert result.position_error <= TOL, (t[k], result.message)
        previous = result


def test_track_refuses_what_is_not_a_previous_answer(reach_planners):
    reach = reach_planners["tendon-3s"]
    with pytest.raises(InvalidInputError, match="previous"):
        reach.track(TipGoal((0.1, 0.0, 0.5)), "straight")
    with pytest.raises(InvalidInputError, match="goal"):
        reach.track((0.1, 0.0, 0.5), reach.robot.straight_config)


def test_track_without_the_fast_path_is_a_solve(ipopt_planners):
    reach = ipopt_planners["tendon-3s"]
    goal = TipGoal((0.1, 0.05, 0.5))
    result = reach.track(goal, reach.robot.straight_config)
    assert result.success and result.solver == "ipopt"
    assert math.isfinite(result.solve_time)
