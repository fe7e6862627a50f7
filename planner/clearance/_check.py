"""The numpy check of shapes against an environment: what every answer and trajectory sample must pass.

The trunk is a tube of radius ``r`` (each section's ``outer_radius``) around a backbone of pieces: each
section's circular arc ``(s, kappa, phi)`` and its straight connector (:mod:`planner.clearance.arcs`).

The mount plane (normal ``n`` through ``p0``) is exact. The lowest point of the trunk's cross-section (the
disc of radius ``r`` across the tangent ``t``) at backbone point ``p`` is ``f = n.(p - p0) - r sqrt(1 -
(n.t)^2)``. Along an arc, with ``theta = kappa u``, ``n.p = a + (b (1 - cos theta) + c sin theta) / kappa``
and ``n.t = b sin theta + c cos theta`` (``a`` the arc's start height, ``c = n.t`` there and ``b = -n.e``
with ``e`` its bending direction). With ``A = sqrt(b^2 + c^2) <= 1`` and ``psi = theta + delta`` (``A cos
delta = b``, ``A sin delta = c``): ``f = a + (b - A cos psi) / kappa - r sqrt(1 - A^2 sin^2 psi)`` and
``df/dpsi = A sin psi [1 / kappa + r A cos psi / sqrt(1 - A^2 sin^2 psi)]``. The second term of the bracket
has magnitude at most ``r A`` (``A^2 cos^2 <= A^2 (1 - A^2 sin^2)``), so the bracket is positive where
``kappa r A < 1`` and ``f``'s only interior minima are at ``psi = 0 mod 2 pi``; the least ``f`` over an arc is
at an end or there. (Where ``kappa r >= 1``, which no shipped model allows -- their ``kappa_max r`` is at most
2/3 -- but no model check forbids, minima can also sit at ``psi = pi mod 2 pi``; those points are evaluated
too then, so the result stays exact.) The candidate points are evaluated with the arc formulas in sinc form
(no division by kappa, exact at kappa = 0); a connector is straight, ``f`` is linear along it: its ends.
Where the base stands on the mount, the first trunk radius ``r`` of arc is exempt: a section leaving the
base along the normal has, at arc ``s``, exactly ``sin(kappa s) (1 / kappa - r) >= 0`` there (``kappa s <=
pi`` and ``kappa r < 1``), and the minimum over the rest says how close the trunk comes to the mount (the
interval starts at arc ``r``).

Spheres are exact too: the squared distance from a point to the circle of an arc is ``K - 2 rho R cos(theta -
theta*)`` in the angle, unimodal, so the least distance over the arc is at ``theta*`` (the nearest point of
the full circle) if the arc reaches it, else at an end (:func:`planner.clearance.arcs.sphere_distance_from_pieces`).

Capsules and boxes are bounded first: every point of a piece is within half its chord of its midpoint, and
a signed distance is 1-Lipschitz, so ``distance(midpoint) - half chord - r - margin`` bounds the piece's
clearance from below. The pieces that bound leaves undecided (below 0; for :func:`clearances`, below
``max(0, the least clearance at any midpoint)``, the pieces that can hold the least clearance) are split
into 16 parts bounded the same way, and only the parts still undecided are sampled, as densely as
``per_section`` points along a whole piece (default :func:`check_points`, every :data:`CHECK_SPACING` or
closer).
Between two samples ``h`` apart the signed distance ``g`` is at least the smaller less ``h / 2``
(1-Lipschitz), so at least ``depth = r + margin + least - h / 2`` on the piece (``least`` its least sampled
clearance); outside a convex obstacle its Hessian is at most ``1 / distance``, so along an arc of curvature
``kappa`` ``g'' <= kappa + 1 / depth`` and ``g`` dips at most ``(kappa + 1 / depth) h^2 / 8`` below the chord
of two samples (:func:`planner.clearance.arcs.dip_from_samples`: 0.01-0.07 mm at the zero level for the
shipped models). A sampled piece's clearance is its least sampled one less that, or its bound where that is
larger. (A lower bound on ``g''``, such as ``-kappa``, bounds the dip from the other side only: a dip bound
cannot rest on it.)

Every clearance the check reports is at most the true least clearance (exact, up to rounding, for the mount
and spheres): a reported clearance >= 0 is a proof, not a sample.
"""

from __future__ import annotations

import math

import numpy as np

from planner.clearance import arcs, single
from planner.environment import Environment, Sphere
from planner.errors import InvalidInputError, check_int
from planner.kinematics import check_config
from planner.robot import Robot, as_robot

#: Largest spacing (m) of the check's sample points along the trunk.
CHECK_SPACING = 0.002
#: Up to this many shapes are checked one by one in plain math (numpy's per-call overhead dominates).
SMALL_BATCH = 8
#: Spacing (m) of the coarse pass :func:`least_clearances` made before the capsules' and boxes' midpoint bound
#: replaced it (kept for callers; the check no longer uses it).
COARSE_SPACING = 0.025


def check_points(robot: Robot) -> int:
    """Sample points per section for the check (spacing at most :data:`CHECK_SPACING`)."""
    longest = max(max(s.length_max for s in robot.sections), max(s.connector for s in robot.sections))
    return math.ceil(longest / CHECK_SPACING) + 1


def _exempt(robot, mount) -> float:
    """Arc (m) from the base the mount leaves unchecked: the first trunk radius where the base stands on it."""
    on_mount = abs(sum(p * n for p, n in zip(mount.point, mount.normal))) < 1e-9  # the base's height, -p0.n
    return robot.sections[0].outer_radius if on_mount else 0.0


def _single_clearances(robot, environment, rows, per_section: int, accurate: bool) -> dict:
    """:func:`clearances` of one shape (its rows of floats), in plain ``math`` where the terms allow."""
    pieces = single.pieces_from_rows(robot, rows)
    out = {}
    arrays = None
    for i, obstacle in enumerate(environment.obstacles):
        margin = environment.margin_of(obstacle)
        if isinstance(obstacle, Sphere):
            distances = single.sphere_distances_from_pieces(pieces, obstacle.center)
            value = min(d - piece[-1] for d, piece in zip(distances, pieces)) - obstacle.radius - margin
        else:
            arrays = arrays or single.arrays_from_pieces(pieces)
            value = arcs.sampled_clearance_from_pieces(arrays, obstacle, margin, per_section, accurate)
        out[environment.label(i)] = np.float64(value)
    mount = environment.mount
    if mount is not None:
        value = single.mount_clearance_from_pieces(pieces, mount.point, mount.normal, _exempt(robot, mount))
        out["mount"] = np.float64(value)
    return out


def _batch_clearances(robot, environment, config, per_section: int, accurate: bool) -> dict:
    """:func:`clearances` of shapes (..., n_sections, 3), already validated."""
    pieces = arcs.pieces_from_configs(robot, config)
    out = {}
    for i, obstacle in enumerate(environment.obstacles):
        margin = environment.margin_of(obstacle)
        if isinstance(obstacle, Sphere):
            gap = arcs.sphere_distance_from_pieces(pieces, obstacle.center) - pieces.radius
            value = np.min(gap, axis=-1) - obstacle.radius - margin
        else:
            value = arcs.sampled_clearance_from_pieces(pieces, obstacle, margin, per_section, accurate)
        out[environment.label(i)] = value
    mount = environment.mount
    if mount is not None:
        out["mount"] = arcs.mount_clearance_from_pieces(pieces, mount.point, mount.normal, _exempt(robot, mount))
    return out


def _terms(robot, environment, config, per_section, accurate: bool) -> dict:
    robot = as_robot(robot)
    per_section = check_int(per_section or check_points(robot), "per_section", low=2)
    shape = np.shape(config)
    if len(shape) == 2:
        rows = single.rows_from_configs(robot, config)
        return _single_clearances(robot, environment, rows, per_section, accurate)
    if len(shape) == 3 and shape[0] <= SMALL_BATCH:  # a few shapes: one by one in plain math is faster
        each = [
            _single_clearances(robot, environment, rows, per_section, accurate)
            for rows in single.rows_from_configs(robot, config)
        ]
        labels = [environment.label(i) for i in range(len(environment.obstacles))]
        labels += ["mount"] if environment.mount is not None else []
        return {label: np.array([values[label] for values in each]) for label in labels}
    config = check_config(config, robot.n_sections)
    return _batch_clearances(robot, environment, config, per_section, accurate)


def clearances(robot, environment: Environment, config, per_section: int | None = None) -> dict[str, np.ndarray]:
    """The least clearance (m) of every obstacle and the mount for shapes ``config`` (..., n_sections, 3).

    Exact for the mount and spheres; capsules and boxes are sampled ``per_section`` points along every piece
    that can hold their least clearance (default :func:`check_points`), less a bound on the dip between
    samples (see the module notes). Every value is at most the true least clearance.

    Returns
    -------
    clearances : dict
        ``{label: ndarray (...)}``, one entry per obstacle (its :meth:`Environment.label`) and ``"mount"``;
        negative: the trunk is inside the obstacle's margin (or below the mount).
    """
    return _terms(robot, environment, config, per_section, accurate=True)


def least_clearances(robot, environment: Environment, configs) -> np.ndarray:
    """The least clearance (m) of each of many shapes ``configs`` (K, n_sections, 3), for example every
    sample of a trajectory: shape (K,), ``inf`` for an empty environment.

    At most the true least clearance and >= 0 exactly when :func:`environment_clearance` is (the same exact
    terms; a capsule's or box's pieces the midpoint bound proves clear are not sampled, so a positive value
    may be that looser bound).
    """
    configs = np.asarray(configs, dtype=float)
    if environment.mount is None and not environment.obstacles:
        return np.full(configs.shape[:-2], np.inf)
    values = _terms(robot, environment, configs, None, accurate=False)
    return np.min(np.stack(list(values.values())), axis=0)


def clear_shapes(robot, environment: Environment, configs, chunk: int = 8192) -> np.ndarray:
    """Whether each of many shapes ``configs`` (K, n_sections, 3) is clear of ``environment``: shape (K,) bool,
    exactly ``least_clearances(robot, environment, configs) >= 0``.

    The exact terms (the mount, spheres) decide first; only the shapes they leave clear are checked against
    the capsules and boxes, each only while still clear. ``chunk``: shapes per pass (memory).
    """
    robot = as_robot(robot)
    configs = check_config(np.asarray(configs, dtype=float), robot.n_sections)
    out = np.ones(configs.shape[0], dtype=bool)
    if environment.mount is None and not environment.obstacles:
        return out
    if configs.shape[0] <= SMALL_BATCH:  # the same path as least_clearances takes, bit for bit
        return least_clearances(robot, environment, configs) >= 0.0
    per_section = check_points(robot)
    spheres = tuple(o for o in environment.obstacles if isinstance(o, Sphere))
    exact = Environment(spheres, environment.mount, environment.margin)
    others = [o for o in environment.obstacles if not isinstance(o, Sphere)]
    for begin in range(0, configs.shape[0], chunk):
        part = configs[begin : begin + chunk]
        clear = np.ones(part.shape[0], dtype=bool)
        if not exact.empty:
            exact_values = _batch_clearances(robot, exact, part, per_section, accurate=False).values()
            clear = np.min(np.stack(list(exact_values)), axis=0) >= 0.0
        for obstacle in others:
            alive = np.flatnonzero(clear)
            if not alive.size:
                break
            pieces = arcs.pieces_from_configs(robot, part[alive])
            margin = environment.margin_of(obstacle)
            value = arcs.sampled_clearance_from_pieces(pieces, obstacle, margin, per_section, False)
            clear[alive] = value >= 0.0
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
