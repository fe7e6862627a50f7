"""Constant-curvature kinematics: lengths <-> (s, kappa, phi), frames and backbones.

Conventions (see the README): SI units; a section's configuration is
``(s, kappa, phi)`` with trunk length s (m), curvature kappa >= 0 (1/m) and
bending direction phi (rad) in the common no-twist frame. One arc is
``T = Rz(phi) Ry(-kappa s) Rz(-phi)`` with the translation of the paper's
eq. (15); the tip frame's z axis is the backbone tangent.

Internally every formula is written in Cartesian curvature
``(kx, ky) = kappa (cos phi, sin phi)``, which is analytic everywhere including
kappa = 0, once for numpy and CasADi alike (:mod:`planner._backend`).
"""

from __future__ import annotations

import numpy as np

from planner._backend import NP
from planner.errors import InvalidInputError, as_finite_array
from planner.model import RobotModel, Section

# ---------------------------------------------------------------------------
# Backend-agnostic formulas (scalars or arrays of one shape, numpy or CasADi)
# ---------------------------------------------------------------------------


def guide_factor(ops, s, kappa_sq, guides):
    """Chord factor ``sinc(kappa s / (2 n))`` of a tendon section (1 for intrinsic).

    Parameters
    ----------
    ops : backend
    s, kappa_sq : scalar or array
        Trunk length (m) and squared curvature (1/m^2).
    guides : int or None
        Number of cable guides n; ``None`` for an intrinsic section (n -> inf).
    """
    if guides is None:
        return 1.0
    return ops.sinc_sqrt(kappa_sq * s * s / (4.0 * guides * guides))


def cable_length_expr(ops, s, kx, ky, radius, psi, guides):
    """Length of one cable at angle psi through one section.

    ``l = s * sinc(kappa s / (2n)) * (1 + d (kx cos psi + ky sin psi))``, which is
    ``s sinc(.) (1 + kappa d cos(psi - phi))``: eqs. (5) and (17) of the paper for
    the three-cable layout, and any equally spaced layout in general.
    """
    kappa_sq = kx * kx + ky * ky
    return s * guide_factor(ops, s, kappa_sq, guides) * (1.0 + radius * (kx * np.cos(psi) + ky * np.sin(psi)))


def arc_entries(ops, s, kx, ky):
    """Entries of one arc's homogeneous transform.

    Returns
    -------
    rot : list of 3 lists of 3
        Rotation ``Rz(phi) Ry(-kappa s) Rz(-phi)`` (Rodrigues form about
        ``omega = s (ky, -kx, 0)``).
    pos : list of 3
        Tip position of the arc, eq. (15), in sinc form.
    """
    wx = s * ky
    wy = -s * kx
    theta_sq = wx * wx + wy * wy
    a = ops.sinc_sqrt(theta_sq)  # sin(theta)/theta
    half = ops.sinc_sqrt(theta_sq / 4.0)
    b = 0.5 * half * half  # (1 - cos theta)/theta^2
    rot = [
        [1.0 - b * wy * wy, b * wx * wy, a * wy],
        [b * wx * wy, 1.0 - b * wx * wx, -a * wx],
        [-a * wy, a * wx, 1.0 - b * theta_sq],
    ]
    pos = [-s * s * kx * b, -s * s * ky * b, s * a]
    return rot, pos


# ---------------------------------------------------------------------------
# Public numpy API
# ---------------------------------------------------------------------------


def check_config(config, n_sections: int | None = None, name: str = "config") -> np.ndarray:
    """Validate configurations ``(..., 3)`` or ``(..., n_sections, 3)`` of (s, kappa, phi)."""
    dims = (3,) if n_sections is None else (n_sections, 3)
    arr = as_finite_array(config, name, last_dims=dims)
    if np.any(arr[..., 0] <= 0):
        raise InvalidInputError(f"{name}: trunk length s must be > 0 m, got min {arr[..., 0].min():g}")
    if np.any(arr[..., 1] < 0):
        raise InvalidInputError(
            f"{name}: curvature kappa must be >= 0 1/m (bend the other way with phi + pi), "
            f"got min {arr[..., 1].min():g}"
        )
    return arr


def lengths_from_config(section: Section, config) -> np.ndarray:
    """Actuator/cable lengths of one section from its configuration.

    Parameters
    ----------
    section : Section
    config : array_like, shape (..., 3)
        (s [m], kappa [1/m], phi [rad]), kappa >= 0.

    Returns
    -------
    lengths : ndarray, shape (..., N)
        Length of every actuator/cable through the section (m).
    """
    config = check_config(config)
    if section.is_tendon:
        bend = config[..., 1] * config[..., 0] / (2 * section.guides)
        if np.any(bend > np.pi / 2 * (1 + 1e-12)):  # slack: kappa = pi n / s computed in floating point
            raise InvalidInputError(
                f"config: a tendon section bends at most 90 deg between guides (kappa s <= pi n = "
                f"{np.pi * section.guides:.4g} rad), got kappa s up to {2 * section.guides * bend.max():.4g} rad"
            )
    lengths = _lengths(section, config[..., 0], config[..., 1], config[..., 2], section.psi)
    if np.any(lengths <= 0):
        raise InvalidInputError(
            f"config: curvature too large for the radius d = {section.radius:g} m: some cable would have a "
            f"length <= 0 (kappa d must stay < 1 toward every cable), got kappa up to {config[..., 1].max():.4g} 1/m"
        )
    return lengths


def _lengths(section: Section, s, kappa, phi, psi) -> np.ndarray:
    """Lengths (..., len(psi)) of cables at angles psi through ``section`` (no validation)."""
    s = np.asarray(s)[..., None]
    kx = (np.asarray(kappa) * np.cos(phi))[..., None]
    ky = (np.asarray(kappa) * np.sin(phi))[..., None]
    return cable_length_expr(NP, s, kx, ky, section.radius, np.asarray(psi), section.guides)


def config_from_lengths(section: Section, lengths) -> np.ndarray:
    """Configuration of one section from its actuator/cable lengths (eqs. 1 and 16).

    Parameters
    ----------
    section : Section
    lengths : array_like, shape (..., N)
        Lengths through the section (m), > 0. With N > 3 cables the lengths
        have N - 3 more degrees of freedom than an arc; lengths no arc produces
        exactly (measurement noise) give the least-squares arc.

    Returns
    -------
    config : ndarray, shape (..., 3)
        (s, kappa, phi) with kappa >= 0 and phi in (-pi, pi]; phi = 0 when kappa = 0.
    """
    lengths = as_finite_array(lengths, "lengths", last_dims=(section.n_cables,))
    if np.any(lengths <= 0):
        raise InvalidInputError(f"lengths: every length must be > 0 m, got min {lengths.min():g}")
    return _config(section, lengths)


def _config(section: Section, lengths: np.ndarray) -> np.ndarray:
    n = section.n_cables
    mean = lengths.mean(axis=-1)
    # z = sum_i l_i exp(j psi_i) = sum_i (l_i - l_1) exp(j psi_i) since the angles are equally
    # spaced. Subtracting the first length (not the mean, whose rounding differs from the common
    # value) makes equal lengths give exactly z = 0, hence kappa = 0 and phi = 0.
    dev = lengths - lengths[..., :1]
    zx = dev @ np.cos(section.psi)
    zy = dev @ np.sin(section.psi)
    r = np.hypot(zx, zy)
    phi = np.arctan2(zy, zx)
    phi = np.where(phi <= -np.pi, np.pi, phi)
    phi = np.where(r == 0.0, 0.0, phi)
    kappa = 2.0 * r / (n * section.radius * mean)
    if section.is_tendon:
        x = kappa * mean / (2.0 * section.guides)
        if np.any(x > 1.0):
            raise InvalidInputError(
                "lengths: the cable length differences are too large for any arc through "
                f"{section.guides} guides (kappa * mean / (2 n) = {x.max():.4g} > 1)"
            )
        s = mean * _asinc(x)
    else:
        s = mean
    return np.stack([s, kappa, phi], axis=-1)


def _asinc(x):
    """arcsin(x)/x for 0 <= x <= 1, 1 at 0."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-4
    xs = np.where(small, 1.0, x)
    return np.where(small, 1.0 + x * x / 6.0 + 3.0 * x**4 / 40.0, np.arcsin(np.minimum(xs, 1.0)) / xs)


def section_transform(config) -> np.ndarray:
    """Homogeneous transform of one arc, base to tip.

    Parameters
    ----------
    config : array_like, shape (..., 3)
        (s, kappa, phi).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
    """
    config = check_config(config)
    return _arc_transform(config[..., 0], config[..., 1], config[..., 2])


def _arc_transform(s, kappa, phi) -> np.ndarray:
    s = np.asarray(s, dtype=float)
    kx = kappa * np.cos(phi)
    ky = kappa * np.sin(phi)
    rot, pos = arc_entries(NP, s, kx, ky)
    T = np.zeros((*s.shape, 4, 4))
    for i in range(3):
        for j in range(3):
            T[..., i, j] = rot[i][j]
        T[..., i, 3] = pos[i]
    T[..., 3, 3] = 1.0
    return T


def _translation_z(length: float, shape) -> np.ndarray:
    T = np.broadcast_to(np.eye(4), (*tuple(shape), 4, 4)).copy()
    T[..., 2, 3] = length
    return T


def section_frames(model: RobotModel, config) -> np.ndarray:
    """Frames at the base of the robot and after every section (and its connector).

    Parameters
    ----------
    model : RobotModel
    config : array_like, shape (..., n_sections, 3)

    Returns
    -------
    frames : ndarray, shape (..., n_sections + 1, 4, 4)
        ``frames[..., 0]`` is the identity (robot base); ``frames[..., j + 1]`` is
        the frame after section j and its rigid connector.
    """
    config = check_config(config, model.n_sections)
    batch = config.shape[:-2]
    frames = [np.broadcast_to(np.eye(4), (*batch, 4, 4))]
    for j, section in enumerate(model.sections):
        T = frames[-1] @ _arc_transform(config[..., j, 0], config[..., j, 1], config[..., j, 2])
        if section.connector:
            T = T @ _translation_z(section.connector, batch)
        frames.append(T)
    return np.stack(frames, axis=-3)


def tip_transform(model: RobotModel, config) -> np.ndarray:
    """Tip frame of a multi-section robot (chained arcs and connectors).

    Parameters
    ----------
    model : RobotModel
    config : array_like, shape (..., n_sections, 3)
        (s, kappa, phi) per section, base to tip.

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        Base-to-tip homogeneous transform; column 2 of the rotation is the
        backbone tangent at the tip.
    """
    return section_frames(model, config)[..., -1, :, :]


def tip_position(model: RobotModel, config) -> np.ndarray:
    """Tip position (m), shape (..., 3). See :func:`tip_transform`."""
    return tip_transform(model, config)[..., :3, 3]


def backbone(model: RobotModel, config, points_per_section: int = 20) -> np.ndarray:
    """Points along the backbone, base to tip.

    Parameters
    ----------
    model : RobotModel
    config : array_like, shape (..., n_sections, 3)
    points_per_section : int
        Points sampled evenly in arc length on each section, both ends included
        (>= 2). Connectors are straight, so their end points suffice.

    Returns
    -------
    points : ndarray, shape (..., P, 3)
        ``P = n_sections * points_per_section + (number of sections with a
        connector)``; the first point is the base (origin), the last the tip.
    """
    if isinstance(points_per_section, bool) or not isinstance(points_per_section, (int, np.integer)):
        raise InvalidInputError(f"points_per_section: must be an integer >= 2, got {points_per_section!r}")
    if points_per_section < 2:
        raise InvalidInputError(f"points_per_section: must be >= 2, got {points_per_section}")
    config = check_config(config, model.n_sections)
    frames = section_frames(model, config)
    u = np.linspace(0.0, 1.0, points_per_section)
    pieces = []
    for j, section in enumerate(model.sections):
        s = config[..., j, 0][..., None] * u
        kappa = np.broadcast_to(config[..., j, 1][..., None], s.shape)
        phi = np.broadcast_to(config[..., j, 2][..., None], s.shape)
        local = _arc_transform(s, kappa, phi)[..., :, 3]  # (..., P, 4)
        base = frames[..., j, :, :]
        pieces.append(np.einsum("...ij,...pj->...pi", base, local)[..., :3])
        if section.connector:
            pieces.append(frames[..., j + 1, None, :3, 3])
    return np.concatenate(pieces, axis=-2)
