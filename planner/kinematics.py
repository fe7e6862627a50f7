"""Constant-curvature kinematics: lengths <-> (s, kappa, phi), frames and backbones (numpy).

Conventions (see docs/conventions.md): SI units; a section's configuration is
``(s, kappa, phi)`` with trunk length s (m), curvature kappa >= 0 (1/m) and
bending direction phi (rad) in the common no-twist frame. One arc is
``T = Rz(phi) Ry(-kappa s) Rz(-phi)`` with the translation of the paper's
eq. (15); the tip frame's z axis is the backbone tangent.

Every formula is written once in :mod:`planner.formulas` (numpy and CasADi
alike). These public functions validate their input once and call the
vectorised cores of :mod:`planner.arcs`. Model-level functions take a
:class:`planner.Robot` (or a :class:`planner.RobotModel`; they only need its
sections).
"""

from __future__ import annotations

import numpy as np

from planner.arcs import (
    any_true,
    arc_from_lengths,
    arc_transforms,
    cables_first,
    cables_last,
    chain_frames,
    config_columns,
    lengths_through,
)
from planner.errors import InvalidInputError, check_array, check_int, check_radians
from planner.model import RobotModel, Section
from planner.robot import Robot


def check_config(config, n_sections: int | None = None, name: str = "config") -> np.ndarray:
    """Validate configurations ``(..., 3)`` or ``(..., n_sections, 3)`` of (s [m], kappa [1/m], phi [rad]).

    Raises
    ------
    InvalidInputError
        Wrong shape, non-finite values, s <= 0, kappa < 0, or a phi of more than a full turn
        (:data:`planner.errors.ANGLE_MAX`; almost always degrees).
    """
    dims = (3,) if n_sections is None else (n_sections, 3)
    arr = check_array(config, name, last_dims=dims)
    if any_true(arr[..., 0] <= 0):
        raise InvalidInputError(f"{name}: trunk length s must be > 0 m, got min {arr[..., 0].min():g}")
    if any_true(arr[..., 1] < 0):
        raise InvalidInputError(
            f"{name}: curvature kappa must be >= 0 1/m (bend the other way with phi + pi), "
            f"got min {arr[..., 1].min():g}"
        )
    check_radians(arr[..., 2], name, label=lambda index: _phi_label(name, index, n_sections is not None))
    return arr


def _phi_label(name: str, index: tuple[int, ...], per_section: bool) -> str:
    """``config[1, 2] (phi of section 2)``: the entry of a configuration array holding a phi."""
    what = f"phi of section {index[-1] + 1}" if per_section else "phi"
    return f"{name}[{', '.join(map(str, (*index, 2)))}] ({what})"


def check_section_lengths(lengths, n: int, name: str = "lengths") -> np.ndarray:
    """Lengths (..., n) as a C-contiguous (n, ...) array (cables first), checked finite and > 0."""
    if type(lengths) is np.ndarray and lengths.dtype == np.float64 and lengths.ndim and lengths.shape[-1] == n:
        own = np.ascontiguousarray(cables_first(lengths))  # first: the checks are cheaper on the copy too
        if np.isfinite(own).all() and not any_true(own <= 0):
            return own
    lengths = check_array(lengths, name, last_dims=(n,))
    if any_true(lengths <= 0):
        raise InvalidInputError(f"{name}: every length must be > 0 m, got min {lengths.min():g}")
    return np.ascontiguousarray(cables_first(lengths))


def _sections(robot) -> tuple[Section, ...]:
    if isinstance(robot, (Robot, RobotModel)):
        return robot.sections
    raise InvalidInputError(f"robot: expected a planner.Robot or planner.RobotModel, got {type(robot).__name__}")


def lengths_from_config(section: Section, config) -> np.ndarray:
    """Actuator/cable lengths of one section from its configuration.

    Parameters
    ----------
    section : Section
    config : array_like, shape (..., 3)
        (s [m], kappa [1/m], phi [rad]), kappa >= 0, |phi| <= 2 pi.

    Returns
    -------
    lengths : ndarray, shape (..., N)
        Length of every actuator/cable through the section (m).

    Raises
    ------
    InvalidInputError
        Bad configuration (also a phi of more than a full turn, almost always degrees: see
        :func:`check_config`), a tendon section bent more than 90 deg between guides,
        or a curvature so large that a cable length would be <= 0.
    """
    config = check_config(config)
    s, kappa, phi = config_columns(config)
    if section.is_tendon:
        bend = kappa * s / (2 * section.guides)
        if any_true(bend > np.pi / 2 * (1 + 1e-12)):  # slack: kappa = pi n / s computed in floating point
            raise InvalidInputError(
                f"config: a tendon section bends at most 90 deg between guides (kappa s <= pi n = "
                f"{np.pi * section.guides:.4g} rad), got kappa s up to {2 * section.guides * np.max(bend):.4g} rad"
            )
    lengths = lengths_through(section, s, kappa, phi, section.cos_psi, section.sin_psi)
    if any_true(lengths <= 0):
        raise InvalidInputError(
            f"config: curvature too large for the radius d = {section.radius:g} m: some cable would have a "
            f"length <= 0 (kappa d must stay < 1 toward every cable), got kappa up to {np.max(kappa):.4g} 1/m"
        )
    return cables_last(lengths)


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
    own = check_section_lengths(lengths, section.n_cables)
    s, kappa, phi = arc_from_lengths(section, own)
    config = np.empty((*own.shape[1:], 3))
    config[..., 0] = s
    config[..., 1] = kappa
    config[..., 2] = phi
    return config


def section_lengths_from_configs(robot, configs) -> np.ndarray:
    """Every section's cable lengths from every section's configuration.

    Parameters
    ----------
    robot : Robot or RobotModel
    configs : array_like, shape (..., n_sections, 3)
        (s, kappa, phi) per section.

    Returns
    -------
    lengths : ndarray, shape (..., n_sections, N)
        Per-section (untangled) lengths (m); see :func:`lengths_from_config`.
    """
    sections = _sections(robot)
    configs = check_array(configs, "config", last_dims=(len(sections), 3))
    return np.stack([lengths_from_config(sec, configs[..., j, :]) for j, sec in enumerate(sections)], axis=-2)


def configs_from_section_lengths(robot, lengths) -> np.ndarray:
    """Every section's configuration from every section's (untangled) cable lengths.

    Parameters
    ----------
    robot : Robot or RobotModel
    lengths : array_like, shape (..., n_sections, N)
        Per-section lengths (m).

    Returns
    -------
    configs : ndarray, shape (..., n_sections, 3)
        (s, kappa, phi) per section; see :func:`config_from_lengths`.
    """
    sections = _sections(robot)
    lengths = check_array(lengths, "lengths", last_dims=(len(sections), sections[0].n_cables))
    return np.stack([config_from_lengths(sec, lengths[..., j, :]) for j, sec in enumerate(sections)], axis=-2)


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
    return arc_transforms(*config_columns(config))


def section_frames(robot, config) -> np.ndarray:
    """Frames at the base of the robot and after every section (and its connector).

    Parameters
    ----------
    robot : Robot or RobotModel
    config : array_like, shape (..., n_sections, 3)

    Returns
    -------
    frames : ndarray, shape (..., n_sections + 1, 4, 4)
        ``frames[..., 0]`` is the identity (robot base); ``frames[..., j + 1]`` is
        the frame after section j and its rigid connector.
    """
    sections = _sections(robot)
    config = check_config(config, len(sections))
    base = np.broadcast_to(np.eye(4), (*config.shape[:-2], 4, 4))
    return np.stack([base, *chain_frames(sections, config)], axis=-3)


def tip_transform(robot, config) -> np.ndarray:
    """Tip frame of a multi-section robot (chained arcs and connectors).

    Parameters
    ----------
    robot : Robot or RobotModel
    config : array_like, shape (..., n_sections, 3)
        (s, kappa, phi) per section, base to tip (m, 1/m, rad; |phi| <= 2 pi).

    Returns
    -------
    T : ndarray, shape (..., 4, 4)
        Base-to-tip homogeneous transform; column 2 of the rotation is the
        backbone tangent at the tip.

    Raises
    ------
    InvalidInputError
        On a bad configuration (:func:`check_config`; a phi of more than a full turn is refused as degrees).
    """
    sections = _sections(robot)
    return chain_frames(sections, check_config(config, len(sections)))[-1]


def tip_position(robot, config) -> np.ndarray:
    """Tip position (m), shape (..., 3). See :func:`tip_transform`."""
    return tip_transform(robot, config)[..., :3, 3]


def backbone(robot, config, points_per_section: int = 20) -> np.ndarray:
    """Points along the backbone, base to tip.

    Parameters
    ----------
    robot : Robot or RobotModel
    config : array_like, shape (..., n_sections, 3)
    points_per_section : int
        Points sampled evenly in arc length on each section, both ends included
        (>= 2). Connectors are straight, so their end points suffice.

    Returns
    -------
    points : ndarray, shape (..., P, 3)
        ``P = n_sections * points_per_section + (number of sections with a
        connector)``; the first point is the base (origin), the last the tip (m).
    """
    points_per_section = check_int(points_per_section, "points_per_section", low=2)
    sections = _sections(robot)
    config = check_config(config, len(sections))
    frames = section_frames(robot, config)
    u = np.linspace(0.0, 1.0, points_per_section)
    pieces = []
    for j, section in enumerate(sections):
        s = config[..., j, 0][..., None] * u
        kappa = np.broadcast_to(config[..., j, 1][..., None], s.shape)
        phi = np.broadcast_to(config[..., j, 2][..., None], s.shape)
        local = arc_transforms(s, kappa, phi)[..., :, 3]  # (..., P, 4)
        base = frames[..., j, :, :]
        pieces.append(np.einsum("...ij,...pj->...pi", base, local)[..., :3])
        if section.connector:
            pieces.append(frames[..., j + 1, None, :3, 3])
    return np.concatenate(pieces, axis=-2)
