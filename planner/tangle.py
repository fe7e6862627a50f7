"""Tangle / untangle of cable lengths for multi-section robots (paper Sec. III).

For a tendon robot the cable that ends in section k runs through every proximal
section j < k (and its rigid connector) before it reaches section k. With cable
angles in the common no-twist frame, its length through section j is simply the
section-j arc length formula evaluated at the cable's own angle psi_{k,i}, using
section j's radius and guides::

    l_{k,i} = l_d(k,i) + sum_{j<k} [ l(s_j, kappa_j, phi_j; psi_{k,i}, d_j, n_j) + c_j ]

This is the paper's eq. (18) with the section-to-section rotation handled by
``psi`` itself, which is what the Appendix B pseudo-code gets wrong for three or
more sections, and with a connector of length c_j after section j that the
cable runs straight through.

Intrinsic (co-located) robots have their actuators inside each section, so their
"tangled" lengths are the section lengths themselves (the identity).

These functions compute the geometry itself (arc inverse, then the length
formula); :class:`planner.robot.ActuatorMap` is the same map in its affine form,
and a test pins the two to each other.
"""

from __future__ import annotations

import numpy as np

from planner.arcs import any_true, arc_from_lengths, lengths_through, sections_first, sections_last
from planner.errors import InvalidInputError, check_array
from planner.robot import Robot, ThroughTable, as_robot


def tangle(robot, section_lengths) -> np.ndarray:
    """Actuator (tangled) cable lengths from per-section (untangled) lengths.

    Parameters
    ----------
    robot : Robot or RobotModel
    section_lengths : array_like, shape (..., n_sections, N)
        Length of every cable through its own section only (m), > 0.

    Returns
    -------
    cable_lengths : ndarray, shape (..., n_sections, N)
        Length of every cable from its actuator to its termination (m).
    """
    robot = as_robot(robot)
    section_lengths = check_positive_lengths(robot, section_lengths, "section_lengths")
    if not robot.is_tendon:
        return section_lengths.copy()
    own = sections_first(section_lengths).copy()  # contiguous: the operations below run along the samples
    out = own.copy()
    for table in robot.through:
        s, kappa, phi = arc_from_lengths(table.section, own[table.index])
        out[table.index + 1 :] += through_lengths(table, s, kappa, phi)
    return sections_last(out)


def untangle(robot, cable_lengths) -> np.ndarray:
    """Per-section (untangled) lengths from actuator (tangled) cable lengths.

    Walks from the base to the tip: section j's own lengths are known once the
    proximal sections are untangled, which gives its shape, which gives the
    length every more distal cable spends in it.

    Parameters
    ----------
    robot : Robot or RobotModel
    cable_lengths : array_like, shape (..., n_sections, N)
        Measured cable lengths at the actuators (m).

    Returns
    -------
    section_lengths : ndarray, shape (..., n_sections, N)

    Raises
    ------
    InvalidInputError
        If the lengths are not finite, not positive, or no configuration of the
        proximal sections explains them (a distal remainder <= 0).
    """
    robot = as_robot(robot)
    cable_lengths = check_positive_lengths(robot, cable_lengths, "cable_lengths")
    if not robot.is_tendon:
        return cable_lengths.copy()
    return sections_last(untangle_sections_first(robot, sections_first(cable_lengths).copy()))


def untangle_sections_first(robot: Robot, lengths: np.ndarray) -> np.ndarray:
    """Untangle, in place, cable lengths (n_sections, N, ...) (sections first) already checked finite and > 0."""
    if not robot.is_tendon:
        return lengths
    for table in robot.through:
        own = lengths[table.index]
        if any_true(own <= 0):
            raise InvalidInputError(
                f"cable_lengths: untangled lengths of section {table.index + 1} are <= 0: the proximal sections "
                "take more cable than was measured"
            )
        s, kappa, phi = arc_from_lengths(table.section, own)
        lengths[table.index + 1 :] -= through_lengths(table, s, kappa, phi)
    if any_true(lengths[-1] <= 0):
        raise InvalidInputError(
            f"cable_lengths: untangled lengths of section {robot.n_sections} are <= 0: the proximal "
            "sections take more cable than was measured"
        )
    return lengths


def through_lengths(table: ThroughTable, s, kappa, phi) -> np.ndarray:
    """Lengths (distal, N, ...) the cables of every section k > j spend in section j and its connector."""
    through = lengths_through(table.section, s, kappa, phi, table.cos_psi, table.sin_psi) + table.section.connector
    return through.reshape(table.distal, table.section.n_cables, *through.shape[1:])


def check_positive_lengths(robot: Robot, lengths, name: str) -> np.ndarray:
    """Lengths (..., n_sections, N), finite and > 0 (m)."""
    arr = check_array(lengths, name, last_dims=(robot.n_sections, robot.n_cables))
    if any_true(arr <= 0):
        raise InvalidInputError(f"{name}: every length must be > 0 m, got min {arr.min():g}")
    return arr
