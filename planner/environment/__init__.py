"""The robot's surroundings: obstacles (spheres, capsules, boxes) with safety margins and the mount plane.

:class:`Environment` holds them (from Python, :meth:`Environment.from_dict`, :func:`load_environment`, a
model file's ``[environment]``); :func:`environment_clearance` and :func:`environment_violations` are the
numpy check every planned shape and trajectory sample passes. The NLP side is
:mod:`planner.nlp` (:func:`planner.nlp.environment_rows`).
"""

from planner.environment._check import (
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
from planner.environment._environment import (
    BASE_PLANE,
    DEFAULT_MARGIN,
    MAX_OBSTACLES,
    Environment,
    load_environment,
)
from planner.environment._shapes import OBSTACLE_TYPES, Box, Capsule, Plane, Sphere

__all__ = [
    "BASE_PLANE",
    "CHECK_SPACING",
    "COARSE_SPACING",
    "DEFAULT_MARGIN",
    "MAX_OBSTACLES",
    "OBSTACLE_TYPES",
    "Box",
    "Capsule",
    "Environment",
    "Plane",
    "Sphere",
    "check_base_clear",
    "check_points",
    "clear_shapes",
    "clearances",
    "environment_clearance",
    "environment_violations",
    "least_clearances",
    "load_environment",
    "near_environment",
]
