"""Vectorised numpy cores of the arc formulas, for arguments already validated.

The public functions of :mod:`planner.kinematics` and :mod:`planner.tangle`
validate their input once and then call these. They run on one setpoint at
control rate as well as on batches, so their fixed per-call cost matters:

* batches are computed with the cables axis first, lengths (N, ...) (and
  sections first, (n_sections, N, ...), in the tangle), in C-contiguous copies:
  numpy runs an element-wise operation in memory order, so on (..., N) data it
  would run N-long inner loops, slow for N = 3;
* one sample is computed on numpy scalars, which cost a fraction of 0-d arrays;
* branches that only matter at zero curvature run only when some entry needs them.

Every value is the same expression, evaluated in the same order, as the plain
formulas of :mod:`planner.formulas`.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInputError
from planner.formulas import NP, arc_entries, cable_factor_expr, polygon_length_expr
from planner.model import Section

_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_LAST_ROW.setflags(write=False)


def any_true(mask) -> bool:
    """``mask.any()`` for a boolean array or scalar, at the lowest cost for either."""
    return bool(np.count_nonzero(mask)) if isinstance(mask, np.ndarray) else bool(mask)


def replace_where(mask, value: float, x):
    """``np.where(mask, value, x)``, without the copy when no entry is masked (the usual case)."""
    return np.where(mask, value, x) if any_true(mask) else x


def cables_first(x: np.ndarray) -> np.ndarray:
    """View (N, ...) of lengths (..., N)."""
    return x if x.ndim < 2 else x.transpose(x.ndim - 1, *range(x.ndim - 1))


def cables_last(x: np.ndarray) -> np.ndarray:
    """C-contiguous lengths (..., N) from (N, ...)."""
    return x if x.ndim < 2 else np.ascontiguousarray(x.transpose(*range(1, x.ndim), 0))


def sections_first(x: np.ndarray) -> np.ndarray:
    """View (n_sections, N, ...) of lengths (..., n_sections, N)."""
    return x if x.ndim == 2 else x.transpose(x.ndim - 2, x.ndim - 1, *range(x.ndim - 2))


def sections_last(x: np.ndarray) -> np.ndarray:
    """C-contiguous lengths (..., n_sections, N) from (n_sections, N, ...)."""
    return x if x.ndim == 2 else np.ascontiguousarray(x.transpose(*range(2, x.ndim), 0, 1))


def config_columns(config: np.ndarray):
    """(s, kappa, phi) of configurations (..., 3); numpy scalars for one (much cheaper than 0-d arrays)."""
    if config.ndim == 1:
        return config[0], config[1], config[2]
    return config[..., 0], config[..., 1], config[..., 2]


def sum_first(x: np.ndarray):
    """``np.moveaxis(x, 0, -1).sum(axis=-1)`` bit for bit, as numpy sums a C-contiguous last axis.

    numpy adds fewer than 8 terms left to right (more in pairwise blocks), so short sums
    are done term by term, along the samples.
    """
    if len(x) >= 8:
        return np.ascontiguousarray(np.moveaxis(x, 0, -1)).sum(axis=-1)
    total = x[0] + x[1]
    for row in x[2:]:
        total = total + row
    return total


def lengths_through(section: Section, s, kappa, phi, cos_psi, sin_psi) -> np.ndarray:
    """Lengths (P, ...) through ``section`` of the cables at the angles with cosines/sines (P,).

    The section's configuration s, kappa, phi has shape (...). :func:`planner.formulas.cable_length_expr`,
    its cable-independent factor evaluated once per configuration.
    """
    kx = kappa * np.cos(phi)
    ky = kappa * np.sin(phi)
    polygon = polygon_length_expr(NP, s, kx, ky, section.guides)
    if kx.ndim:  # cables along the first axis
        cos_psi = cos_psi.reshape(-1, *(1,) * kx.ndim)
        sin_psi = sin_psi.reshape(-1, *(1,) * kx.ndim)
    return polygon * cable_factor_expr(kx, ky, section.radius, cos_psi, sin_psi)


def arc_from_lengths(section: Section, lengths: np.ndarray):
    """(s, kappa, phi), each of shape (...), from lengths (N, ...) (cables first), finite and > 0.

    Raises
    ------
    InvalidInputError
        If no arc through the section's guides has these lengths.
    """
    n = section.n_cables
    mean = sum_first(lengths) / n
    # z = sum_i l_i exp(j psi_i) = sum_i (l_i - l_1) exp(j psi_i) since the angles are equally
    # spaced. Subtracting the first length (not the mean, whose rounding differs from the common
    # value) makes equal lengths give exactly z = 0, hence kappa = 0 and phi = 0.
    # The products on rows (..., N), as in the plain formula: matrix products round differently in
    # other layouts (BLAS kernels).
    dev = cables_last(lengths - lengths[0])
    zx = dev @ section.cos_psi
    zy = dev @ section.sin_psi
    r = np.hypot(zx, zy)
    phi = np.arctan2(zy, zx)
    phi = replace_where(phi <= -np.pi, np.pi, phi)
    phi = replace_where(r == 0.0, 0.0, phi)
    kappa = 2.0 * r / (n * section.radius * mean)
    if not section.is_tendon:
        return mean, kappa, phi
    x = kappa * mean / (2.0 * section.guides)
    if any_true(x > 1.0):
        raise InvalidInputError(
            "lengths: the cable length differences are too large for any arc through "
            f"{section.guides} guides (kappa * mean / (2 n) = {np.max(x):.4g} > 1)"
        )
    return mean * asinc(x), kappa, phi


def asinc(x):
    """arcsin(x)/x for 0 <= x <= 1, 1 at 0."""
    small = x < 1e-4
    if any_true(small):
        x = np.asarray(x, dtype=float)
        xs = np.where(small, 1.0, x)
        return np.where(small, 1.0 + x * x / 6.0 + 3.0 * x**4 / 40.0, np.arcsin(np.minimum(xs, 1.0)) / xs)
    if any_true(x > 1.0):  # round-off above the domain
        return np.arcsin(np.minimum(x, 1.0)) / x
    return np.arcsin(x) / x


def arc_transforms(s, kappa, phi) -> np.ndarray:
    """Transforms (..., 4, 4) of arcs (s, kappa, phi), each of shape (...)."""
    kx = kappa * np.cos(phi)
    ky = kappa * np.sin(phi)
    rot, pos = arc_entries(NP, s, kx, ky)
    shape = np.shape(s)
    if not shape:  # one transform: one array from the 16 numbers
        return np.array([*rot[0], pos[0], *rot[1], pos[1], *rot[2], pos[2], 0.0, 0.0, 0.0, 1.0]).reshape(4, 4)
    T = np.empty((4, 4, *shape))  # entries first: contiguous writes, then one transposing copy
    for i in range(3):
        for j in range(3):
            T[i, j] = rot[i][j]
        T[i, 3] = pos[i]
    T[3] = _LAST_ROW.reshape(4, *(1,) * len(shape))
    return np.ascontiguousarray(T.transpose(*range(2, T.ndim), 0, 1))


def chain_frames(sections: tuple[Section, ...], config: np.ndarray) -> list[np.ndarray]:
    """Frames (..., 4, 4) after every section and its connector, of configurations (..., n, 3)."""
    frames = []
    for j, section in enumerate(sections):
        A = arc_transforms(*config_columns(config[..., j, :]))
        if frames:
            T = frames[-1] @ A
        else:
            T = A
            T += 0.0  # identity @ A exactly: the product turns -0.0 into +0.0
        if section.connector:  # T @ (translation by the connector along z), row by row (cheaper than a block)
            for i in range(3):
                T[..., i, 3] += section.connector * T[..., i, 2]
        frames.append(T)
    # A non-finite entry never turns finite again, so a finite tip means every frame was finite.
    if not np.isfinite(frames[-1]).all():
        return _frames_by_products(sections, config)
    return frames


def _frames_by_products(sections, config: np.ndarray) -> list[np.ndarray]:
    """:func:`chain_frames` as the plain products ``I @ A_0 @ C_0 @ A_1 ...``: the same when finite; for
    overflowing configurations it keeps the products' NaN/inf pattern, which the shortcuts change."""
    T = np.broadcast_to(np.eye(4), (*config.shape[:-2], 4, 4))
    frames = []
    for j, section in enumerate(sections):
        T = T @ arc_transforms(*config_columns(config[..., j, :]))
        if section.connector:
            translation = np.eye(4)
            translation[2, 3] = section.connector
            T = T @ translation
        frames.append(T)
    return frames
