"""The single-section workspace boundary: eq. (13) mapped through eq. (15) (paper Sec. II-C, Fig. 10).

At each bending direction phi and trunk length s the largest feasible curvature is
:func:`planner.kappa_max_at_s` (eq. 13); the tip of that maximally bent arc is the
translation of the arc transform (eq. 15, :func:`planner.section_transform`). Over a grid
of (phi, s) these tips form the outer surface of the section's workspace: in the
half-plane of each phi the reachable tips lie between this curve and the straight
segment ``z in [length_min, length_max]`` on the axis (the trunk bends away from phi,
towards ``-(cos phi, sin phi)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_int, check_number, readonly_array
from planner.kinematics import section_transform
from planner.limits import kappa_max_at_s
from planner.model import Section

# Bisection steps for the longest feasible trunk of a tendon section (2**-60 of the bracket).
_TOP_STEPS = 60


@dataclass(frozen=True, eq=False)
class WorkspaceBoundary:
    """The eq. (13) boundary surface of one section's workspace, on a (phi, s) grid. Arrays are read-only.

    Attributes
    ----------
    section : Section
    phi : ndarray, shape (n_phi,)
        Bending directions (rad, common frame).
    s : ndarray, shape (n_s,)
        Trunk lengths (m), from ``length_min`` to the longest feasible trunk.
    kappa : ndarray, shape (n_phi, n_s)
        Largest feasible curvature at (phi, s) (1/m), eq. (13); NaN where no curvature
        is feasible (tendon sections only, near the longest trunk).
    points : ndarray, shape (n_phi, n_s, 3)
        Tip position of the arc (s, kappa, phi) (m), eq. (15); NaN where ``kappa`` is.
    """

    section: Section
    phi: np.ndarray
    s: np.ndarray
    kappa: np.ndarray
    points: np.ndarray

    @property
    def theta(self) -> np.ndarray:
        """Bend angle ``kappa * s`` (rad), shape (n_phi, n_s)."""
        return self.kappa * self.s[None, :]

    @property
    def x(self) -> np.ndarray:
        """x of the boundary points (m), shape (n_phi, n_s)."""
        return self.points[..., 0]

    @property
    def y(self) -> np.ndarray:
        """y of the boundary points (m), shape (n_phi, n_s)."""
        return self.points[..., 1]

    @property
    def z(self) -> np.ndarray:
        """z of the boundary points (m), shape (n_phi, n_s)."""
        return self.points[..., 2]


def boundary_from_grid(section: Section, s, phi) -> tuple[np.ndarray, np.ndarray]:
    """Curvature and tip of the maximally bent arc at given trunk lengths and directions (eqs. 13, 15).

    Parameters
    ----------
    section : Section
    s : array_like, shape (...)
        Trunk lengths (m), > 0.
    phi : array_like, shape (...)
        Bending directions (rad); broadcast against ``s``.

    Returns
    -------
    kappa : ndarray, broadcast shape
        :func:`planner.kappa_max_at_s` (1/m), 0 where it is 0 within round-off at the ends of
        the length range, NaN where no curvature is feasible.
    points : ndarray, broadcast shape + (3,)
        Tip positions (m); NaN where ``kappa`` is NaN.
    """
    if not isinstance(section, Section):
        raise InvalidInputError(f"section: expected a planner.Section, got {type(section).__name__}")
    kappa = np.asarray(kappa_max_at_s(section, s, phi), dtype=float)
    s_b, phi_b = np.broadcast_arrays(np.asarray(s, dtype=float), np.asarray(phi, dtype=float))
    # Eq. (13) is exactly 0 at the ends of the length range; a negative value there is round-off.
    tiny = -1e-9 / section.radius / np.maximum(s_b, section.length_min)
    feasible = kappa >= tiny
    kappa = np.where(feasible, np.maximum(kappa, 0.0), np.nan)
    config = np.stack([s_b, np.where(feasible, kappa, 0.0), phi_b], axis=-1)
    points = section_transform(config)[..., :3, 3]
    return kappa, np.where(feasible[..., None], points, np.nan)


def longest_trunk(section: Section, phi) -> float:
    """Longest trunk length (m) at which some direction of ``phi`` (rad, array) has a feasible arc.

    ``length_max`` for intrinsic sections. A bent tendon section's backbone is longer than
    its cables (chords between the guides), so its longest trunk can exceed
    ``length_max``; it is found by bisection on eq. (13) (feasible where
    :func:`planner.kappa_max_at_s` is >= 0).
    """
    if not section.is_tendon:
        return section.length_max
    phi = np.asarray(phi, dtype=float)

    def feasible(s: float) -> bool:
        return bool(np.any(np.asarray(kappa_max_at_s(section, s, phi)) >= 0.0))

    lo, hi = section.length_max, section.length_max * math.pi / 2.0  # the chord of an arc is >= 2/pi of it
    if feasible(hi):
        return hi
    for _ in range(_TOP_STEPS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


def workspace_boundary(
    section: Section, n_phi: int = 121, n_s: int = 101, *, phi_range: tuple[float, float] = (-math.pi, math.pi)
) -> WorkspaceBoundary:
    """The single-section workspace boundary surface of eq. (13) through eq. (15), ready to plot.

    Parameters
    ----------
    section : Section
    n_phi : int
        Bending directions, evenly spaced over ``phi_range`` with both ends (>= 2).
    n_s : int
        Trunk lengths, evenly spaced from ``length_min`` to the longest feasible trunk with
        both ends (>= 2).
    phi_range : (float, float)
        First and last direction (rad), ``first < last <= first + 2 pi``. The paper's Fig. 10
        draws ``(30 deg, 150 deg)``, one third of a three-actuator section's workspace.

    Returns
    -------
    WorkspaceBoundary
        ``kappa`` and ``points`` on the (phi, s) grid: ``plot_surface(b.x, b.y, b.z)``.

    Raises
    ------
    InvalidInputError
        Not a Section, grid sizes below 2, or a bad ``phi_range``.
    """
    if not isinstance(section, Section):
        raise InvalidInputError(f"section: expected a planner.Section, got {type(section).__name__}")
    n_phi = check_int(n_phi, "n_phi", low=2)
    n_s = check_int(n_s, "n_s", low=2)
    if not isinstance(phi_range, (tuple, list)) or len(phi_range) != 2:
        raise InvalidInputError(f"phi_range: expected (first, last) in rad, got {phi_range!r}")
    first = check_number(phi_range[0], "phi_range[0]", unit="rad")
    last = check_number(phi_range[1], "phi_range[1]", unit="rad")
    if not first < last <= first + 2 * math.pi + 1e-12:
        raise InvalidInputError(
            f"phi_range: need first < last <= first + 2 pi (rad), got ({first:g}, {last:g}); angles are in rad"
        )
    phi = np.linspace(first, last, n_phi)
    s = np.linspace(section.length_min, longest_trunk(section, phi), n_s)
    kappa, points = boundary_from_grid(section, s[None, :], phi[:, None])
    return WorkspaceBoundary(
        section, readonly_array(phi), readonly_array(s), readonly_array(kappa), readonly_array(points)
    )
