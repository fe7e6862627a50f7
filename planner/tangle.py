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
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInputError, as_finite_array
from planner.kinematics import _config, _lengths
from planner.model import RobotModel


def tangle(model: RobotModel, section_lengths) -> np.ndarray:
    """Actuator (tangled) cable lengths from per-section (untangled) lengths.

    Parameters
    ----------
    model : RobotModel
    section_lengths : array_like, shape (..., n_sections, N)
        Length of every cable through its own section only (m), > 0.

    Returns
    -------
    cable_lengths : ndarray, shape (..., n_sections, N)
        Length of every cable from its actuator to its termination (m).
    """
    section_lengths = _check(model, section_lengths, "section_lengths")
    if not model.is_tendon:
        return section_lengths.copy()
    out = section_lengths.copy()
    for j, section in enumerate(model.sections[:-1]):
        config = _config(section, section_lengths[..., j, :])
        for k in range(j + 1, model.n_sections):
            out[..., k, :] += _through(model, j, k, config)
    return out


def untangle(model: RobotModel, cable_lengths) -> np.ndarray:
    """Per-section (untangled) lengths from actuator (tangled) cable lengths.

    Walks from the base to the tip: section j's own lengths are known once the
    proximal sections are untangled, which gives its shape, which gives the
    length every more distal cable spends in it.

    Parameters
    ----------
    model : RobotModel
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
    out = _check(model, cable_lengths, "cable_lengths")
    if not model.is_tendon:
        return out.copy()
    out = out.copy()
    for j, section in enumerate(model.sections[:-1]):
        if np.any(out[..., j, :] <= 0):
            raise InvalidInputError(
                f"cable_lengths: untangled lengths of section {j + 1} are <= 0: the proximal sections "
                "take more cable than was measured"
            )
        config = _config(section, out[..., j, :])
        for k in range(j + 1, model.n_sections):
            out[..., k, :] -= _through(model, j, k, config)
    if np.any(out[..., -1, :] <= 0):
        raise InvalidInputError(
            f"cable_lengths: untangled lengths of section {model.n_sections} are <= 0: the proximal "
            "sections take more cable than was measured"
        )
    return out


def _through(model: RobotModel, j: int, k: int, config_j: np.ndarray) -> np.ndarray:
    """Length (..., N) the cables of section k spend in section j < k and its connector."""
    section_j = model.sections[j]
    psi_k = model.sections[k].psi
    through = _lengths(section_j, config_j[..., 0], config_j[..., 1], config_j[..., 2], psi_k)
    return through + section_j.connector


def _check(model: RobotModel, lengths, name: str) -> np.ndarray:
    arr = as_finite_array(lengths, name, last_dims=(model.n_sections, model.n_cables))
    if np.any(arr <= 0):
        raise InvalidInputError(f"{name}: every length must be > 0 m, got min {arr.min():g}")
    return arr
