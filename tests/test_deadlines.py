"""Deadlines: every planning call abandons its work at its deadline and answers "timeout", inside every limit.

Real IPOPT runs (a hard reach goal among seeded random obstacles, a whole-arm grasp on the three-section
model), no mocks. Timing bounds are generous on purpose (CI machines are loaded): an abandoned call must
return within :data:`SLACK` of its deadline, which is far below what the abandoned work would take.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pytest

import planner
from oracles import environment_clearance_oracle, feasible_mask, random_environment, sample_configs
from planner import GraspStatus, ReachStatus, TipGoal, nlp
from planner.errors import InvalidInputError
from planner.roadmap import clear_route

#: How late (s) an abandoned call may return after its deadline.
SLACK = 0.1
#: A deadline this far off (s) never passes during a test.
GENEROUS = 120.0
#: The hard reach case: a seeded random environment of 16 obstacles (the straight start keeps clear of it) and
#: the tip of the 7th seeded random feasible shape as goal; without a deadline it takes over a second (the
#: uncompiled environment NLP, about 20 ms per IPOPT iteration, from several seeds).
HARD_SEED, HARD_GOAL = 0, 6
#: The route case: a seeded random environment of 20 obstacles and two shapes clear of it.
SEED_ROUTE = 20061215


@pytest.fixture(scope="module")
def air_octor():
    robot = planner.load_robot("air-octor")
    return robot, planner.load_model("air-octor"), planner.ReachPlanner(robot)


@pytest.fixture(scope="module")
def hard(air_octor):
    """(environment, goal) of the hard case; the planner's solver for its obstacle slots is built here."""
    robot, model, reach = air_octor
    rng = np.random.default_rng(HARD_SEED)
    env = random_environment(rng, robot, 16)
    goal = TipGoal(planner.tip_position(model, sample_configs(model, rng, 8)[HARD_GOAL]))
    reach.solver_for(planner.clearance.near_environment(robot, env))
    return env, goal


def _assert_inside_limits(robot, model, result):
    """Every array finite, the shape inside every limit (the numpy gate and the oracle's comparisons)."""
    for array in (result.config, result.section_lengths, result.cable_lengths):
        assert np.all(np.isfinite(array))
    assert planner.limit_violations(robot, result.cable_lengths) == []
    assert feasible_mask(model, np.asarray(result.config)[None])[0]


def _late(deadline: float) -> float:
    return time.monotonic() - deadline


# ---------------------------------------------------------------------------
# the IPOPT runs themselves
# ---------------------------------------------------------------------------


@pytest.mark.timing
@pytest.mark.slow
def test_a_compiled_ipopt_run_is_stopped_between_its_iterations():
    """The iteration callback works in the solver compiled to a shared library: deadlines within a run stop it
    part way (fewer iterations than the whole run, at the point it reached), a past one before it starts, and
    a generous one changes nothing."""
    robot = planner.load_robot("tendon-3s")
    v = nlp.shape_variables(robot)
    target = ca.SX.sym("target", 3)
    position, _ = nlp.tip_pose(v)
    problem = nlp.ShapeProblem(v, target, ca.sumsqr(position - target) / robot.reach**2, nlp.limits(v, margin=1e-9))
    # a tolerance no run meets: IPOPT iterates until it stalls, long enough to be stopped part way
    solver = nlp.ShapeSolver(problem, nlp.ipopt_options(tol=1e-300, max_iter=400, extra={"acceptable_iter": 0}))
    if nlp.find_compiler() is not None:
        assert solver.compiled
    z0 = v.to_z(robot.straight_config)
    params = np.array([0.2, 0.1, 0.45])
    t0 = time.perf_counter()
    whole = solver.solve(z0, params)
    duration = time.perf_counter() - t0
    assert whole.status != nlp.STOPPED and whole.iterations > 5
    past = solver.solve(z0, params, deadline=time.monotonic() - 1.0)
    assert past.stopped and past.iterations == 0 and np.array_equal(past.z, z0)
    part_way = []
    for fraction in (0.2, 0.4, 0.6, 0.8) * 3:
        outcome = solver.solve(z0, params, deadline=time.monotonic() + fraction * duration)
        if outcome.stopped and 0 < outcome.iterations < whole.iterations:
            part_way.append(outcome)
    assert part_way, "no run was stopped part way"
    assert all(np.all(np.isfinite(o.z)) and not o.converged for o in part_way)
    again = solver.solve(z0, params, deadline=time.monotonic() + GENEROUS)
    assert again.iterations == whole.iterations and np.array_equal(again.z, whole.z)


# ---------------------------------------------------------------------------
# reach
# ---------------------------------------------------------------------------


@pytest.mark.timing
@pytest.mark.slow
def test_a_deadline_shorter_than_one_solve_is_answered_timeout_within_the_slack(air_octor, hard):
    robot, model, reach = air_octor
    env, goal = hard
    for budget in (0.005, 0.03, 0.1):
        deadline = time.monotonic() + budget
        result = reach.solve(goal, environment=env, deadline=deadline)
        assert _late(deadline) < SLACK, (budget, _late(deadline))
        assert result.status == ReachStatus.TIMEOUT, result.message
        assert result.message.startswith("abandoned: the deadline passed")
        _assert_inside_limits(robot, model, result)
        # the straight start keeps clear, so the best shape seen does too
        assert result.clearance >= 0.0 and environment_clearance_oracle(model, env, result.config) >= -1e-9
        assert result.position_error > goal.position_tolerance


def test_a_past_deadline_is_answered_at_once_after_the_input_is_checked(air_octor):
    robot, model, reach = air_octor
    goal = TipGoal((0.3, -0.2, 0.6))
    rng = np.random.default_rng(3)
    mount = planner.Environment()
    start = next(c for c in sample_configs(model, rng, 50) if environment_clearance_oracle(model, mount, c) > 1e-3)
    for kwargs in ({}, {"start": start}):
        result = reach.solve(goal, deadline=time.monotonic() - 1.0, **kwargs)
        assert result.status == ReachStatus.TIMEOUT and result.attempts == 0 and result.iterations == 0
        np.testing.assert_allclose(result.config, kwargs.get("start", robot.straight_config), atol=1e-12)
        _assert_inside_limits(robot, model, result)
        tracked = reach.track(goal, result, deadline=time.monotonic() - 1.0)
        assert tracked.status == ReachStatus.TIMEOUT and tracked.attempts == 0
    with pytest.raises(InvalidInputError, match="position"):
        reach.solve(TipGoal((0.0, 0.0, 840.0)), deadline=time.monotonic() - 1.0)
    with pytest.raises(InvalidInputError, match="start"):
        reach.solve(goal, start=[[0.3, -1.0, 0.0], [0.3, 0.0, 0.0]], deadline=time.monotonic() - 1.0)
    for bad in ("soon", float("nan"), True):
        with pytest.raises(InvalidInputError, match="deadline"):
            reach.solve(goal, deadline=bad)
    # a start that already reaches the goal has nothing left to abandon
    reached = reach.solve(TipGoal(planner.tip_position(model, start)), start, deadline=time.monotonic() - 1.0)
    assert reached.status == ReachStatus.SOLVED and reached.attempts == 0


@pytest.mark.slow
def test_a_generous_deadline_changes_nothing(air_octor, hard):
    _, model, reach = air_octor
    env, hard_goal = hard
    rng = np.random.default_rng(11)
    goals = [TipGoal(planner.tip_position(model, c)) for c in sample_configs(model, rng, 2)]
    goals.append(TipGoal((0.3, 0.1, 0.9), direction=(1.0, 0.0, 0.0)))
    cases = [(g, None) for g in goals] + [(goals[0], env), (hard_goal, env)]
    for goal, environment in cases:
        free = reach.solve(goal, environment=environment)
        timed = reach.solve(goal, environment=environment, deadline=time.monotonic() + GENEROUS)
        assert timed.status == free.status != ReachStatus.TIMEOUT
        assert np.array_equal(timed.config, free.config)
        assert (timed.attempts, timed.iterations, timed.solver) == (free.attempts, free.iterations, free.solver)


@pytest.mark.slow
def test_the_time_budget_is_the_deadline_of_a_call_given_none():
    robot, model = planner.load_robot("tendon-3s"), planner.load_model("tendon-3s")
    reach = planner.ReachPlanner(robot, jit=False, time_budget=1e-9)  # spent before the first solve
    goal = TipGoal((0.15, -0.05, 0.45))
    result = reach.solve(goal)
    assert result.status == ReachStatus.TIMEOUT and result.attempts == 0
    _assert_inside_limits(robot, model, result)
    given = reach.solve(goal, deadline=time.monotonic() + GENEROUS)  # a deadline given overrides the budget
    assert given.status == ReachStatus.SOLVED


# ---------------------------------------------------------------------------
# motions and routes
# ---------------------------------------------------------------------------


@pytest.mark.timing
@pytest.mark.slow
def test_motion_plans_pass_the_deadline_to_every_solve(air_octor, hard):
    robot, model, reach = air_octor
    env, goal = hard
    motion = planner.MotionPlanner(robot, rate_hz=100.0, reach=reach)
    easy = TipGoal((0.3, 0.1, 0.8))
    deadline = time.monotonic() + 0.05
    plan = motion.plan(None, [easy, goal], environment=env, deadline=deadline, allow_partial=True)
    assert _late(deadline) < SLACK
    assert plan.status == ReachStatus.TIMEOUT and plan.trajectory is None and plan.reached == 0
    assert [r.status for r in plan.reaches] == [ReachStatus.SOLVED, ReachStatus.TIMEOUT]
    assert "abandoned" in plan.message and "goals[1]" in plan.message
    for result in plan.reaches:
        _assert_inside_limits(robot, model, result)
    past = motion.plan(None, [easy], deadline=time.monotonic() - 1.0)
    assert past.status == ReachStatus.TIMEOUT and past.trajectory is None and past.reaches[0].attempts == 0
    free = motion.plan(None, [easy])
    timed = motion.plan(None, [easy], deadline=time.monotonic() + GENEROUS)
    assert timed.status == free.status == ReachStatus.SOLVED
    np.testing.assert_array_equal(timed.trajectory.cable_lengths, free.trajectory.cable_lengths)
    with pytest.raises(InvalidInputError, match="deadline"):
        motion.plan(None, [easy], deadline="tomorrow")


@pytest.mark.timing
@pytest.mark.slow
def test_a_route_search_is_abandoned_at_its_deadline():
    robot = planner.load_robot("air-octor")
    rng = np.random.default_rng(SEED_ROUTE)
    env = random_environment(rng, robot, 20)
    configs = sample_configs(planner.load_model("air-octor"), rng, 400)
    clear = configs[planner.clearance.least_clearances(robot, env, configs) >= 0.0]
    a, b = planner.section_lengths_from_configs(robot, clear[:2])
    assert clear_route(robot, env, a, b, deadline=time.monotonic() - 1.0).status == ReachStatus.TIMEOUT
    deadline = time.monotonic() + 0.02  # checking the roadmap's 600 shapes against 20 obstacles takes longer
    route = clear_route(robot, env, a, b, deadline=deadline)
    assert _late(deadline) < SLACK and route.status == ReachStatus.TIMEOUT and route.shapes == ()
    free = clear_route(robot, env, a, b)
    timed = clear_route(robot, env, a, b, deadline=time.monotonic() + GENEROUS)
    assert timed.status == free.status and len(timed.shapes) == len(free.shapes)
    assert all(np.array_equal(x, y) for x, y in zip(timed.shapes, free.shapes))


# ---------------------------------------------------------------------------
# grasp
# ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grasp():
    """The tendon-3s grasp of docs/grasp.md (one IPOPT run of its NLP takes about 0.3 s); its NLP is built here."""
    robot = planner.load_robot("tendon-3s")
    planner_ = planner.GraspPlanner(robot)
    goal = planner.GraspGoal(center=[0.0364, 0.0434, 0.21], axis=[-0.766, 0.643, 0.0], radius=0.0345)
    free = planner_.solve(goal)
    assert free.status == GraspStatus.GRASPED
    return robot, planner_, goal, free


@pytest.mark.timing
@pytest.mark.slow
def test_a_grasp_is_abandoned_at_its_deadline(grasp):
    robot, planner_, goal, free = grasp
    model = planner.load_model("tendon-3s")
    deadline = time.monotonic() + 0.03
    result = planner_.solve(goal, deadline=deadline)
    assert _late(deadline) < SLACK
    assert result.status == GraspStatus.TIMEOUT and result.approach is None, result.reason
    assert result.reason.startswith("abandoned")
    for array in (result.config, result.section_lengths, result.cable_lengths):
        assert np.all(np.isfinite(array))
    assert planner.limit_violations(robot, result.cable_lengths) == []
    assert feasible_mask(model, np.asarray(result.config)[None])[0]
    assert result.clearance >= -1e-6  # the best wrap seen, or the start: never into the object
    past = planner_.solve(goal, deadline=time.monotonic() - 1.0)
    assert past.status == GraspStatus.TIMEOUT and past.wrap_angle == 0.0
    np.testing.assert_allclose(past.config, robot.straight_config, atol=1e-12)
    timed = planner_.solve(goal, deadline=time.monotonic() + GENEROUS)
    assert timed.status == free.status and timed.wrap_angle == free.wrap_angle
    assert np.array_equal(timed.config, free.config)
    with pytest.raises(InvalidInputError, match="deadline"):
        planner_.solve(goal, deadline=float("inf"))
