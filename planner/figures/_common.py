"""What every figure shares: the result type, argument checks and the paper's reference directions."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from planner.errors import InvalidInputError, check_int
from planner.limits import limits_summary
from planner.model import RobotModel, Section
from planner.robot import Robot

#: Figure size (in) of the single-panel figures.
SIZE = (8.0, 6.0)


@dataclass(frozen=True, eq=False)
class Figure:
    """A figure written to a PNG, and the numbers it draws.

    Attributes
    ----------
    path : Path
        The PNG written.
    name : str
        Which figure (``"fig6"``, ``"workspace"``, ...).
    title : str
        Its title.
    series : mapping of str to ndarray
        Every data series drawn, read-only, in SI units (m, rad, 1/m) whatever the axes show;
        each figure's docstring lists its keys.
    """

    path: Path
    name: str
    title: str
    series: MappingProxyType


def figure_result(path: Path, name: str, title: str, series: dict) -> Figure:
    """A :class:`Figure` with read-only copies of ``series``."""
    frozen = {}
    for key, value in series.items():
        arr = np.array(value, dtype=float)
        arr.setflags(write=False)
        frozen[key] = arr
    return Figure(Path(path), name, title, MappingProxyType(frozen))


def check_section(section) -> Section:
    """``section`` itself, or refuse anything that is not a :class:`planner.Section`."""
    if not isinstance(section, Section):
        raise InvalidInputError(f"section: expected a planner.Section, got {type(section).__name__}")
    return section


def check_three_cables(section: Section, figure: str) -> Section:
    """Refuse a section without exactly three actuators (the figure draws their length cube)."""
    if section.n_cables != 3:
        raise InvalidInputError(
            f"section: {figure} draws the cube of three actuator lengths; {section.name or 'the section'} has "
            f"{section.n_cables} cables"
        )
    return section


def check_points(value, name: str, low: int = 2) -> int:
    """A grid size (an integer >= ``low``)."""
    return check_int(value, name, low=low)


def reference_directions(section: Section) -> tuple[float, float, float]:
    """The paper's reference directions in the common frame (rad): a kappa_max one, a kappa_2max one, and
    the end of the one-third sweep that starts at the first.

    For the paper's section (actuators at psi = -90, 30, 150 deg) these are 30, 90 and 150 deg.
    """
    summary = limits_summary(section)
    first = _first_at_or_after(summary["phi_kappa_max"], 0.0)
    second = _first_at_or_after(summary["phi_kappa_2max"], first)
    return first, second, first + 2.0 * math.pi / section.n_cables


def _first_at_or_after(angles, start: float) -> float:
    """The angle of ``angles`` (rad) that comes first going counter-clockwise from ``start``, as start + [0, 2 pi)."""
    offsets = np.mod(np.asarray(angles, dtype=float) - start, 2.0 * math.pi)
    return float(start + np.min(offsets))


def single_section_model(section: Section) -> RobotModel:
    """A one-section model of ``section`` (to draw its backbone with the model-level functions)."""
    return RobotModel(name="section", sections=(section,))


def robot_of(robot) -> Robot:
    """Refuse anything that is not a :class:`planner.Robot`."""
    if not isinstance(robot, Robot):
        raise InvalidInputError(f"robot: expected a planner.Robot, got {type(robot).__name__}")
    return robot


def degrees(angles) -> np.ndarray:
    """Angles (rad) in degrees, for axes only (every series stays in rad)."""
    return np.degrees(np.asarray(angles, dtype=float))
