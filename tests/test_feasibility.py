"""The feasibility contract: masks and messages agree, against the safety gate and an independent mask;
the feasible-shape sampler; the arc condition with more than three cables."""

import numpy as np
import pytest

import planner
from oracles import feasible_mask, robot_of, section_lengths
from planner import ARC_TOLERANCE, limit_violations
from planner.errors import InvalidInputError
from planner.feasibility import configs_feasible, limit_report
from planner.sampling import random_feasible_configs


def _reference(model, config) -> bool:
    try:
        lengths = np.stack([planner.lengths_from_config(s, c) for s, c in zip(model.sections, config)])
        robot = robot_of(model)
        return not limit_violations(robot, planner.tangle(robot, lengths), tolerance=0.0)
    except InvalidInputError:
        return False


@pytest.mark.slow
@pytest.mark.parametrize("name", planner.available_models())
def test_mask_agrees_with_limit_violations(name):
    model = planner.load_model(name)
    rng = np.random.default_rng(11)
    m = 400
    lo, hi = model.length_min, model.length_max
    configs = np.empty((m, model.n_sections, 3))
    configs[..., 0] = rng.uniform(0.8 * lo, 1.2 * hi, size=(m, model.n_sections))
    kmax = np.array([2.5 * (s.length_max - s.length_min) / (s.radius * s.length_max) for s in model.sections])
    configs[..., 1] = rng.uniform(0, 1, size=(m, model.n_sections)) * kmax
    configs[..., 2] = rng.uniform(-np.pi, np.pi, size=(m, model.n_sections))
    configs[:20, :, 1] = 0.0  # straight shapes
    configs[20] = np.nan
    configs[21, 0, 1] = -1.0
    configs[22, 0, 1] = 50.0 / model.sections[0].radius  # a cable length would be <= 0
    mask = configs_feasible(model, configs, tolerance=0.0)
    expected = np.array([_reference(model, c) for c in configs])
    assert mask.shape == (m,)
    assert np.array_equal(mask, expected)
    assert 0 < mask.sum() < m  # both present: the comparison means something
    # the mask and the messages come from one report: a shape is feasible exactly when it has no message
    valid = np.all(np.isfinite(configs), axis=(1, 2)) & np.all(configs[..., 1] >= 0, axis=1)
    ok_idx = np.nonzero(mask)[0]
    independent = feasible_mask(model, configs[ok_idx])
    assert independent.all()
    for i in np.nonzero(valid & ~mask)[0][:40]:
        assert planner.config_violations(model, configs[i], tolerance=0.0) != [], i


@pytest.mark.slow
@pytest.mark.parametrize("name", planner.available_models())
def test_sampler_returns_feasible_shapes(name):
    model = planner.load_model(name)
    configs = random_feasible_configs(model, 50, np.random.default_rng(3))
    assert configs.shape == (50, model.n_sections, 3)
    assert all(_reference(model, c) for c in configs)
    again = random_feasible_configs(model, 50, np.random.default_rng(3))
    assert np.array_equal(configs, again)


def test_bad_input():
    model = planner.load_model("air-octor")
    with pytest.raises(InvalidInputError, match="count"):
        random_feasible_configs(model, -1, np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="configs"):
        configs_feasible(model, np.zeros((4, 3)))


@pytest.mark.parametrize("name", planner.available_models())
def test_model_wide_conversions_match_per_section_ones(name):
    model = planner.load_model(name)
    configs = random_feasible_configs(model, 20, np.random.default_rng(5))
    lengths = planner.section_lengths_from_configs(model, configs)
    assert lengths.shape == (20, model.n_sections, model.n_cables)
    for j, sec in enumerate(model.sections):
        np.testing.assert_array_equal(lengths[:, j], planner.lengths_from_config(sec, configs[:, j]))
    np.testing.assert_allclose(planner.configs_from_section_lengths(model, lengths), configs, rtol=1e-12, atol=1e-12)
    with pytest.raises(InvalidInputError, match=r"expected .*shape"):
        planner.configs_from_section_lengths(model, np.concatenate([lengths, lengths], axis=1))
    with pytest.raises(InvalidInputError, match=r"expected .*shape"):
        planner.section_lengths_from_configs(model, np.zeros(3))


def test_report_names_every_kind_of_violation_and_masks_agree():
    robot = planner.load_robot("tendon-3s")
    configs = random_feasible_configs(robot, 30, np.random.default_rng(8))
    lengths = section_lengths(robot, configs)
    cables = planner.tangle(robot, lengths)
    report = limit_report(robot, lengths, cables)
    assert report.ok.all() and report.messages(robot) == []
    bad = lengths.copy()
    bad[4, 1, 2] = robot.length_max[1] + 1e-6  # one section length too long
    bad[7, 0, 0] = robot.length_min[0] - 1e-6  # one too short
    report = limit_report(robot, bad, planner.tangle(robot, bad))
    assert np.nonzero(~report.ok)[0].tolist() == [4, 7]
    text = " | ".join(report.messages(robot))
    assert "section 2 length 3 at sample (4,)" in text and "> limit" in text
    assert "section 1 length 1 at sample (7,)" in text and "< limit" in text
    # within the tolerance is feasible, beyond it is not
    edge = lengths.copy()
    edge[0, 0, 0] = robot.length_max[0] + 0.5 * planner.LENGTH_TOLERANCE
    assert limit_report(robot, edge, planner.tangle(robot, edge)).ok.all()


def test_off_arc_four_cable_setpoints_are_violations():
    model = planner.load_model("tendon-4c")
    config = np.array([[0.16, 3.0, 0.4], [0.15, 5.0, -2.0]])
    lengths = np.stack([planner.lengths_from_config(s, c) for s, c in zip(model.sections, config)])
    # On the arc: l1 + l3 == l2 + l4 for 90 deg spacing.
    np.testing.assert_allclose(lengths[:, 0] + lengths[:, 2], lengths[:, 1] + lengths[:, 3], atol=1e-15)
    assert limit_violations(model, planner.tangle(model, lengths)) == []
    off = lengths.copy()
    off[1, 0] += 10 * ARC_TOLERANCE  # breaks l1 + l3 == l2 + l4 in section 2 only, still inside the box
    problems = limit_violations(model, planner.tangle(model, off))
    assert len(problems) == 1 and "section 2" in problems[0] and "arc" in problems[0]
    tiny = lengths.copy()
    tiny[1, 0] += 0.1 * ARC_TOLERANCE
    assert limit_violations(model, planner.tangle(model, tiny)) == []
