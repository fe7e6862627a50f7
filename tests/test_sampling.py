"""configs_within_limits against the per-sample safety check; the feasible-shape sampler."""

import numpy as np
import pytest

import planner
from planner.errors import InvalidInputError
from planner.safety import configs_within_limits, limit_violations
from planner.sampling import random_feasible_configs


def _reference(model, config) -> bool:
    try:
        lengths = np.stack([planner.lengths_from_config(s, c) for s, c in zip(model.sections, config)])
        return not limit_violations(model, planner.tangle(model, lengths), tolerance=0.0)
    except InvalidInputError:
        return False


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
    mask = configs_within_limits(model, configs)
    expected = np.array([_reference(model, c) for c in configs])
    assert mask.shape == (m,)
    assert np.array_equal(mask, expected)
    assert 0 < mask.sum() < m  # both kinds present: the comparison means something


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
        configs_within_limits(model, np.zeros((4, 3)))


@pytest.mark.parametrize("name", planner.available_models())
def test_model_wide_conversions_match_per_section_ones(name):
    model = planner.load_model(name)
    configs = random_feasible_configs(model, 20, np.random.default_rng(5))
    lengths = planner.section_lengths_from_configs(model, configs)
    assert lengths.shape == (20, model.n_sections, model.n_cables)
    for j, sec in enumerate(model.sections):
        np.testing.assert_array_equal(lengths[:, j], planner.lengths_from_config(sec, configs[:, j]))
    np.testing.assert_allclose(planner.configs_from_section_lengths(model, lengths), configs, rtol=1e-12, atol=1e-12)
    with pytest.raises(InvalidInputError, match="expected shape"):
        planner.configs_from_section_lengths(model, np.concatenate([lengths, lengths], axis=1))
    with pytest.raises(InvalidInputError, match="expected shape"):
        planner.section_lengths_from_configs(model, np.zeros(3))
