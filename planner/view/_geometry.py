"""The numpy geometry of a recording: backbone, connectors, discs and cable paths (no ``rerun`` here).

Everything is in SI units; the leading axes of every array are those of the configurations drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.arcs import arc_transforms
from planner.kinematics import backbone, check_config, section_frames
from planner.robot import as_robot

#: Stations (points where an actuator is drawn) along an intrinsic section; a tendon section's are its discs.
INTRINSIC_STATIONS = 21
#: Disc radius over the cable radius, and disc thickness (m).
DISK_SCALE = 1.3
DISK_THICKNESS = 0.003


@dataclass(frozen=True)
class Geometry:
    """What is drawn of shapes (..., n, 3); the leading axes of every array are those of the shapes.

    Attributes
    ----------
    backbone : list of ndarray, shape (..., P, 3)
        Points along each section's arc, base to end (m).
    connectors : ndarray, shape (..., C, 2, 3)
        Both ends of each connector (m), for the C sections that have one.
    disk_centers : ndarray, shape (..., D, 3)
        Centres of every disc, base to tip (m).
    disk_normals : ndarray, shape (..., D, 3)
        Their normals, the backbone tangent (unit).
    disk_radii : ndarray, shape (D,)
    cables : list of ndarray, shape (..., N, M_k, 3)
        For section k, each cable's holes from the base disc to its end disc (m); the polyline
        lengths are the tangled lengths (equal radii; chords through the connectors).
    tip : ndarray, shape (..., 3)
    """

    backbone: list
    connectors: np.ndarray
    disk_centers: np.ndarray
    disk_normals: np.ndarray
    disk_radii: np.ndarray
    cables: list
    tip: np.ndarray


def stations(section) -> np.ndarray:
    """Fractions (S,) of a section's arc length where its cables are held: its discs (tendon) or a fine grid."""
    if section.is_tendon:
        return np.arange(section.guides + 1) / section.guides
    return np.linspace(0.0, 1.0, INTRINSIC_STATIONS)


def geometry(robot, config, points_per_section: int = 20) -> Geometry:
    """Backbone, connectors, discs and cable paths of configurations ``config`` (..., n, 3) (s, kappa, phi).

    Disc i of a tendon section with n guides sits at arc length ``s i / n`` (i = 0 is its base disc),
    normal to the backbone; cable i of section k passes every disc of sections 0..k at radius d of the
    disc's section and its own angle psi_k,i in the common frame (no twist). Intrinsic actuators run
    through their own section only (drawn through :data:`INTRINSIC_STATIONS` points), with end plates.
    """
    robot = as_robot(robot)
    config = check_config(config, robot.n_sections)
    frames = section_frames(robot, config)
    batch = config.shape[:-2]
    points = backbone(robot, config, points_per_section)
    pieces, connectors, holes, centers, normals, radii = [], [], [], [], [], []
    offset = 0
    for j, section in enumerate(robot.sections):
        pieces.append(points[..., offset : offset + points_per_section, :])
        offset += points_per_section + (1 if section.connector else 0)
        u = stations(section)
        s, kappa, phi = (np.broadcast_to(config[..., j, c, None], (*batch, u.size)) for c in range(3))
        world = frames[..., j, None, :, :] @ arc_transforms(s * u, kappa, phi)  # (..., S, 4, 4)
        if section.connector:
            connectors.append(np.stack([world[..., -1, :3, 3], frames[..., j + 1, :3, 3]], axis=-2))
        plates = world if section.is_tendon else world[..., [0, -1], :, :]  # intrinsic: the end plates
        centers.append(plates[..., :3, 3])
        normals.append(plates[..., :3, 2])
        radii.append(np.full(centers[-1].shape[-2], DISK_SCALE * section.radius))
        per_cable = {}
        for k in range(j, robot.n_sections) if robot.is_tendon else (j,):
            psi = robot.sections[k].psi
            local = section.radius * np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=-1)  # (N, 3)
            per_cable[k] = world[..., :, None, :3, 3] + np.einsum("...sab,nb->...sna", world[..., :3, :3], local)
        holes.append(per_cable)
    cables = []
    for k in range(robot.n_sections):
        through = [holes[j][k] for j in (range(k + 1) if robot.is_tendon else [k])]
        cables.append(np.swapaxes(np.concatenate(through, axis=-3), -3, -2))  # (..., N, M, 3)
    empty = np.zeros((*batch, 0, 2, 3))
    return Geometry(
        backbone=pieces,
        connectors=np.stack(connectors, axis=-3) if connectors else empty,
        disk_centers=np.concatenate(centers, axis=-2),
        disk_normals=np.concatenate(normals, axis=-2),
        disk_radii=np.concatenate(radii),
        cables=cables,
        tip=frames[..., -1, :3, 3],
    )


def quaternions_z_to(normals) -> np.ndarray:
    """Unit quaternions (..., 4) as (x, y, z, w) turning +z onto each unit vector of ``normals`` (..., 3)."""
    n = np.asarray(normals, dtype=float)
    q = np.stack([-n[..., 1], n[..., 0], np.zeros(n.shape[:-1]), 1.0 + n[..., 2]], axis=-1)
    flipped = q[..., 3] < 1e-9  # normal along -z: half a turn about x
    q[flipped] = [1.0, 0.0, 0.0, 0.0]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def cable_colors(n_sections: int, n_cables: int) -> np.ndarray:
    """RGB (n_sections, N, 3) uint8: the colour of every cable, the same as in the PNG plots (tab10 / tab20)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n_sections * n_cables <= 10 else "tab20"]
    index = np.arange(n_sections * n_cables) % cmap.N
    return (255 * np.asarray(cmap(index))[:, :3]).round().astype(np.uint8).reshape(n_sections, n_cables, 3)


def geometry_samples(t, rate_hz: float | None) -> np.ndarray:
    """Indices of the samples at times ``t`` (K,) (s) whose 3-D shape is logged: the first in every
    ``1 / rate_hz`` interval, and the last; every sample when ``rate_hz`` is None."""
    t = np.asarray(t, dtype=float)
    if rate_hz is None:
        return np.arange(t.size)
    _, first = np.unique(np.floor((t - t[0]) * rate_hz), return_index=True)
    return np.union1d(first, [t.size - 1])
