"""The trunk as sample points along its backbone, with tangents, trunk radii and arc lengths (numpy).

What the geometry checks (the grasp object, obstacles, the mount plane, the trunk against itself) measure:
points evenly spaced in arc length along every section, both ends included, and along every rigid
connector as finely as along its section.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.arcs import config_columns
from planner.errors import check_int
from planner.formulas import NP, arc_entries
from planner.kinematics import check_config, section_frames
from planner.robot import as_robot


@dataclass(frozen=True, eq=False)
class TrunkPoints:
    """Sample points of one or many shapes.

    Attributes
    ----------
    points : ndarray, shape (..., P, 3)
        Backbone points, base to tip (m, base frame).
    tangents : ndarray, shape (..., P, 3)
        Unit backbone tangents there.
    radii : ndarray, shape (P,)
        Trunk radius at each point (m): the section's ``outer_radius``; a connector has its section's.
    arcs : ndarray, shape (..., P)
        Arc length from the base (m).
    """

    points: np.ndarray
    tangents: np.ndarray
    radii: np.ndarray
    arcs: np.ndarray


def trunk_points(robot, config, per_section: int) -> TrunkPoints:
    """Sample the trunk of ``config`` (..., n_sections, 3): ``per_section`` points per section (>= 2, ends
    included) and ``per_section - 1`` more along each connector (its end is the next section's base)."""
    robot = as_robot(robot)
    per_section = check_int(per_section, "per_section", low=2)
    config = check_config(config, robot.n_sections)
    frames = section_frames(robot, config)
    u = np.linspace(0.0, 1.0, per_section)
    points, tangents, radii, arcs = [], [], [], []
    arc = np.zeros(config.shape[:-2])
    for j, section in enumerate(robot.sections):
        s, kappa, phi = (np.asarray(c, dtype=float)[..., None] for c in config_columns(config[..., j, :]))
        # the arc's entries at every sample: only its position and tangent (the rotation's last column)
        rot, pos = arc_entries(NP, s * u, kappa * np.cos(phi), kappa * np.sin(phi))
        tangent = (rot[0][2], rot[1][2], rot[2][2])
        base = frames[..., j, :, :]
        # R @ local for every sample, written out (a broadcast einsum is ten times slower here)
        section_points = np.stack(
            [sum(base[..., i, m, None] * pos[m] for m in range(3)) + base[..., i, 3, None] for i in range(3)],
            axis=-1,
        )
        section_tangents = np.stack(
            [sum(base[..., i, m, None] * tangent[m] for m in range(3)) for i in range(3)], axis=-1
        )
        section_points, section_tangents = np.broadcast_arrays(section_points, section_tangents)
        points.append(section_points)
        tangents.append(section_tangents)
        radii += [section.outer_radius] * per_section
        arcs.append(arc[..., None] + s * u)
        arc = arc + s[..., 0]
        if section.connector:
            end, axis = section_points[..., -1, :], section_tangents[..., -1, :]
            steps = section.connector * u[1:]
            points.append(end[..., None, :] + steps[:, None] * axis[..., None, :])
            tangents.append(np.broadcast_to(axis[..., None, :], (*axis.shape[:-1], per_section - 1, 3)))
            radii += [section.outer_radius] * (per_section - 1)
            arcs.append(arc[..., None] + steps)
            arc = arc + section.connector
    return TrunkPoints(
        points=np.concatenate(points, axis=-2),
        tangents=np.concatenate(tangents, axis=-2),
        radii=np.array(radii),
        arcs=np.concatenate(arcs, axis=-1),
    )
