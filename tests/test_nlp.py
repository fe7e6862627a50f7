"""The composable NLP terms: a new problem is assembled in a few lines from the same blocks as reach."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import planner
from oracles import feasible_mask, sample_configs
from planner import nlp


@pytest.mark.parametrize("name", ["air-octor", "tendon-3s"])
def test_a_tip_direction_cone_is_a_few_lines_on_top_of_the_builders(robots, name):
    """Reach a position while keeping the tip tangent within a cone about a given axis.

    Nothing in planner.reach is touched: the variables, the limits and the pose come from the builders.
    """
    robot = robots[name]
    v = nlp.shape_variables(robot)
    p = ca.SX.sym("p", 3)
    position, tangent = nlp.tip_pose(v)
    axis, half_angle = np.array([0.0, 0.0, 1.0]), np.radians(30.0)
    cone = nlp.Constraints.rows([("cone", ca.dot(tangent, axis), np.cos(half_angle), np.inf)])
    objective = ca.sumsqr(position - p) / robot.reach**2
    problem = nlp.ShapeProblem(v, p, objective, nlp.limits(v, 1e-9) + cone)
    solver = nlp.ShapeSolver(problem, nlp.ipopt_options(), jit=False)

    rng = np.random.default_rng(3)
    inside = outside = 0
    for config in sample_configs(robot, rng, 400):
        T = planner.tip_transform(robot, config)
        within = T[2, 2] >= np.cos(half_angle) + 0.02
        if (within and inside == 4) or (not within and outside == 4):
            continue
        start = config * [1.0, 0.5, 1.0]  # half the generating bend: one start, no seed table
        outcome = solver.solve(v.to_z(start), T[:3, 3])
        assert outcome.converged, outcome.status
        got = v.to_config(outcome.z)
        tip = planner.tip_transform(robot, got)
        assert tip[2, 2] >= np.cos(half_angle) - 1e-9  # inside the cone, whatever the goal
        assert feasible_mask(robot, got[None])[0]  # every limit, judged independently
        if within:  # a goal reachable inside the cone is reached
            inside += 1
            assert np.linalg.norm(tip[:3, 3] - T[:3, 3]) < 1e-5
        else:
            outside += 1
        if inside == outside == 4:
            break
    assert inside == outside == 4


def test_blocks_name_their_rows_and_bounds_are_tightened(robots):
    robot = robots["tendon-3s"]
    v = nlp.shape_variables(robot)
    box, travel, bend = nlp.length_box(v, 1e-6), nlp.actuator_travel(v, 1e-6), nlp.bend_limit(v)
    assert len(box) == robot.n_sections * robot.n_cables
    assert len(travel) == 2 * robot.n_cables  # sections 2 and 3 have travel limits
    assert box.names[0] == "section 1 length 1" and travel.names[0] == "section 2 actuator 1"
    width = robot.sections[0].length_max - robot.sections[0].length_min
    assert box.lower[0] == pytest.approx(1e-6 / width) and box.upper[0] == pytest.approx(1 - 1e-6 / width)
    assert len(nlp.limits(v, 1e-6)) == len(box) + len(travel) + len(bend)
    # the symbolic lengths equal the numpy ones
    config = sample_configs(robot, np.random.default_rng(4), 1)[0]
    # (over the model's parameters too: every number of the model is one)
    f = ca.Function("lengths", [v.z, v.parameters], [ca.vertcat(*[length for sec in v.lengths for length in sec])])
    np.testing.assert_allclose(
        np.asarray(f(v.to_z(config), v.model_values)).ravel(),
        planner.section_lengths_from_configs(robot, config).ravel(),
        atol=1e-14,
    )
    np.testing.assert_allclose(v.to_config(v.to_z(config)), config, atol=1e-14)


@pytest.mark.parametrize("name", planner.available_models())
def test_to_z_of_a_batch_equals_it_row_by_row(robots, name):
    robot = robots[name]
    v = nlp.shape_variables(robot)
    configs = sample_configs(robot, np.random.default_rng(5), 50)
    batch = v.to_z(configs)
    assert batch.shape == (50, 3 * robot.n_sections)
    assert np.array_equal(batch, np.stack([v.to_z(c) for c in configs]))  # the same values, bit for bit
    assert v.to_z(configs[0]).shape == (3 * robot.n_sections,)


def _config_by_arrays(v, z):
    """The solver coordinates' configuration with numpy arrays: clip, polar, canonical phi."""
    z = np.clip(np.asarray(z, dtype=float).reshape(-1, 3), v.lbx.reshape(-1, 3), v.ubx.reshape(-1, 3))
    s = v.s_low + v.s_range * z[:, 0]
    kx, ky = v.k_scale * z[:, 1], v.k_scale * z[:, 2]
    kappa = np.hypot(kx, ky)
    kappa = np.where(kappa * s < 1e-12, 0.0, kappa)
    phi = np.where(kappa > 0, np.arctan2(ky, kx), 0.0)
    phi = np.arctan2(np.sin(phi), np.cos(phi))
    return np.stack([s, kappa, np.where(phi <= -math.pi, math.pi, phi)], axis=-1)


@pytest.mark.parametrize("name", planner.available_models())
def test_to_config_clips_and_is_canonical_as_the_array_formulas_are(robots, name):
    """Inside and beyond the box, straight (kx = ky = 0, and a bend of round-off), on the phi = pi branch, and
    NaN (kept NaN, never clipped into a number)."""
    robot = robots[name]
    v = nlp.shape_variables(robot)
    rng = np.random.default_rng(8)
    n = 3 * robot.n_sections
    cases = [rng.uniform(-1.5, 1.5, n) for _ in range(300)]
    straight = rng.uniform(0.0, 1.0, n)
    straight[1::3] = straight[2::3] = 0.0
    roundoff = straight.copy()
    roundoff[1::3] = 1e-15
    branch = rng.uniform(0.0, 1.0, n)
    branch[1::3], branch[2::3] = -0.5, 0.0  # phi = pi exactly
    below = branch.copy()
    below[2::3] = -0.0  # atan2(-0.0, -x) = -pi: reported as pi
    cases += [straight, roundoff, branch, below]
    for z in cases:
        got = v.to_config(z)
        assert got.shape == (robot.n_sections, 3)
        np.testing.assert_allclose(got, _config_by_arrays(v, z), rtol=1e-15, atol=1e-15)  # (hypot: an ulp)
    assert np.all(v.to_config(below)[:, 2] == math.pi)
    assert np.all(v.to_config(straight)[:, 1:] == 0.0)
    broken = cases[0].copy()
    broken[1] = math.nan
    config = v.to_config(broken)
    assert math.isnan(config[0, 1]) and np.isfinite(np.delete(config.ravel(), 1)).all()
