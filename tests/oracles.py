"""Independent oracles shared by the tests: nothing here comes from the code under test's own formulas.

* :func:`geometric_cable_lengths` builds the guide discs of every section with a rigid-body
  construction of its own (each disc is the section's base disc turned by kappa*t about the line
  through the centre of curvature, scipy rotations), places each cable's hole at radius d and angle
  psi in every disc (the common no-twist frame: the same psi in every disc) and sums the straight
  chords between consecutive holes, through the rigid connectors.
* :func:`feasible_mask` judges configurations against every limit with comparisons written here,
  from the per-section length formula and the tangle (both checked against the geometry above).
* :func:`rot_z` and :func:`rot_y` are the elementary rotation matrices, written out.
* the samplers draw shapes inside every limit by rejection; :func:`random_environment` draws seeded scenes
  of spheres, capsules and boxes in the workspace, clear of the base.
"""

from __future__ import annotations

import math

import numpy as np

import planner
from planner import Box, Capsule, Environment, Sphere


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def disc_poses(s, kappa, phi, n):
    """Poses (R, p) of the n + 1 discs of one section (base, n - 1 inner guides, end) in its base frame.

    Disc i sits at arc length t = s i / n. The backbone is a circle of radius 1/kappa about the
    centre c = -(cos phi, sin phi, 0)/kappa (the arc bends away from phi); every disc is the base
    disc turned rigidly by kappa t about the axis through c along (sin phi, -cos phi, 0).
    """
    t = s * np.arange(n + 1) / n
    if kappa == 0.0:
        R = np.broadcast_to(np.eye(3), (n + 1, 3, 3))
        p = np.stack([np.zeros(n + 1), np.zeros(n + 1), t], axis=-1)
        return R, p
    from scipy.spatial.transform import Rotation  # (imported where used: collecting the suite stays fast)

    axis = np.array([math.sin(phi), -math.cos(phi), 0.0])
    R = Rotation.from_rotvec(np.outer(kappa * t, axis)).as_matrix()
    c = -np.array([math.cos(phi), math.sin(phi), 0.0]) / kappa
    p = c - R @ c  # the base point (origin) rotated about the line through c
    return R, p


def geometric_cable_lengths(model, config):
    """Tangled lengths (n_sections, N) of every cable from the base disc to its end disc, and the
    length each cable spends in its own section (the untangled lengths), by summing chords."""
    ns, nc = model.n_sections, model.n_cables
    base_R, base_p = np.eye(3), np.zeros(3)
    # holes[j][k]: positions (n_j + 1, N, 3) of the holes of section k's cables in section j's discs
    holes = []
    for j, sec in enumerate(model.sections):
        s, kappa, phi = config[j]
        R, p = disc_poses(s, kappa, phi, sec.guides)
        R_w = base_R @ R  # discs in the world frame
        p_w = base_p + p @ base_R.T
        per_k = {}
        for k in range(j, ns):
            psi = model.sections[k].psi
            local = sec.radius * np.stack([np.cos(psi), np.sin(psi), np.zeros(nc)], axis=-1)  # (N, 3)
            per_k[k] = p_w[:, None, :] + np.einsum("dab,nb->dna", R_w, local)
        holes.append(per_k)
        # frame after the section and its straight connector (translation c along the local z)
        base_p = p_w[-1] + sec.connector * R_w[-1][:, 2]
        base_R = R_w[-1]
    tangled = np.zeros((ns, nc))
    own = np.zeros((ns, nc))
    for k in range(ns):
        for j in range(k + 1):
            h = holes[j][k]
            inside = np.linalg.norm(np.diff(h, axis=0), axis=-1).sum(axis=0)
            tangled[k] += inside
            if j == k:
                own[k] = inside
            else:  # straight chord through the connector to the hole in the next section's base disc
                tangled[k] += np.linalg.norm(holes[j + 1][k][0] - h[-1], axis=-1)
    return tangled, own


def section_lengths(model, config):
    """Section lengths (..., n, N) of configurations (..., n, 3), section by section."""
    config = np.asarray(config, dtype=float)
    return np.stack([planner.lengths_from_config(sec, config[..., j, :]) for j, sec in enumerate(model.sections)], -2)


_ROBOTS: dict = {}


def robot_of(model) -> planner.Robot:
    """One :class:`planner.Robot` per model object for the run (the planner builds one anew whenever it is
    handed a model, about 10 ms for a tendon model: too slow for an oracle called thousands of times)."""
    if isinstance(model, planner.Robot):
        return model
    kept = _ROBOTS.get(id(model))
    if kept is None or kept[0] is not model:
        kept = _ROBOTS[id(model)] = (model, planner.Robot(model))
    return kept[1]


def feasible_mask(model, configs, tolerance=0.0):
    """Mask (M,) of configurations (M, n, 3) inside every limit (lengths within ``tolerance`` m of it), with the
    comparisons written here."""
    configs = np.asarray(configs, dtype=float)
    ok = np.ones(configs.shape[0], dtype=bool)
    for j, sec in enumerate(model.sections):
        if sec.is_tendon:
            ok &= configs[:, j, 1] * configs[:, j, 0] / (2 * sec.guides) <= np.pi / 2
    straight = np.array([[sec.length_mid, 0.0, 0.0] for sec in model.sections])
    safe = np.where(ok[:, None, None], configs, straight)
    lengths = section_lengths(model, safe)
    cables = planner.tangle(robot_of(model), lengths)
    for j, sec in enumerate(model.sections):
        low, high = sec.length_min - tolerance, sec.length_max + tolerance
        ok &= np.all((lengths[:, j] >= low) & (lengths[:, j] <= high), axis=1)
        if sec.actuator_min is not None:
            ok &= np.all(cables[:, j] >= sec.actuator_min - tolerance, axis=1)
        if sec.actuator_max is not None:
            ok &= np.all(cables[:, j] <= sec.actuator_max + tolerance, axis=1)
    return ok


def sample_configs(model, rng, count):
    """Feasible configurations (count, n, 3): lengths uniform in each section box, limits checked here."""
    out = []
    while sum(len(c) for c in out) < count:
        lengths = np.stack(
            [rng.uniform(sec.length_min, sec.length_max, size=(4 * count, model.n_cables)) for sec in model.sections],
            axis=1,
        )
        configs = np.stack(
            [planner.config_from_lengths(sec, lengths[:, j]) for j, sec in enumerate(model.sections)], axis=1
        )
        # More than three cables: config_from_lengths projects onto an arc, so re-check the box.
        out.append(configs[feasible_mask(model, configs)])
    return np.concatenate(out)[:count]


def arc_lengths(model, lengths):
    """The lengths of the constant-curvature arcs closest to ``lengths`` (identity for N = 3)."""
    config = [planner.config_from_lengths(s, lengths[..., j, :]) for j, s in enumerate(model.sections)]
    return np.stack([planner.lengths_from_config(s, c) for s, c in zip(model.sections, config)], axis=-2)


def random_inside(model, rng, count):
    """``count`` random per-section length arrays (count, n, N) of arcs inside every limit."""
    return section_lengths(model, sample_configs(model, rng, count))


def backbone_oracle(model, config, points_per_section: int = 100):
    """Backbone points (P, 3) and the trunk radius at each (P,), built with :func:`disc_poses`: every section's
    points are its base disc turned about the centre of curvature, chained through the straight connectors
    (sampled as finely as the sections)."""
    base_R, base_p = np.eye(3), np.zeros(3)
    points, radii = [], []
    for j, sec in enumerate(model.sections):
        s, kappa, phi = config[j]
        R, p = disc_poses(s, kappa, phi, points_per_section - 1)
        points.append(base_p + p @ base_R.T)
        radii += [sec.outer_radius] * points_per_section
        base_R = base_R @ R[-1]
        end = points[-1][-1]
        base_p = end + sec.connector * base_R[:, 2]
        if sec.connector:  # the straight connector, as finely as the arcs
            t = np.linspace(0.0, sec.connector, points_per_section)[1:, None]
            points.append(end + t * base_R[:, 2])
            radii += [sec.outer_radius] * (points_per_section - 1)
    return np.concatenate(points), np.array(radii)


def _segment_distance(points, a, b, samples: int = 2001):
    """Distance of points (P, 3) to the segment a-b by brute force over ``samples`` points along it (the nearest
    sample found with one matrix product per chunk, its distance then taken directly)."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    seg = np.asarray(a) + t * (np.asarray(b) - np.asarray(a))
    points = np.asarray(points, dtype=float)
    out = np.empty(len(points))
    for start in range(0, len(points), 1024):
        chunk = points[start : start + 1024]
        nearest = np.argmin((seg**2).sum(1)[None] - 2.0 * chunk @ seg.T, axis=1)  # (|p|^2 is the same per row)
        out[start : start + 1024] = np.linalg.norm(chunk - seg[nearest], axis=1)
    return out


def _box_distance(points, center, half, rotation):
    """Signed distance of points (P, 3) to a box: outside, the distance to the clamped point; inside, minus
    the distance to the nearest face."""
    q = (np.asarray(points) - np.asarray(center)) @ np.asarray(rotation)
    h = np.asarray(half)
    clamped = np.clip(q, -h, h)
    outside = np.linalg.norm(q - clamped, axis=1)
    inside = np.all(np.abs(q) < h, axis=1)
    depth = np.min(h - np.abs(q), axis=1)
    return np.where(inside, -depth, outside)


def environment_clearance_oracle(model, environment, config, points_per_section: int = 400) -> float:
    """Least clearance (m) of one shape from an environment, from :func:`backbone_oracle` points (the disc
    construction), brute-force segment distances and finite-difference tangents for the mount."""
    points, radii = backbone_oracle(model, config, points_per_section)
    best = np.inf
    for obstacle in environment.obstacles:
        margin = environment.margin if obstacle.margin is None else obstacle.margin
        if obstacle.kind == "sphere":
            d = np.linalg.norm(points - np.asarray(obstacle.center), axis=1) - obstacle.radius
        elif obstacle.kind == "capsule":
            d = _segment_distance(points, obstacle.a, obstacle.b) - obstacle.radius
        else:
            rotation = np.eye(3) if obstacle.rotation is None else np.array(obstacle.rotation)
            d = _box_distance(points, obstacle.center, obstacle.half_extents, rotation)
        best = min(best, float(np.min(d - radii - margin)))
    mount = environment.mount
    if mount is not None:
        n = np.asarray(mount.normal)
        tangent = np.gradient(points, axis=0)
        tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-300
        height = (points - np.asarray(mount.point)) @ n
        lowest = height - radii * np.sqrt(np.clip(1.0 - (tangent @ n) ** 2, 0.0, None))
        if abs(float(np.asarray(mount.point) @ n)) < 1e-12:
            # the base stands on the mount: the first trunk radius of arc stands on it too (it leaves along the
            # normal; its lowest point is sin(kappa s) (1/kappa - r) >= 0 above it)
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
            lowest = lowest[arc >= model.sections[0].outer_radius]
        best = min(best, float(np.min(lowest)))
    return best


def random_obstacle(rng, robot):
    """A sphere, capsule or box somewhere in the robot's workspace, clear of its base."""
    while True:
        center = rng.uniform(-0.6, 0.6, 3) * robot.reach
        center[2] = abs(center[2]) + 0.1 * robot.reach
        kind = rng.integers(3)
        size = rng.uniform(0.03, 0.12) * robot.reach
        if kind == 0:
            obstacle = Sphere(center, size)
        elif kind == 1:
            axis = rng.normal(size=3)
            axis *= 0.5 * rng.uniform(0.1, 0.4) * robot.reach / np.linalg.norm(axis)
            obstacle = Capsule(center - axis, center + axis, 0.5 * size)
        else:
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            q *= np.sign(np.linalg.det(q))
            obstacle = Box(center, rng.uniform(0.3, 1.0, 3) * size, rotation=q)
        if float(obstacle.distance(np.zeros(3))) > 0.25 * robot.reach:
            return obstacle


def random_environment(rng, robot, count):
    """An environment of ``count`` :func:`random_obstacle` s, the base plane as mount and a random margin."""
    return Environment([random_obstacle(rng, robot) for _ in range(count)], margin=float(rng.uniform(0.0, 0.02)))
