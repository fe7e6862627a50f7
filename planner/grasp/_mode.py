"""The paper's single-section grasp mode (Sec. IV): the tightest wrap a section can make."""

from __future__ import annotations

import math

import numpy as np

from planner.errors import InvalidInputError, check_radians
from planner.limits import kappa_max_at, limits_summary, s_at_kappa_max
from planner.model import Section


def grasp_mode(section: Section, phi: float | None = None) -> np.ndarray:
    """The configuration of the tightest wrap: bending direction snapped to a maximal-curvature one, s from eq. (10).

    For an intrinsic three-actuator section these directions are the paper's phi = {30, 150, 270} deg (in its
    own actuator frame; the common frame shifts them by the section's cable angles), where eq. (11) gives
    ``kappa_max(phi)`` and eq. (10) the trunk length ``s_kappa_max(phi)`` that reaches it.

    Parameters
    ----------
    section : Section
    phi : float, optional
        The direction the operator asks for (rad, common frame, |phi| <= 2 pi); snapped to the nearest
        maximal-curvature direction. ``None``: the first of them.

    Returns
    -------
    config : ndarray, shape (3,)
        ``(s_kappa_max, kappa_max, phi)`` in (m, 1/m, rad).
    """
    if not isinstance(section, Section):
        raise InvalidInputError(f"section: expected a planner.Section, got {type(section).__name__}")
    directions = np.asarray(limits_summary(section)["phi_kappa_max"], dtype=float)
    if phi is None:
        snapped = float(directions[0])
    else:
        if not math.isfinite(phi):
            raise InvalidInputError(f"phi: must be finite, got {phi!r}")
        check_radians(phi, "phi")
        gap = np.abs(np.angle(np.exp(1j * (directions - phi))))
        snapped = float(directions[int(np.argmin(gap))])
    return np.array([float(s_at_kappa_max(section, snapped)), float(kappa_max_at(section, snapped)), snapped])
