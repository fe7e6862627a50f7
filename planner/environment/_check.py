"""The numpy check of shapes against an environment: what every answer and trajectory sample must pass.

The trunk is sampled every :data:`CHECK_SPACING` along every section and connector
(:func:`planner.trunk.trunk_points`). An obstacle's clearance at a sample is its signed distance from the
backbone point minus the trunk radius and the obstacle's margin; the mount plane's is the height above the
plane of the lowest point of the trunk's cross-section there (the disc of the trunk radius across the
tangent: ``n . (p - p0) - r sqrt(1 - (n . t)^2)``). Where the base stands on the mount, the first trunk
radius ``r`` of arc is exempt: a section leaving the base along the normal has, at arc ``s``, exactly
``sin(kappa s) (1 / kappa - r) >= 0`` there (``kappa s <= pi`` and ``kappa r < 1``), and the minimum over
the rest says how close the trunk comes to the mount (not the artefact of a sample just above the base).
Between two samples ``h`` apart a clearance can dip below the smaller of its two sampled values: along a curve
of curvature ``kappa`` the distance to a convex obstacle (or the height over a plane) has second derivative at
least ``-kappa``, so it dips at most ``kappa h^2 / 8``; the mount's cross-section term adds ``r kappa^2 h^2 /
8``. Every clearance the check reports is the sampled one minus that bound (:func:`dip_allowance`, with the
largest curvature any section can take, eq. 3, and a factor 1.5): at most 0.02 mm for the shipped models. A
reported clearance >= 0 is a proof, not a sample.
"""

from __future__ import annotations

import math

import numpy as np

from planner.environment._environment import Environment
from planner.errors import InvalidInputError
from planner.robot import Robot, as_robot
from planner.trunk import trunk_points

#: Largest spacing (m) of the check's sample points along the trunk.
CHECK_SPACING = 0.002
#: Spacing (m) of the first, coarse pass of :func:`least_clearances` (its dip allowance, 2-4 mm, is 150 times larger).
COARSE_SPACING = 0.025


def check_points(robot: Robot) -> int:
    """Sample points per section for the check (spacing at most :data:`CHECK_SPACING`)."""
    longest = max(max(s.length_max for s in robot.sections), max(s.connector for s in robot.sections))
    return math.ceil(longest / CHECK_SPACING) + 1


def dip_allowance(robot, per_section: int | None = None) -> float:
    """How far (m) any clearance may dip between the check's samples (see the module notes)."""
    robot = as_robot(robot)
    per_section = per_section or check_points(robot)
    spacing = max(max(s.length_max, s.connector) for s in robot.sections) / (per_section - 1)
    kappa = float(np.max(robot.kappa_max))
    radius = max(s.outer_radius for s in robot.sections)
    return 1.5 * (kappa + radius * kappa**2) * spacing**2 / 8.0


def clearances(robot, environment: Environment, config, per_section: int | None = None) -> dict[str, np.ndarray]:
    """The least clearance (m) of every obstacle and the mount for shapes ``config`` (..., n_sections, 3).

    Returns
    -------
    clearances : dict
        ``{label: ndarray (...)}``, one entry per obstacle (its :meth:`Environment.label`) and ``"mount"``;
        negative: the trunk is inside the obstacle's margin (or below the mount).
    """
    robot = as_robot(robot)
    per_section = per_section or check_points(robot)
    trunk = trunk_points(robot, config, per_section)
    dip = dip_allowance(robot, per_section)
    out = {}
    for i, obstacle in enumerate(environment.obstacles):
        gap = obstacle.distance(trunk.points) - trunk.radii - environment.margin_of(obstacle)
        out[environment.label(i)] = gap.min(axis=-1) - dip
    mount = environment.mount
    if mount is not None:
        n = np.asarray(mount.normal)
        across = np.sqrt(np.maximum(1.0 - (trunk.tangents @ n) ** 2, 0.0))
        lowest = mount.height(trunk.points) - trunk.radii * across
        on_mount = abs(float(mount.height([0.0, 0.0, 0.0]))) < 1e-9
        if on_mount:  # the base stands on the mount: its first trunk radius is exempt (see the module notes)
            lowest = np.where(trunk.arcs >= robot.sections[0].outer_radius, lowest, np.inf)
        out["mount"] = lowest.min(axis=-1) - dip
    return out


def least_clearances(robot, environment: Environment, configs) -> np.ndarray:
    """The least clearance (m) of each of many shapes ``configs`` (K, n_sections, 3), for example every
    sample of a trajectory: shape (K,), ``inf`` for an empty environment.

    Two passes: every shape at :data:`COARSE_SPACING` with its (larger) dip allowance, then the ones that
    pass does not prove clear at :data:`CHECK_SPACING`. A value >= 0 proves the shape clear, exactly when
    :func:`environment_clearance` does (about 5 times faster than it on a trajectory).
    """
    robot = as_robot(robot)
    configs = np.asarray(configs, dtype=float)
    if environment.mount is None and not environment.obstacles:
        return np.full(configs.shape[:-2], np.inf)
    longest = max(max(s.length_max, s.connector) for s in robot.sections)
    coarse_points = max(3, math.ceil(longest / COARSE_SPACING) + 1)
    out = np.min(np.stack(list(clearances(robot, environment, configs, coarse_points).values())), axis=0)
    unsure = np.flatnonzero(out < 0.0)
    if unsure.size:
        fine = clearances(robot, environment, configs[unsure])
        out[unsure] = np.min(np.stack(list(fine.values())), axis=0)
    return out


def clear_shapes(robot, environment: Environment, configs, chunk: int = 8192) -> np.ndarray:
    """Whether each of many shapes ``configs`` (K, n_sections, 3) is clear of ``environment``: shape (K,) bool,
    exactly ``least_clearances(robot, environment, configs) >= 0``, faster where many shapes collide.

    The coarse pass decides both ways: its clearance with the dip allowance >= 0 proves a shape clear, and
    a coarse sample inside an obstacle (or below the mount) without it proves it collides (that point is
    on the trunk; the fine pass's value, at most the true least clearance, is below 0 then too). Only the
    shapes in between are sampled finely. ``chunk``: shapes per pass (memory).
    """
    robot = as_robot(robot)
    configs = np.asarray(configs, dtype=float)
    out = np.ones(configs.shape[0], dtype=bool)
    if environment.mount is None and not environment.obstacles:
        return out
    longest = max(max(s.length_max, s.connector) for s in robot.sections)
    coarse_points = max(3, math.ceil(longest / COARSE_SPACING) + 1)
    coarse_dip = dip_allowance(robot, coarse_points)
    for begin in range(0, configs.shape[0], chunk):
        part = configs[begin : begin + chunk]
        coarse = np.min(np.stack(list(clearances(robot, environment, part, coarse_points).values())), axis=0)
        inside = coarse + coarse_dip < 0.0
        unsure = np.flatnonzero((coarse < 0.0) & ~inside)
        clear = ~inside
        if unsure.size:
            fine = np.min(np.stack(list(clearances(robot, environment, part[unsure]).values())), axis=0)
            clear[unsure] = fine >= 0.0
        out[begin : begin + chunk] = clear
    return out


def environment_clearance(robot, environment: Environment, config, per_section: int | None = None) -> np.ndarray:
    """The least clearance (m) over everything in ``environment``, shape (...); ``inf`` for an empty one."""
    config = np.asarray(config, dtype=float)
    values = clearances(robot, environment, config, per_section)
    if not values:
        return np.full(config.shape[:-2], np.inf) if config.ndim > 2 else np.float64(np.inf)
    return np.min(np.stack(list(values.values())), axis=0)


def environment_violations(
    robot, environment: Environment, config, tolerance: float = 1e-9, per_section: int | None = None
) -> list[str]:
    """What one shape ``config`` (n_sections, 3) breaks, one message per obstacle (empty: clear)."""
    messages = []
    for label, value in clearances(robot, environment, config, per_section).items():
        value = float(value)
        if value < -tolerance:
            if label == "mount":
                messages.append(f"the trunk goes {-value * 1e3:.1f} mm below the mount plane")
            else:
                messages.append(f"the trunk comes {-value * 1e3:.1f} mm inside the margin of {label}")
    return messages


def near_environment(robot, environment: Environment) -> Environment:
    """``environment`` without the obstacles no trunk of ``robot`` can come within their margin of (every
    trunk point lies within the robot's reach of its base)."""
    robot = as_robot(robot)
    radius = max(s.outer_radius for s in robot.sections)
    origin = np.zeros(3)
    kept = [
        o for o in environment.obstacles if float(o.distance(origin)) <= robot.reach + radius + environment.margin_of(o)
    ]
    if len(kept) == len(environment.obstacles):
        return environment
    return Environment(tuple(kept), environment.mount, environment.margin)


def check_base_clear(robot, environment: Environment) -> None:
    """Refuse an environment whose obstacles (with their margins) cover the robot's base."""
    robot = as_robot(robot)
    radius = robot.sections[0].outer_radius
    for i, obstacle in enumerate(environment.obstacles):
        gap = float(obstacle.distance(np.zeros(3))) - radius - environment.margin_of(obstacle)
        if gap < 0.0:
            raise InvalidInputError(
                f"environment: {environment.label(i)} covers the robot's base (the origin) by {-gap * 1e3:.1f} mm "
                "with its margin; no shape can keep clear of it"
            )
