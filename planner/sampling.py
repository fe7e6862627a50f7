"""Random feasible shapes: for benchmarks, seed tables and workspace sampling."""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInputError, check_int
from planner.feasibility import configs_feasible
from planner.kinematics import configs_from_section_lengths
from planner.robot import Robot, as_robot


def random_feasible_configs(robot, count: int, rng: np.random.Generator, *, max_rounds: int = 100) -> np.ndarray:
    """Configurations with section lengths drawn uniformly in each length box.

    Each draw is converted to its arc (with more than three cables that is a
    projection, which can leave the box) and kept only when every section length
    and actuator travel limit holds (:func:`planner.feasibility.configs_feasible`).

    Parameters
    ----------
    robot : Robot or RobotModel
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
    robot = as_robot(robot)
    count = check_int(count, "count", low=0)
    n, N = robot.n_sections, robot.n_cables
    kept, have = [], 0
    for _ in range(max_rounds):
        if have >= count:
            break
        size = 2 * max(count, 1)
        lengths = np.stack([rng.uniform(s.length_min, s.length_max, size=(size, N)) for s in robot.sections], axis=1)
        configs = _arcs_of(robot, lengths)
        ok = configs_feasible(robot, configs)
        kept.append(configs[ok])
        have += int(ok.sum())
    if have < count:
        raise InvalidInputError(
            f"{robot.name}: only {have} of {count} feasible shapes in {max_rounds} rounds of draws; "
            "the actuator limits exclude almost all of the length box"
        )
    return np.concatenate(kept)[:count] if kept else np.empty((0, n, 3))


def _arcs_of(robot: Robot, lengths: np.ndarray) -> np.ndarray:
    """Configurations (M, n, 3) of lengths (M, n, N); NaN rows where no arc through the guides fits."""
    try:
        return configs_from_section_lengths(robot, lengths)
    except InvalidInputError:
        out = np.full((*lengths.shape[:-1], 3), np.nan)
        for m in range(lengths.shape[0]):
            try:
                out[m] = configs_from_section_lengths(robot, lengths[m])
            except InvalidInputError:
                continue
        return out
