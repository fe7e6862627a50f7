"""The numpy check of trunk shapes against an :class:`planner.environment.Environment`.

:func:`environment_clearance` and :func:`environment_violations` are what every planned shape and trajectory
sample passes; :func:`clearances` and :func:`least_clearances` give each obstacle's or the least clearance
(m), always at most the true one (exact for the mount plane and spheres), so a clearance >= 0 is a proof.
:func:`dip_from_samples` bounds how far a convex obstacle's clearance can dip between two samples, for
checks that sample a trunk themselves (the grasp object's clearance).
"""

from planner.clearance._check import (
    CHECK_SPACING,
    COARSE_SPACING,
    check_base_clear,
    check_points,
    clear_shapes,
    clearances,
    environment_clearance,
    environment_violations,
    least_clearances,
    near_environment,
)
from planner.clearance.arcs import dip_from_samples

__all__ = [
    "CHECK_SPACING",
    "COARSE_SPACING",
    "check_base_clear",
    "check_points",
    "clear_shapes",
    "clearances",
    "dip_from_samples",
    "environment_clearance",
    "environment_violations",
    "least_clearances",
    "near_environment",
]
