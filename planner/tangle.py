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

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import _any, _as_finite, _cable_lengths, _config_parts, _PerObject, _psi_cs, _readonly
from planner.model import RobotModel, Section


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
    own = _sections_first(section_lengths).copy()  # contiguous: the operations below run along the samples
    out = own.copy()
    for j, proximal in enumerate(_proximal(model)):
        s, kappa, phi = _config_parts(proximal.section, own[j])
        out[j + 1 :] += _through(proximal, s, kappa, phi)
    return _sections_last(out)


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
    cable_lengths = _check(model, cable_lengths, "cable_lengths")
    if not model.is_tendon:
        return cable_lengths.copy()
    return _sections_last(_untangle(model, _sections_first(cable_lengths).copy()))


def _untangle(model: RobotModel, lengths: np.ndarray) -> np.ndarray:
    """Untangle, in place, cable lengths (n_sections, N, ...) (sections first) checked finite and > 0."""
    if not model.is_tendon:
        return lengths
    for j, proximal in enumerate(_proximal(model)):
        own = lengths[j]
        if _any(own <= 0):
            raise InvalidInputError(
                f"cable_lengths: untangled lengths of section {j + 1} are <= 0: the proximal sections "
                "take more cable than was measured"
            )
        s, kappa, phi = _config_parts(proximal.section, own)
        lengths[j + 1 :] -= _through(proximal, s, kappa, phi)
    if _any(lengths[-1] <= 0):
        raise InvalidInputError(
            f"cable_lengths: untangled lengths of section {model.n_sections} are <= 0: the proximal "
            "sections take more cable than was measured"
        )
    return lengths


def _sections_first(x: np.ndarray) -> np.ndarray:
    """View (n_sections, N, ...) of lengths (..., n_sections, N)."""
    return x if x.ndim == 2 else x.transpose(x.ndim - 2, x.ndim - 1, *range(x.ndim - 2))


def _sections_last(x: np.ndarray) -> np.ndarray:
    """C-contiguous lengths (..., n_sections, N) from (n_sections, N, ...)."""
    return x if x.ndim == 2 else np.ascontiguousarray(x.transpose(*range(2, x.ndim), 0, 1))


@dataclass(frozen=True, eq=False)
class _Proximal:
    """Section j < n_sections - 1 and the angles of the cables that run through it to sections k > j."""

    section: Section
    connector: float
    distal: int  # n_sections - 1 - j
    cos_psi: np.ndarray  # ((n_sections - 1 - j) * N,): the cables of sections j + 1, j + 2, ... in turn
    sin_psi: np.ndarray


def _build_proximal(model: RobotModel) -> tuple[_Proximal, ...]:
    out = []
    for j, section in enumerate(model.sections[:-1]):
        distal = [_psi_cs(model.sections[k]) for k in range(j + 1, model.n_sections)]
        cos_psi = _readonly(np.concatenate([c for c, _ in distal]))
        sin_psi = _readonly(np.concatenate([s for _, s in distal]))
        out.append(_Proximal(section, section.connector, len(distal), cos_psi, sin_psi))
    return tuple(out)


_proximal = _PerObject(_build_proximal)


def _through(proximal: _Proximal, s, kappa, phi) -> np.ndarray:
    """Lengths (n_sections - 1 - j, N, ...) the cables of every section k > j spend in section j and its
    connector, from section j's configuration (s, kappa, phi), each of shape (...)."""
    through = _cable_lengths(proximal.section, s, kappa, phi, proximal.cos_psi, proximal.sin_psi) + proximal.connector
    return through.reshape(proximal.distal, proximal.section.n_cables, *through.shape[1:])


def _check(model: RobotModel, lengths, name: str) -> np.ndarray:
    arr = _as_finite(lengths, name, (model.n_sections, model.n_cables))
    _check_positive(arr, name)
    return arr


def _check_positive(arr: np.ndarray, name: str) -> None:
    if _any(arr <= 0):
        raise InvalidInputError(f"{name}: every length must be > 0 m, got min {arr.min():g}")
