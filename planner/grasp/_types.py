"""Goal, status and result of whole-arm grasp planning."""

from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_direction, check_number, check_vector3
from planner.trajectory import Trajectory

#: A centreline point counts as in contact when it is within the trunk radius plus this band of the
#: object's surface (m).
CONTACT_BAND = 0.005
#: Default smallest wrap (rad) that is a grasp (``GraspGoal.min_wrap``): within 10 deg of a full turn.
GRASPED_ANGLE = math.radians(350.0)
#: Below this wrap angle (rad) the trunk does not hold the object at all.
NO_WRAP_ANGLE = math.radians(10.0)


class GraspStatus(enum.StrEnum):
    """Outcome of a grasp plan (compares equal to its string value).

    Attributes
    ----------
    GRASPED : "grasped"
        The trunk wraps the object by at least the goal's ``min_wrap`` (default 350 deg).
    PARTIAL : "partial"
        It wraps by less (``wrap_angle`` says how much); the configuration is the best wrap found.
    INFEASIBLE : "infeasible"
        No wrapping shape exists (``reason`` says why: the object needs a bend radius tighter than any
        wrapping section's kappa_max allows, it is out of reach or over the base); the configuration is
        the start.
    FAILED : "failed"
        None was found: no seed ended in a wrap of 10 deg or more inside every limit, although the
        checks above do not rule one out; the configuration is the start.
    TIMEOUT : "timeout"
        Abandoned: the deadline passed before a wrap of ``min_wrap`` was found or every seed was tried;
        the configuration is the best feasible wrap seen (``wrap_angle`` says how much), at worst the
        start; no approach.
    """

    GRASPED = "grasped"
    PARTIAL = "partial"
    INFEASIBLE = "infeasible"
    FAILED = "failed"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class GraspGoal:
    """A cylinder to wrap the trunk around.

    Parameters
    ----------
    center : array_like, shape (3,)
        A point on the cylinder's axis (m, base frame); with a ``height``, the middle of the cylinder.
    axis : array_like, shape (3,)
        The axis direction (normalised on construction).
    radius : float
        The cylinder's radius (m), > 0.
    height : float or None
        Its length along the axis (m), > 0; ``None``: unbounded (a pipe, a branch). Only points within the
        height count as contact; the trunk is kept out of the unbounded cylinder either way.
    sections : tuple of int or None
        The 0-based sections that wrap, consecutive and ending with the last section. ``None``: the planner
        tries every such run that leaves at least the first section to bring the wrap start onto the surface,
        longest first, and keeps the best wrap (the only section of a one-section robot).
    clearance : float
        Gap (m) kept between the trunk's surface and the object, >= 0, everywhere along the trunk (every
        section and connector, their ends included): the wrapping sections bend at radius ``radius + trunk
        radius + clearance`` about the axis, and no answer comes nearer (``GraspResult.clearance``). Less
        than :data:`CONTACT_BAND` (a trunk kept that far away is never in contact). Default 2 mm.
    max_wrap : float
        Largest bend of the wrapping sections (rad), > 0, at most four turns. Default one turn. The trunk is
        always kept clear of itself, so a wrap that closes (or goes round more than once) climbs the axis.
    min_wrap : float or None
        Smallest wrap (rad) that counts as grasped, > 0 and at most ``max_wrap``. Default (``None``):
        :data:`GRASPED_ANGLE` (350 deg), or ``max_wrap`` when that is smaller. Stored as a float.

    Raises
    ------
    InvalidInputError
        On a non-finite or wrongly shaped vector, a zero axis, a non-positive radius or height, a negative
        clearance or one of at least :data:`CONTACT_BAND`, a wrap angle out of range or ``min_wrap >
        max_wrap``, or bad ``sections``.
    """

    center: tuple[float, float, float]
    axis: tuple[float, float, float]
    radius: float
    height: float | None = None
    sections: tuple[int, ...] | None = None
    clearance: float = 0.002
    max_wrap: float = 2 * math.pi
    min_wrap: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(float(v) for v in check_vector3(self.center, "center")))
        object.__setattr__(self, "axis", tuple(float(v) for v in check_direction(self.axis, "axis")))
        object.__setattr__(self, "radius", check_number(self.radius, "radius", low=0.0, unit="m"))
        if self.height is not None:
            object.__setattr__(self, "height", check_number(self.height, "height", low=0.0, unit="m"))
        object.__setattr__(
            self, "clearance", check_number(self.clearance, "clearance", low=0.0, strict=False, unit="m")
        )
        if self.clearance >= CONTACT_BAND:
            raise InvalidInputError(
                f"clearance: must be less than the contact band of {CONTACT_BAND * 1e3:g} mm, got "
                f"{self.clearance * 1e3:.6g} mm: a trunk kept that far from the object is never in contact, so "
                "nothing would count as wrapped"
            )
        object.__setattr__(
            self, "max_wrap", check_number(self.max_wrap, "max_wrap", low=0.0, high=8 * math.pi, unit="rad")
        )
        if self.min_wrap is None:
            object.__setattr__(self, "min_wrap", min(GRASPED_ANGLE, self.max_wrap))
        object.__setattr__(
            self, "min_wrap", check_number(self.min_wrap, "min_wrap", low=0.0, high=8 * math.pi, unit="rad")
        )
        if self.min_wrap > self.max_wrap:
            raise InvalidInputError(
                f"min_wrap: must be at most max_wrap; got min_wrap = {self.min_wrap!r} rad "
                f"({math.degrees(self.min_wrap):.6g} deg) > max_wrap = {self.max_wrap!r} rad "
                f"({math.degrees(self.max_wrap):.6g} deg): the smallest wrap that counts as grasped cannot exceed the "
                "largest bend allowed"
            )
        if self.sections is not None:
            try:
                sections = tuple(int(j) for j in self.sections)
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"sections: expected section indices, got {self.sections!r}") from exc
            if not sections or any(b != a + 1 for a, b in itertools.pairwise(sections)):
                raise InvalidInputError(f"sections: must be consecutive 0-based indices, got {list(sections)}")
            object.__setattr__(self, "sections", sections)

    def wrapping_candidates(self, n_sections: int) -> list[tuple[int, ...]]:
        """The sets of wrapping sections to try on a robot with ``n_sections`` sections, longest first: the
        given ``sections``, or every run that ends with the last section and leaves the first one to place
        the wrap (all of a one-section robot)."""
        if self.sections is None:
            if n_sections == 1:
                return [(0,)]
            return [tuple(range(k, n_sections)) for k in range(1, n_sections)]
        if self.sections[-1] != n_sections - 1 or self.sections[0] < 0:
            raise InvalidInputError(
                f"sections: the wrapping sections must end with the last one ({n_sections - 1}), got "
                f"{list(self.sections)}"
            )
        return [self.sections]


@dataclass(frozen=True, eq=False)
class GraspResult:
    """Answer of :meth:`planner.GraspPlanner.solve`. Arrays are read-only.

    Attributes
    ----------
    status : GraspStatus
    config : ndarray, shape (n_sections, 3)
        The wrapping shape (s, kappa, phi); inside every limit, whatever the status.
    section_lengths, cable_lengths : ndarray, shape (n_sections, N)
        Its untangled and tangled lengths (m).
    wrap_angle : float
        Angle (rad, >= 0) the backbone sweeps around the object's axis while in contact (centreline within the
        trunk radius plus :data:`CONTACT_BAND` of the surface, and within the height).
    clearance : float
        Least distance (m) between the trunk's surface and the object's (negative: they overlap), by the
        dense check :func:`planner.grasp.least_clearance_of` (points at most 2 mm apart, less how far the gap
        can dip between them: the true least is at least this, and under 0.03 mm more). At least the goal's
        ``clearance`` for every wrap found (grasped, partial, or timeout with a wrap).
    environment_clearance : float
        Least clearance (m) of the shape from the environment (obstacle margins included; ``inf`` with
        nothing to keep clear of); the approach keeps clear too.
    approach : Trajectory or None
        From the start to a pre-grasp pose (the wrapping sections straight), then into the wrap; ``None``
        when infeasible.
    solve_time : float
        Wall-clock time of the plan, approach included (s).
    reason : str
        Why the status is what it is (for infeasible: what stands in the way).
    wrapping : tuple of int
        The 0-based sections that wrap (empty when infeasible).
    """

    status: GraspStatus
    config: np.ndarray
    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    wrap_angle: float
    clearance: float
    environment_clearance: float
    approach: Trajectory | None
    solve_time: float
    reason: str
    wrapping: tuple[int, ...] = ()

    @property
    def success(self) -> bool:
        """True when grasped."""
        return self.status == GraspStatus.GRASPED

    @property
    def executable(self) -> Trajectory | None:
        """The trajectory a controller may be given: the approach of a grasped object (None otherwise)."""
        return self.approach if self.success else None

    def why_not_executed(self) -> str:
        """Why :attr:`executable` is None, for a reply ("" when it is not)."""
        if self.executable is not None:
            return ""
        return f"{self.reason}; not executed (only grasps with an approach are executed)"
