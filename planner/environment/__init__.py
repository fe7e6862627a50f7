"""The robot's surroundings: obstacles (spheres, capsules, boxes) with safety margins and the mount plane.

:class:`Environment` holds them (from Python, :meth:`Environment.from_dict`, :func:`load_environment`, a
model file's ``[environment]``). This package holds the data types only and builds on nothing but
:mod:`planner.errors`, so that a robot model can name its environment; the numpy check every planned shape
and trajectory sample passes is :mod:`planner.clearance`, the NLP side :mod:`planner.nlp`
(:func:`planner.nlp.environment_rows`).
"""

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
    "DEFAULT_MARGIN",
    "MAX_OBSTACLES",
    "OBSTACLE_TYPES",
    "Box",
    "Capsule",
    "Environment",
    "Plane",
    "Sphere",
    "load_environment",
]
