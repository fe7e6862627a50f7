"""Random feasible shapes: for benchmarks, seed tables and workspace sampling."""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import configs_from_section_lengths
from planner.model import RobotModel
from planner.safety import configs_within_limits


def random_feasible_configs(
    model: RobotModel, count: int, rng: np.random.Generator, *, max_rounds: int = 100
) -> np.ndarray:
    """Configurations with section lengths drawn uniformly in each length box.

    Each draw is converted to its arc (with more than three cables that is a
    projection, which can leave the box) and kept only when every section length
    and actuator travel limit holds (:func:`planner.safety.configs_within_limits`).

    Parameters
    ----------
    model : RobotModel
    count : int
        Number of configurations, >= 0.
    rng : numpy.random.Generator
    max_rounds : int
        Batches of ``2 * count`` draws to try before giving up.

    Returns
    -------
    configs : ndarray, shape (count, n_sections, 3)

    Raises
    ------
    InvalidInputError
        Bad ``count``, or too few draws are feasible (actuator limits that
        exclude nearly all of the length box).
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise InvalidInputError(f"count: must be an integer >= 0, got {count!r}")
    n, N = model.n_sections, model.n_cables
    kept, have = [], 0
    for _ in range(max_rounds):
        if have >= count:
            break
        size = 2 * max(count, 1)
        lengths = np.stack([rng.uniform(s.length_min, s.length_max, size=(size, N)) for s in model.sections], axis=1)
        configs = configs_from_section_lengths(model, lengths)
        ok = configs_within_limits(model, configs)
        kept.append(configs[ok])
        have += int(ok.sum())
    if have < count:
        raise InvalidInputError(
            f"{model.name}: only {have} of {count} feasible shapes in {max_rounds} rounds of draws; "
            "the actuator limits exclude almost all of the length box"
        )
    return np.concatenate(kept)[:count] if kept else np.empty((0, n, 3))
