"""Models of one layout share the generated code: every model number is a parameter of the NLPs.

A second robot of the same design (every length, radius, angle, guide count, connector and travel limit
changed, the layout kept) must generate byte-identical C source for the IPOPT NLP and the fast path -- so
that a library compiled for one serves the other -- and each must still solve its own problems: the tip of
every answer is the goal by the planner's own kinematics, and every limit of *that* robot holds.
"""

from __future__ import annotations

import ctypes
import dataclasses
import subprocess

import casadi as ca
import numpy as np
import pytest
from conftest import ALL_MODELS

import planner
from oracles import feasible_mask, sample_configs
from planner import ReachPlanner, ReachStatus, TipGoal, limit_violations, nlp
from planner.grasp import grasp_problem
from planner.reach import ReachOptions, fast_parameters, reach_least_squares, reach_parameters, reach_problem


def same_design(model: planner.RobotModel, factor: float = 1.07) -> planner.RobotModel:
    """``model`` with every number of every section changed and its layout kept."""
    sections = []
    for sec in model.sections:
        scaled = {}
        for key, extra in (("actuator_min", 1.0), ("actuator_max", 1.02), ("trunk_radius", 1.01)):
            value = getattr(sec, key)
            scaled[key] = None if value is None else value * factor * extra
        sections.append(
            dataclasses.replace(
                sec,
                length_min=sec.length_min * factor,
                length_max=sec.length_max * factor * 1.01,
                radius=sec.radius * factor * 1.01,
                cable_angles=tuple(a + 0.15 for a in sec.cable_angles),
                guides=None if sec.guides is None else sec.guides + 1,
                connector=sec.connector * 0.9,  # (longer would cut grasp connector samples anew)
                velocity_max=sec.velocity_max * 1.1,
                **scaled,
            )
        )
    return dataclasses.replace(model, name=f"{model.name}-b", sections=tuple(sections))


@pytest.fixture(scope="module")
def pairs() -> dict:
    """Per shipped model: the robot and a robot of the same design with other numbers."""
    out = {}
    for name in ALL_MODELS:
        model = planner.load_model(name)
        out[name] = (planner.Robot(model), planner.Robot(same_design(model)))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL_MODELS)
def test_the_same_layout_with_other_numbers_generates_the_same_code(pairs, name):
    a, b = pairs[name]
    assert nlp.layout_of(a) == nlp.layout_of(b)
    va, vb = nlp.shape_variables(a), nlp.shape_variables(b)
    assert va.model_values.shape == vb.model_values.shape
    # every number differs (but connectors of length 0 and the travel scaling, 0 and 1, of sections without
    # travel limits) ...
    same = va.model_values == vb.model_values
    assert np.isin(va.model_values[same], (0.0, 1.0)).all()
    options = ReachOptions()
    # ... and the code does not
    assert nlp.nlp_source(reach_problem(a, options)) == nlp.nlp_source(reach_problem(b, options))
    fast_a, fast_b = reach_least_squares(a, options), reach_least_squares(b, options)
    assert nlp.fast_sources(fast_a) == nlp.fast_sources(fast_b)
    # the bounds the fast path takes as parameters are numbers of each robot
    assert not np.array_equal(nlp.bound_values(fast_a), nlp.bound_values(fast_b))


@pytest.mark.slow
def test_the_environment_and_grasp_nlps_of_one_layout_are_the_same_code_too(pairs):
    a, b = pairs["tendon-3s"]
    options = ReachOptions()
    slots = (1, 1)  # both kinds of obstacle rows, and the mount's
    assert nlp.nlp_source(reach_problem(a, options, slots)) == nlp.nlp_source(reach_problem(b, options, slots))
    wrap = (a.n_sections - 1,)
    ga = grasp_problem(a, wrap, 2 * np.pi, self_clear=False)
    gb = grasp_problem(b, wrap, 2 * np.pi, self_clear=False)
    assert nlp.nlp_source(ga) == nlp.nlp_source(gb)


@pytest.mark.parametrize("name", ALL_MODELS)
def test_the_nlp_function_the_key_is_made_of_is_the_one_ipopt_is_built_around(robots, name):
    """A planner whose library is cached keys it by ``nlp_oracle`` without building IPOPT's solver: it must be,
    byte for byte, the oracle of the solver the planner runs (options and all), for every kind of NLP."""
    robot, options = robots[name], ReachOptions()
    problems = [reach_problem(robot, options), reach_problem(robot, options, (1, 1))]
    if robot.n_sections > 1:
        problems.append(grasp_problem(robot, (robot.n_sections - 1,), 2 * np.pi, self_clear=False))
    opts = {"expand": True, "print_time": False, "calc_lam_p": False, "ipopt": nlp.ipopt_options()}
    for problem in problems:
        built = ca.nlpsol("run", "ipopt", problem.nlp(), opts)
        assert nlp.nlp_oracle(problem).serialize() == built.oracle().serialize()


@pytest.mark.slow
def test_the_cache_keys_the_code_by_what_it_is_generated_from_equal_exactly_when_the_code_is(pairs):
    """The compiled-code cache keys a library by the serialized functions its code is generated from (so that
    a planner that finds its library does not generate the code): over NLPs and fast paths of one layout and
    of other layouts, two of them have the same identity exactly when they generate the same C code."""
    (a, b), (c, _) = pairs["tendon-3s"], pairs["octarm"]
    options = ReachOptions()
    problems = [reach_problem(a, options), reach_problem(b, options), reach_problem(a, options, (1, 0))]
    problems += [reach_problem(c, options), grasp_problem(a, (2,), 2 * np.pi, self_clear=False)]
    identities = [nlp.nlp_identity(p) for p in problems]
    sources = [nlp.nlp_source(p) for p in problems]
    fast = [reach_least_squares(r, options) for r in (a, b, c)]
    identities += [nlp.fast_identity(p) for p in fast]
    sources += [nlp.fast_sources(p) for p in fast]
    for i in range(len(sources)):
        for j in range(len(sources)):
            assert (identities[i] == identities[j]) == (sources[i] == sources[j]), (i, j)
    assert identities[0] == identities[1] and identities[0] != identities[2] != identities[3]


def test_what_changes_the_structure_changes_the_layout():
    model = planner.load_model("tendon-3s")
    layout = nlp.layout_of(planner.Robot(model))
    one_sided = dataclasses.replace(model.sections[1], actuator_max=None)
    fewer = dataclasses.replace(model, sections=(model.sections[0], one_sided, model.sections[2]))
    other = nlp.layout_of(planner.Robot(fewer))
    assert other != layout and other.name != layout.name
    # the values of one layout are refused for another
    symbols = nlp.ModelParameters.of(layout)
    with pytest.raises(ValueError, match="layout"):
        symbols.values(planner.Robot(fewer))


def _check_answer(robot, goal: TipGoal, result) -> None:
    assert result.status == ReachStatus.SOLVED, result.message
    T = planner.tip_transform(robot, result.config)
    assert np.linalg.norm(T[:3, 3] - goal.position) <= goal.position_tolerance
    assert np.linalg.norm(planner.tip_position(robot, result.config) - goal.position) <= goal.position_tolerance
    if goal.direction is not None:
        angle = np.arccos(np.clip(T[:3, 2] @ goal.direction, -1.0, 1.0))
        assert angle <= goal.direction_tolerance
    assert limit_violations(robot, result.cable_lengths) == []
    assert feasible_mask(robot, result.config[None])[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tendon-3s", "octarm"])
def test_each_robot_of_one_layout_solves_its_own_goals(pairs, name):
    """Compiled fast path and compiled IPOPT, for the shipped robot and for the other one of its layout: their
    goals are reached by their own kinematics, inside their own limits (which differ)."""
    for robot in pairs[name]:
        fast = ReachPlanner(robot, environment=planner.Environment.none())
        ipopt = ReachPlanner(robot, environment=planner.Environment.none(), fast=False)
        assert fast._solvers[None].compiled and fast._fast.compiled and ipopt._solvers[None].compiled
        configs = sample_configs(robot, np.random.default_rng(11), 8)
        T = planner.tip_transform(robot, configs)
        answered_fast = 0
        for i in range(len(configs)):
            goal = TipGoal(T[i, :3, 3], direction=T[i, :3, 2] if i % 2 else None)
            a, b = fast.solve(goal), ipopt.solve(goal)
            _check_answer(robot, goal, a)
            _check_answer(robot, goal, b)
            assert b.solver == "ipopt"
            answered_fast += a.solver == "fast"
        assert answered_fast >= len(configs) - 1


def _compile(tmp_path, sources: dict, name: str) -> str:
    """Compile C ``sources`` (file name -> text) into one shared library; its path."""
    compiler = nlp.find_compiler()
    objects = []
    for file, text in sources.items():
        (tmp_path / file).write_text(text, encoding="utf-8")
        objects.append(str(tmp_path / (file[:-2] + ".o")))
        subprocess.run([compiler, "-O0", "-fPIC", "-c", str(tmp_path / file), "-o", objects[-1]], check=True)
    lib = str(tmp_path / f"{name}.so")
    subprocess.run([compiler, "-shared", *objects, "-o", lib, "-lm"], check=True)
    return lib


@pytest.mark.slow
@pytest.mark.skipif(nlp.find_compiler() is None, reason="no C compiler")
def test_a_library_compiled_for_one_robot_solves_the_others_goals(pairs, tmp_path):
    """The IPOPT NLP and the fast path compiled from the shipped robot's code, called with the numbers of the
    other robot of its layout (its parameters and bounds): its goals are reached inside its limits."""
    a, b = pairs["tendon-3s"]
    options = ReachOptions()
    ipopt_lib = _compile(tmp_path, {"shape_nlp.c": nlp.nlp_source(reach_problem(a, options))}, "shape_nlp")
    fast_main, fast_newton = nlp.fast_sources(reach_least_squares(a, options))
    fast_lib = ctypes.CDLL(_compile(tmp_path, {"fast_main.c": fast_main, "fast_newton.c": fast_newton}, "fast"))
    solver = ca.nlpsol("borrowed", "ipopt", ipopt_lib, {"ipopt": nlp.ipopt_options(), "print_time": False})
    problem, least_squares = reach_problem(b, options), reach_least_squares(b, options)
    v = problem.variables
    bounds = {
        "lbx": v.lbx,
        "ubx": v.ubx,
        "lbg": np.array(problem.constraints.lower),
        "ubg": np.array(problem.constraints.upper),
    }
    dp = ctypes.POINTER(ctypes.c_double)
    z0 = v.to_z(b.straight_config)
    configs = sample_configs(b, np.random.default_rng(12), 6)
    for T in planner.tip_transform(b, configs):
        goal = TipGoal(T[:3, 3])
        params = reach_parameters(goal, b.straight_lengths)
        out = solver(x0=z0, p=v.with_model(params), **bounds)
        assert solver.stats()["return_status"] in nlp.CONVERGED
        answers = [v.to_config(np.asarray(out["x"]).ravel())]
        full = np.concatenate(
            [v.with_model(fast_parameters(goal, b.straight_lengths)), nlp.bound_values(least_squares)]
        )
        state0 = np.concatenate([z0, [nlp.MU_COLD, 1e-6, 0.0]])
        state = np.empty_like(state0)
        k = fast_lib.fast_solve(*(x.ctypes.data_as(dp) for x in (state0, full, state)), 60, 0)
        assert k > 0 and state[-1] == 1  # reached
        answers.append(v.to_config(state[: len(z0)]))
        for config in answers:
            assert np.linalg.norm(planner.tip_position(b, config) - goal.position) <= goal.position_tolerance
            cables = planner.tangle(b, planner.section_lengths_from_configs(b, config))
            assert limit_violations(b, cables) == []
            assert feasible_mask(b, config[None])[0]
