"""Reach planner: real IPOPT solves on the shipped models, checked with the numpy kinematics."""

from __future__ import annotations

import contextlib
import io
import json
import logging
import math
import threading

import numpy as np
import pytest

import planner
from oracles import feasible_mask, sample_configs, section_lengths
from planner.errors import InvalidInputError
from planner.reach import (
    Candidate,
    ReachOptions,
    ReachPlanner,
    ReachResult,
    ReachSolvers,
    ReachStatus,
    TipGoal,
    plan_reach,
)
from planner.safety import limit_violations
from service import cli

MULTI = ["octarm", "air-octor", "tendon-3s", "tendon-4c"]
TOL = 1e-4  # m, the reach tolerance every reachable target must meet


# ---------------------------------------------------------------------------
# helpers (numpy only; nothing from planner.reach)
# ---------------------------------------------------------------------------

_lengths = section_lengths
_feasible_mask = feasible_mask


def perturbed(model, rng, config, size=0.002):
    """``config`` with every section length moved by up to ``size`` m, still feasible."""
    lengths = _lengths(model, config)
    for _ in range(200):
        trial = lengths + rng.uniform(-size, size, size=lengths.shape)
        try:
            candidate = np.stack([planner.config_from_lengths(s, row) for s, row in zip(model.sections, trial)])
        except InvalidInputError:
            continue
        if _feasible_mask(model, candidate[None])[0]:
            return candidate
    raise AssertionError("no feasible perturbation found")


def assert_feasible(model, result: ReachResult):
    """Every field of a result is consistent and every limit holds (numpy check)."""
    config = result.config
    n, N = model.n_sections, model.n_cables
    assert config.shape == (n, 3)
    assert result.section_lengths.shape == (n, N) and result.cable_lengths.shape == (n, N)
    assert np.all(config[:, 1] >= 0)
    assert np.all(config[:, 2] > -np.pi) and np.all(config[:, 2] <= np.pi)
    assert np.all(config[config[:, 1] == 0, 2] == 0)
    lengths = _lengths(model, config)
    np.testing.assert_allclose(result.section_lengths, lengths, rtol=0, atol=1e-12)
    cables = planner.tangle(model, lengths)
    np.testing.assert_allclose(result.cable_lengths, cables, rtol=0, atol=1e-12)
    assert limit_violations(model, cables) == []
    assert _feasible_mask(model, config[None])[0]
    T = planner.tip_transform(model, config)
    np.testing.assert_allclose(result.tip_position, T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(result.tip_direction, T[:3, 2], atol=1e-12)


def min_slack(model, config):
    """Smallest distance (m) of any length or actuator length to its limit."""
    lengths = _lengths(model, config)
    cables = planner.tangle(model, lengths)
    slack = [np.min(lengths - model.length_min[:, None]), np.min(model.length_max[:, None] - lengths)]
    for j, sec in enumerate(model.sections):
        if sec.actuator_min is not None:
            slack.append(np.min(cables[j] - sec.actuator_min))
        if sec.actuator_max is not None:
            slack.append(np.min(sec.actuator_max - cables[j]))
    return min(slack)


@pytest.fixture
def planners(reach_planners):
    """One compiled planner per shipped model, shared by the whole run (conftest)."""
    return reach_planners


# ---------------------------------------------------------------------------
# goals and options
# ---------------------------------------------------------------------------


def test_tip_goal_normalises_direction_and_stores_floats():
    goal = TipGoal([0.1, 0, 0.5], direction=[0, 3, 4])
    assert goal.position == (0.1, 0.0, 0.5)
    assert goal.direction == pytest.approx((0.0, 0.6, 0.8))
    assert goal.position_tolerance == 1e-4
    assert TipGoal((0, 0, 1)).direction is None


@pytest.mark.parametrize(
    "kwargs",
    [
        {"position": (np.nan, 0, 0.3)},
        {"position": (np.inf, 0, 0.3)},
        {"position": (0, 0.3)},
        {"position": [[0, 0, 0.3]]},
        {"position": "up"},
        {"position": (0, 0, 0.3), "direction": (0, 0, 0)},
        {"position": (0, 0, 0.3), "direction": (0, np.nan, 1)},
        {"position": (0, 0, 0.3), "direction": (1, 0)},
        {"position": (0, 0, 0.3), "position_tolerance": 0},
        {"position": (0, 0, 0.3), "direction_tolerance": -1},
        {"position": (0, 0, 0.3), "direction_weight": np.inf},
    ],
)
def test_tip_goal_rejects_bad_input(kwargs):
    with pytest.raises(InvalidInputError):
        TipGoal(**kwargs)


def test_options_are_validated():
    model = planner.load_model("paper-section")
    with pytest.raises(InvalidInputError, match="known options"):
        ReachPlanner(model, bogus=1)
    for bad in ({"tol": 0}, {"max_iter": 0}, {"max_seeds": -1}, {"jit": "yes"}, {"time_budget": 0}):
        with pytest.raises(InvalidInputError):
            ReachOptions(**bad)
    with pytest.raises(InvalidInputError):
        ReachPlanner("octarm")


def test_status_constants_compare_as_strings():
    assert ReachStatus.SOLVED == "solved"
    assert ReachStatus.TIMEOUT == "timeout"
    assert {s.value for s in ReachStatus} == {"solved", "unreachable", "failed", "timeout"}


# ---------------------------------------------------------------------------
# reachable targets
# ---------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", MULTI)
def test_cold_solves_reach_random_targets(planners, name):
    model, reach = planner.load_model(name), planners[name]
    rng = np.random.default_rng(100 + MULTI.index(name))
    for config in sample_configs(model, rng, 25):
        target = planner.tip_position(model, config)
        result = reach.solve(TipGoal(target))
        assert result.status == ReachStatus.SOLVED, result.message
        assert result.position_error <= TOL
        assert np.linalg.norm(result.tip_position - target) == pytest.approx(result.position_error, abs=1e-15)
        assert result.direction_error is None
        assert result.iterations > 0 and result.attempts >= 1 and result.solve_time > 0
        assert_feasible(model, result)


@pytest.mark.slow
@pytest.mark.parametrize("name", MULTI)
def test_warm_solves_reach_random_targets(planners, name):
    model, reach = planner.load_model(name), planners[name]
    rng = np.random.default_rng(200 + MULTI.index(name))
    for config in sample_configs(model, rng, 20):
        start = perturbed(model, rng, config)
        result = reach.solve(TipGoal(planner.tip_position(model, config)), start)
        assert result.status == ReachStatus.SOLVED, result.message
        assert result.position_error <= TOL
        assert_feasible(model, result)


@pytest.mark.parametrize("name", MULTI)
def test_position_and_direction_goals(planners, name):
    model, reach = planner.load_model(name), planners[name]
    rng = np.random.default_rng(300 + MULTI.index(name))
    for config in sample_configs(model, rng, 12):
        T = planner.tip_transform(model, config)
        goal = TipGoal(T[:3, 3], direction=T[:3, 2])
        result = reach.solve(goal)
        assert result.status == ReachStatus.SOLVED, result.message
        assert result.position_error <= TOL
        assert result.direction_error <= goal.direction_tolerance
        tangent = result.tip_direction
        assert math.acos(min(1.0, float(tangent @ T[:3, 2]))) <= goal.direction_tolerance + 1e-9
        assert_feasible(model, result)


@pytest.mark.parametrize("z", [0.25, 0.27, 0.3, 0.335, 0.35])
def test_paper_section_on_axis_is_straight(planners, z):
    model = planner.load_model("paper-section")
    result = planners["paper-section"].solve(TipGoal((0.0, 0.0, z)))
    assert result.status == ReachStatus.SOLVED
    s, kappa, _ = result.config[0]
    assert s == pytest.approx(z, abs=1e-5)
    assert kappa * s < 1e-6
    assert_feasible(model, result)


def test_start_lengths_is_the_same_start(planners):
    model, reach = planner.load_model("tendon-4c"), planners["tendon-4c"]
    rng = np.random.default_rng(5)
    start, target = sample_configs(model, rng, 2)
    goal = TipGoal(planner.tip_position(model, target))
    a = reach.solve(goal, start)
    b = reach.solve(goal, start_lengths=_lengths(model, start))
    assert a.status == b.status == ReachStatus.SOLVED
    np.testing.assert_allclose(a.section_lengths, b.section_lengths, atol=1e-7)


@pytest.mark.slow
def test_plan_reach_convenience():
    model = planner.load_model("octarm")
    rng = np.random.default_rng(6)
    config = sample_configs(model, rng, 1)[0]
    result = plan_reach(model, TipGoal(planner.tip_position(model, config)))
    assert result.status == "solved"
    assert_feasible(model, result)


# ---------------------------------------------------------------------------
# redundancy: least motion from the start
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["octarm", "tendon-3s"])
def test_start_that_solves_the_goal_is_kept(planners, name):
    model, reach = planner.load_model(name), planners[name]
    rng = np.random.default_rng(7)
    for config in sample_configs(model, rng, 5):
        result = reach.solve(TipGoal(planner.tip_position(model, config)), config)
        assert result.status == ReachStatus.SOLVED
        assert result.iterations == 0
        np.testing.assert_allclose(result.section_lengths, _lengths(model, config), atol=1e-12)


@pytest.mark.parametrize("name", ["octarm", "tendon-3s"])
def test_redundant_solutions_follow_the_start(planners, name):
    """Two different solutions of one goal: a start near either one ends near that one."""
    model, reach = planner.load_model(name), planners[name]
    rng = np.random.default_rng(8)
    checked = 0
    for config in sample_configs(model, rng, 10):
        goal = TipGoal(planner.tip_position(model, config))
        other = reach.solve(goal)  # from the straight pose: usually another solution
        first, second = _lengths(model, config), other.section_lengths
        gap = np.abs(first - second).max()
        if gap < 0.01:
            continue
        checked += 1
        for near, far in ((first, second), (second, first)):
            near_config = config if near is first else other.config
            start = perturbed(model, rng, near_config, size=0.001)
            result = reach.solve(goal, start)
            assert result.status == ReachStatus.SOLVED
            moved = np.abs(result.section_lengths - near).max()
            assert moved < 0.25 * gap, (moved, gap)
            assert np.abs(result.section_lengths - far).max() > 0.5 * gap
    assert checked >= 3


# ---------------------------------------------------------------------------
# unreachable goals, failed solves, repair
# ---------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-section", *MULTI])
def test_unreachable_goal_gives_the_closest_feasible_point(planners, name):
    model, reach = planner.load_model(name), planners[name]
    longest = float(sum(s.length_max + s.connector for s in model.sections))
    rng = np.random.default_rng(9)
    samples = sample_configs(model, rng, 40000)
    tips = planner.tip_position(model, samples)
    for target in (np.array([0.2, -0.1, 1.3]) * longest, np.array([1.2, 0.5, 0.1]) * longest):
        assert np.linalg.norm(target) > longest  # beyond the longest reach
        result = reach.solve(TipGoal(target))
        assert result.status == ReachStatus.UNREACHABLE, result.message
        assert_feasible(model, result)
        assert min_slack(model, result.config) < 1e-6  # at the workspace edge: some limit is active
        brute = np.min(np.linalg.norm(tips - target, axis=1))
        assert result.position_error <= brute + 1e-4
        assert result.position_error == pytest.approx(np.linalg.norm(result.tip_position - target))


@pytest.mark.slow
@pytest.mark.parametrize("fast", [False, True])
def test_failed_solve_still_returns_a_feasible_configuration(fast):
    model = planner.load_model("tendon-3s")
    reach = ReachPlanner(model, max_iter=1, fast=fast, fast_max_iter=1, max_seeds=2, jit=False)
    result = reach.solve(TipGoal((0.15, -0.05, 0.45)))
    assert result.status == ReachStatus.FAILED
    # IPOPT from the start and two seeds, after the fast path from the same three and the best of those run on
    # (for 7 x fast_max_iter = 7 iterations: not enough here either)
    assert result.attempts == (7 if fast else 3)
    assert_feasible(model, result)


@pytest.mark.slow
def test_loose_solver_output_is_repaired(caplog):
    """With IPOPT allowed to relax the bounds, its answer breaks limits: the planner repairs it."""
    caplog.set_level(logging.INFO, logger="planner.reach")
    model = planner.load_model("air-octor")
    loose = ReachPlanner(
        model,
        margin=0.0,
        max_seeds=0,
        fast=False,  # the fast path keeps strictly inside by construction
        jit=False,
        ipopt_options={"bound_relax_factor": 0.05, "constr_viol_tol": 0.05, "honor_original_bounds": "no"},
    )
    result = loose.solve(TipGoal((0.3, 0.2, 1.2)))
    assert "repairing" in caplog.text
    assert result.status in (ReachStatus.UNREACHABLE, ReachStatus.FAILED)
    assert_feasible(model, result)
    assert min_slack(model, result.config) < 1e-3  # the repair stops near the limit, not at the start


# ---------------------------------------------------------------------------
# bad input and robustness
# ---------------------------------------------------------------------------


def test_a_goal_far_out_of_reach_in_metres_says_in_which_units_it_is_within_reach(planners):
    reach = planners["air-octor"]  # reach 1.13 m
    # centimetres: read in millimetres it is within reach too, so both are named (the old hint said only mm)
    with pytest.raises(InvalidInputError) as info:
        reach.solve(TipGoal((15.0, 10.0, 55.0)))
    assert str(info.value) == (
        "position: the goal is 57.88 m from the base, 51 times the robot's reach (1.13 m); it looks like centimetres "
        "or millimetres: in centimetres it is 0.5788 m from the base and in millimetres 0.05788 m, both within "
        "reach; give the goal in metres"
    )
    # millimetres: in centimetres it would be out of reach
    with pytest.raises(InvalidInputError) as info:
        reach.solve(TipGoal((250.0, -200.0, 620.0)))
    assert str(info.value) == (
        "position: the goal is 697.8 m from the base, 618 times the robot's reach (1.13 m); it looks like "
        "millimetres: in millimetres it is 0.6978 m from the base, within reach; in centimetres 6.978 m, out of "
        "reach; give the goal in metres"
    )
    # neither
    with pytest.raises(InvalidInputError) as info:
        reach.solve(TipGoal((0.0, 4000.0, 0.0)))
    assert str(info.value) == (
        "position: the goal is 4000 m from the base, 3540 times the robot's reach (1.13 m); in centimetres it would "
        "be 40 m from the base and in millimetres 4 m, neither within reach; give the goal in the robot's base "
        "frame, in metres"
    )
    assert reach.solve(TipGoal((0.25, -0.20, 0.62))).status == ReachStatus.SOLVED  # the goal in metres


def test_the_goal_unit_check_takes_a_reading_out_of_reach_when_it_is_proved_so():
    from planner.reach import check_goal_distance, check_goal_range

    # a reading within the reach sphere but proved outside the workspace (the planner's map) is out of reach
    with pytest.raises(InvalidInputError) as info:
        check_goal_range(TipGoal((15.0, 10.0, 55.0)), 1.13, within=lambda point: float(np.linalg.norm(point)) > 0.1)
    assert str(info.value).endswith(
        "it looks like centimetres: in centimetres it is 0.5788 m from the base, within reach; in millimetres "
        "0.05788 m, out of reach; give the goal in metres"
    )
    check_goal_distance(11.0, 1.13, name="position")  # within ten reaches: not refused


def test_bad_input_raises_and_the_planner_keeps_working(planners):
    model, reach = planner.load_model("air-octor"), planners["air-octor"]
    bad_goals = [(np.nan, 0, 0.5), (0, np.inf, 0.5), (0, 0.5), [[0, 0, 0.5]]]
    for goal in bad_goals:
        with pytest.raises(InvalidInputError):
            reach.solve(TipGoal(goal))
    with pytest.raises(InvalidInputError, match=r"goal: expected a planner\.TipGoal"):
        reach.solve((0.1, 0.0, 0.6))  # a bare array is not a goal
    with pytest.raises(InvalidInputError, match="times the robot's reach"):
        reach.solve(TipGoal((1e9, 0, 0)))
    # a goal typed in millimetres: 840 m for a robot of about 1 m
    with pytest.raises(
        InvalidInputError, match=r"it looks like millimetres: in millimetres it is 0\.84 m from the base"
    ):
        reach.solve(TipGoal((0.0, 0.0, 840.0)))
    with pytest.raises(InvalidInputError):
        reach.solve(TipGoal((0, 0, 0.5), direction=(0, 0, 0)))
    straight = model.straight_config()
    bad_starts = [
        {"start": straight[:1]},
        {"start": np.full((2, 3), np.nan)},
        {"start": [[0.3, -1.0, 0.0], [0.3, 0.0, 0.0]]},
        {"start": [[0.6, 0.0, 0.0], [0.3, 0.0, 0.0]]},  # longer than length_max
        {"start": straight, "start_lengths": _lengths(model, straight)},
        {"start_lengths": np.ones((2, 2))},
    ]
    for kwargs in bad_starts:
        with pytest.raises(InvalidInputError):
            reach.solve(TipGoal((0.1, 0.0, 0.6)), **kwargs)
    rng = np.random.default_rng(10)
    config = sample_configs(model, rng, 1)[0]
    result = reach.solve(TipGoal(planner.tip_position(model, config)))
    assert result.status == ReachStatus.SOLVED
    assert_feasible(model, result)


@pytest.mark.slow
def test_two_threads_asking_for_a_new_layout_get_one_solver_built_once():
    """Two threads that ask the solver set for the same new obstacle layout at the same instant get the same
    solver object, and it is built once."""
    robot = planner.load_robot("paper-section")
    solvers = ReachSolvers(robot, ReachOptions(jit=False, fast=False))
    environment = planner.Environment([planner.Sphere((0.1, 0.0, 0.2), 0.02), planner.Box((0.3, 0, 0.1), (0.02,) * 3)])
    builds = solvers.builds
    barrier = threading.Barrier(2)
    found = [None, None]

    def ask(i):
        barrier.wait()
        found[i] = solvers.solver_for(environment)

    threads = [threading.Thread(target=ask, args=(i,)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    (first, slots), (second, other_slots) = found
    assert first is not None and first is second and slots == other_slots
    assert solvers.builds == builds + 1
    assert solvers[slots] is first
    assert solvers.solver_for(environment)[0] is first and solvers.builds == builds + 1


def test_compiled_and_interpreted_solvers_agree(planners):
    model = planner.load_model("octarm")
    vm = ReachPlanner(model, jit=False, environment=planner.Environment.none())
    rng = np.random.default_rng(11)
    for config in sample_configs(model, rng, 3):
        goal = TipGoal(planner.tip_position(model, config))
        a, b = planners["octarm"].solve(goal), vm.solve(goal)
        assert a.status == b.status == ReachStatus.SOLVED
        np.testing.assert_allclose(a.section_lengths, b.section_lengths, atol=1e-6)


@pytest.mark.slow
def test_missing_compiler_falls_back_to_the_virtual_machine(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    model = planner.load_model("paper-section")
    caplog.set_level(logging.WARNING, logger="planner")
    reach = ReachPlanner(model, jit=True, table_size=123)
    assert "could not compile" in caplog.text
    result = reach.solve(TipGoal((0.0, 0.0, 0.3)))
    assert result.status == ReachStatus.SOLVED
    caplog.clear()
    ReachPlanner(model, jit=None, table_size=124)  # automatic: no compiler, no warning
    assert "could not compile" not in caplog.text


def test_results_are_read_only(planners):
    result = planners["octarm"].solve(TipGoal((0.2, 0.1, 0.9)))
    with pytest.raises(ValueError):
        result.config[0, 0] = 1.0


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------


def _run_cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.slow
def test_cli_reach_solved_and_unreachable():
    model = planner.load_model("octarm")
    config = sample_configs(model, np.random.default_rng(12), 1)[0]
    x, y, z = planner.tip_position(model, config)
    code, out, _ = _run_cli(["reach", "--model", "octarm", "--x", str(x), "--y", str(y), "--z", str(z), "--json"])
    assert code == 0
    payload = json.loads(out)
    assert payload["status"] == "solved"
    assert payload["position_error"] <= TOL
    assert np.array(payload["config"]).shape == (3, 3)
    code, out, _ = _run_cli(["reach", "--model", "octarm", "--x", "0", "--y", "0", "--z", "5"])
    assert code == 1
    assert "unreachable" in out


@pytest.mark.slow
def test_cli_reach_names_the_solver_that_answered():
    """The text says which solver produced the answer (the iterations are those of every solve), the JSON too."""
    for goal, solver, words in (
        (("0.2", "0.1", "0.9"), "fast", "answered by the fast path"),
        (("0", "0", "5"), "ipopt", "answered by IPOPT"),  # out of reach: IPOPT decides what the fast path cannot
    ):
        argv = ["reach", "--model", "octarm", "--x", goal[0], "--y", goal[1], "--z", goal[2]]
        _, out, _ = _run_cli([*argv, "--json"])
        payload = json.loads(out)
        assert payload["solver"] == solver
        _, text, _ = _run_cli(argv)
        line = text.splitlines()[-1]
        assert line.startswith("solve time:") and line.endswith(f" ms ({payload['iterations']} iterations, {words})")
        assert "IPOPT iterations" not in text


def test_cli_reach_with_direction_and_start():
    code, out, _ = _run_cli(
        [
            "reach",
            "--model",
            "paper-section",
            "--x",
            "0",
            "--y",
            "0",
            "--z",
            "0.3",
            "--direction",
            "0",
            "0",
            "1",
            "--start-config",
            "0.28",
            "0",
            "0",
        ]
    )
    assert code == 0
    assert "solved" in out


def test_cli_reach_bad_input_exits_2():
    code, _, err = _run_cli(["reach", "--model", "octarm", "--x", "nan", "--y", "0", "--z", "0.5"])
    assert code == 2
    assert "error" in err
    code, _, err = _run_cli(
        ["reach", "--model", "octarm", "--x", "0", "--y", "0", "--z", "0.5", "--direction", "0", "0", "0"]
    )
    assert code == 2
    one_section_only = ["--start-config", "0.3", "0", "0"]
    code, _, err = _run_cli(["reach", "--model", "octarm", "--x", "0", "--y", "0", "--z", "0.5", *one_section_only])
    assert code == 2


@pytest.mark.parametrize("name", ["octarm", "air-octor", "tendon-4c"])
def test_a_solver_answer_that_is_not_finite_is_never_a_candidate(name):
    """The numpy check of an answer refuses NaN and infinity anywhere in it (the limit comparisons alone would
    pass NaN: every comparison with it is false), and checks a finite answer's tip against the matrices."""
    robot = planner.load_robot(name)
    rng = np.random.default_rng(3)
    config = sample_configs(robot, rng, 1)[0]
    goal = TipGoal(planner.tip_position(robot, config))
    found = Candidate.evaluate(robot, config, goal, True)
    assert found is not None and found.reached
    T = planner.tip_transform(robot, config)
    np.testing.assert_allclose(found.tip_position, T[:3, 3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(found.tip_direction, T[:3, 2], rtol=0, atol=1e-12)
    for j in range(robot.n_sections):
        for k in range(3):
            for bad in (math.nan, math.inf, -math.inf):
                broken = config.copy()
                broken[j, k] = bad
                with np.errstate(all="ignore"):
                    assert Candidate.evaluate(robot, broken, goal, True) is None, (j, k, bad)
