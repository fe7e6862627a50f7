"""Constant-curvature kinematics: lengths <-> (s, kappa, phi), frames and backbones.

Conventions (see the README): SI units; a section's configuration is
``(s, kappa, phi)`` with trunk length s (m), curvature kappa >= 0 (1/m) and
bending direction phi (rad) in the common no-twist frame. One arc is
``T = Rz(phi) Ry(-kappa s) Rz(-phi)`` with the translation of the paper's
eq. (15); the tip frame's z axis is the backbone tangent.

Internally every formula is written in Cartesian curvature
``(kx, ky) = kappa (cos phi, sin phi)``, which is analytic everywhere including
kappa = 0, once for numpy and CasADi alike (:mod:`planner._backend`).

The numpy functions run on one setpoint at control rate as well as on batches,
so their fixed per-call cost matters: inputs are validated once at the public
entry and the internal helpers (``_config_parts``, ``_cable_lengths``,
``_arc_transform``, ``_frames``) trust their arguments; per-section constants
are computed once (:func:`_psi_cs`); branches that only matter at zero
curvature are evaluated only when some entry needs them. Every value is the
same expression, evaluated in the same order, as the plain formulas.
"""

from __future__ import annotations

import numpy as np

from planner._backend import _SERIES_BELOW, NumpyOps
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
    return _polygon_length_expr(ops, s, kx, ky, guides) * _cable_factor_expr(kx, ky, radius, np.cos(psi), np.sin(psi))


def _polygon_length_expr(ops, s, kx, ky, guides):
    """``s * sinc(kappa s / (2n))``: the length of every cable of a straight section (the first factor of
    :func:`cable_length_expr`)."""
    return s * guide_factor(ops, s, kx * kx + ky * ky, guides)


def _cable_factor_expr(kx, ky, radius, cos_psi, sin_psi):
    """``1 + d (kx cos psi + ky sin psi)``: the second factor of :func:`cable_length_expr`."""
    return 1.0 + radius * (kx * cos_psi + ky * sin_psi)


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
# numpy internals
#
# Inputs are validated by the public functions only. Batches are computed with
# the cables axis first, lengths (N, ...) and (n_sections, N, ...), in
# C-contiguous copies: numpy runs an element-wise operation in memory order, so
# on (..., N) data it runs N-long inner loops, slow for N = 3. For one sample
# this is the public layout itself, and per-sample values are numpy scalars,
# which cost a fraction of 0-d arrays.
# ---------------------------------------------------------------------------


class _PerObject:
    """Constants derived from an immutable object (a frozen Section or RobotModel), built once per object.

    Keyed by identity rather than equality: hashing a frozen dataclass hashes
    every field on every call (microseconds for a model), an ``id()`` lookup is
    ~50 ns. An entry keeps its object alive, so the id cannot be reused while it
    is cached; the cache is emptied when it holds ``size`` objects.
    """

    def __init__(self, build, size: int = 256):
        self._build = build
        self._size = size
        self._entries: dict[int, tuple[object, object]] = {}

    def __call__(self, obj):
        entry = self._entries.get(id(obj))
        if entry is None or entry[0] is not obj:
            if len(self._entries) >= self._size:
                self._entries.clear()
            entry = (obj, self._build(obj))
            self._entries[id(obj)] = entry
        return entry[1]


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _build_psi_cs(section: Section) -> tuple[np.ndarray, np.ndarray]:
    psi = section.psi
    return _readonly(np.cos(psi)), _readonly(np.sin(psi))


#: ``(cos psi, sin psi)`` of a section's cable angles, shape (N,) each (read-only).
_psi_cs = _PerObject(_build_psi_cs)


def _any(mask) -> bool:
    """``mask.any()`` for a boolean array or scalar, at the lowest cost for either."""
    return bool(np.count_nonzero(mask)) if isinstance(mask, np.ndarray) else bool(mask)


def _replace(mask, value: float, x):
    """``np.where(mask, value, x)``, without the copy when no entry is masked (the usual case)."""
    return np.where(mask, value, x) if _any(mask) else x


class _FastNumpyOps(NumpyOps):
    """:class:`NumpyOps` that evaluates each branch of ``sinc_sqrt`` only where it is used.

    Entry by entry the same values as ``NumpyOps.sinc_sqrt`` (which selects with ``np.where``).
    """

    @staticmethod
    def sinc_sqrt(q):
        """sin(sqrt(q))/sqrt(q) for q >= 0, analytic at q = 0."""
        small = q < _SERIES_BELOW**2
        if isinstance(small, np.ndarray):
            count, size = np.count_nonzero(small), small.size
        else:
            count, size = int(small), 1
        if count == 0:
            r = np.sqrt(q)
            return np.sin(r) / r
        if count == size:
            return 1.0 - q / 6.0 + q * q / 120.0
        guarded = np.array(q, dtype=float)
        guarded[small] = 1.0
        r = np.sqrt(guarded)
        out = np.sin(r) / r
        q = q[small]
        out[small] = 1.0 - q / 6.0 + q * q / 120.0
        return out


_NP = _FastNumpyOps()


def _as_finite(value, name: str, last_dims: tuple[int, ...]) -> np.ndarray:
    """:func:`planner.errors.as_finite_array`, with a shortcut for float arrays that pass it as they are."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape[value.ndim - len(last_dims) :] == last_dims
        and np.isfinite(value).all()
    ):
        return value
    return as_finite_array(value, name, last_dims=last_dims)


def _cables_first(x: np.ndarray) -> np.ndarray:
    """View (N, ...) of lengths (..., N)."""
    return x if x.ndim < 2 else x.transpose(x.ndim - 1, *range(x.ndim - 1))


def _cables_last(x: np.ndarray) -> np.ndarray:
    """C-contiguous lengths (..., N) from (N, ...)."""
    return x if x.ndim < 2 else np.ascontiguousarray(x.transpose(*range(1, x.ndim), 0))


def _columns(config: np.ndarray):
    """(s, kappa, phi) of configurations (..., 3); numpy scalars for one (much cheaper than 0-d arrays)."""
    if config.ndim == 1:
        return config[0], config[1], config[2]
    return config[..., 0], config[..., 1], config[..., 2]


def _sum_first(x: np.ndarray):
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


# ---------------------------------------------------------------------------
# Public numpy API
# ---------------------------------------------------------------------------


def check_config(config, n_sections: int | None = None, name: str = "config") -> np.ndarray:
    """Validate configurations ``(..., 3)`` or ``(..., n_sections, 3)`` of (s, kappa, phi)."""
    dims = (3,) if n_sections is None else (n_sections, 3)
    arr = _as_finite(config, name, dims)
    if _any(arr[..., 0] <= 0):
        raise InvalidInputError(f"{name}: trunk length s must be > 0 m, got min {arr[..., 0].min():g}")
    if _any(arr[..., 1] < 0):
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
    s, kappa, phi = _columns(config)
    if section.is_tendon:
        bend = kappa * s / (2 * section.guides)
        if _any(bend > np.pi / 2 * (1 + 1e-12)):  # slack: kappa = pi n / s computed in floating point
            raise InvalidInputError(
                f"config: a tendon section bends at most 90 deg between guides (kappa s <= pi n = "
                f"{np.pi * section.guides:.4g} rad), got kappa s up to {2 * section.guides * bend.max():.4g} rad"
            )
    lengths = _cable_lengths(section, s, kappa, phi, *_psi_cs(section))
    if _any(lengths <= 0):
        raise InvalidInputError(
            f"config: curvature too large for the radius d = {section.radius:g} m: some cable would have a "
            f"length <= 0 (kappa d must stay < 1 toward every cable), got kappa up to {kappa.max():.4g} 1/m"
        )
    return _cables_last(lengths)


def _cable_lengths(section: Section, s, kappa, phi, cos_psi, sin_psi) -> np.ndarray:
    """Lengths (P, ...) through ``section`` (configuration s, kappa, phi of shape (...)) of cables at
    the angles with cosines/sines (P,); no validation.

    :func:`cable_length_expr`, its cable-independent factor evaluated once per configuration.
    """
    kx = kappa * np.cos(phi)
    ky = kappa * np.sin(phi)
    polygon = _polygon_length_expr(_NP, s, kx, ky, section.guides)
    if kx.ndim:  # cables along the first axis
        cos_psi = cos_psi.reshape(-1, *(1,) * kx.ndim)
        sin_psi = sin_psi.reshape(-1, *(1,) * kx.ndim)
    return polygon * _cable_factor_expr(kx, ky, section.radius, cos_psi, sin_psi)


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
    own = _checked_lengths(lengths, section.n_cables)
    s, kappa, phi = _config_parts(section, own)
    config = np.empty((*own.shape[1:], 3))
    config[..., 0] = s
    config[..., 1] = kappa
    config[..., 2] = phi
    return config


def _checked_lengths(lengths, n: int) -> np.ndarray:
    """Lengths (..., n) as a C-contiguous (n, ...) array, checked finite and > 0 (errors of config_from_lengths)."""
    if type(lengths) is np.ndarray and lengths.dtype == np.float64 and lengths.ndim and lengths.shape[-1] == n:
        own = np.ascontiguousarray(_cables_first(lengths))  # first: the checks are cheaper on the copy too
        if np.isfinite(own).all() and not _any(own <= 0):
            return own
    lengths = as_finite_array(lengths, "lengths", last_dims=(n,))
    if _any(lengths <= 0):
        raise InvalidInputError(f"lengths: every length must be > 0 m, got min {lengths.min():g}")
    return np.ascontiguousarray(_cables_first(lengths))


def _config_parts(section: Section, lengths: np.ndarray):
    """(s, kappa, phi) from lengths (N, ...) (cables first) checked finite and > 0; each of shape (...)."""
    n = section.n_cables
    cos_psi, sin_psi = _psi_cs(section)
    mean = _sum_first(lengths) / n
    # z = sum_i l_i exp(j psi_i) = sum_i (l_i - l_1) exp(j psi_i) since the angles are equally
    # spaced. Subtracting the first length (not the mean, whose rounding differs from the common
    # value) makes equal lengths give exactly z = 0, hence kappa = 0 and phi = 0.
    # The products on rows (..., N), as in the plain formula: matrix products round differently in
    # other layouts (BLAS kernels).
    dev = _cables_last(lengths - lengths[0])
    zx = dev @ cos_psi
    zy = dev @ sin_psi
    r = np.hypot(zx, zy)
    phi = np.arctan2(zy, zx)
    phi = _replace(phi <= -np.pi, np.pi, phi)
    phi = _replace(r == 0.0, 0.0, phi)
    kappa = 2.0 * r / (n * section.radius * mean)
    if not section.is_tendon:
        return mean, kappa, phi
    x = kappa * mean / (2.0 * section.guides)
    if _any(x > 1.0):
        raise InvalidInputError(
            "lengths: the cable length differences are too large for any arc through "
            f"{section.guides} guides (kappa * mean / (2 n) = {x.max():.4g} > 1)"
        )
    return mean * _asinc(x), kappa, phi


def _asinc(x):
    """arcsin(x)/x for 0 <= x <= 1, 1 at 0."""
    small = x < 1e-4
    if _any(small):
        x = np.asarray(x, dtype=float)
        xs = np.where(small, 1.0, x)
        return np.where(small, 1.0 + x * x / 6.0 + 3.0 * x**4 / 40.0, np.arcsin(np.minimum(xs, 1.0)) / xs)
    if _any(x > 1.0):  # round-off above the domain
        return np.arcsin(np.minimum(x, 1.0)) / x
    return np.arcsin(x) / x


def section_lengths_from_configs(model: RobotModel, configs) -> np.ndarray:
    """Every section's cable lengths from every section's configuration.

    Parameters
    ----------
    model : RobotModel
    configs : array_like, shape (..., n_sections, 3)
        (s, kappa, phi) per section.

    Returns
    -------
    lengths : ndarray, shape (..., n_sections, N)
        Per-section (untangled) lengths (m); see :func:`lengths_from_config`.
    """
    configs = np.asarray(configs, dtype=float)
    if configs.ndim < 2 or configs.shape[-2] != model.n_sections:
        raise InvalidInputError(f"config: expected shape (..., {model.n_sections}, 3), got {configs.shape}")
    return np.stack([lengths_from_config(sec, configs[..., j, :]) for j, sec in enumerate(model.sections)], axis=-2)


def configs_from_section_lengths(model: RobotModel, lengths) -> np.ndarray:
    """Every section's configuration from every section's (untangled) cable lengths.

    Parameters
    ----------
    model : RobotModel
    lengths : array_like, shape (..., n_sections, N)
        Per-section lengths (m).

    Returns
    -------
    configs : ndarray, shape (..., n_sections, 3)
        (s, kappa, phi) per section; see :func:`config_from_lengths`.
    """
    lengths = np.asarray(lengths, dtype=float)
    if lengths.ndim < 2 or lengths.shape[-2] != model.n_sections:
        raise InvalidInputError(
            f"lengths: expected shape (..., {model.n_sections}, {model.n_cables}), got {lengths.shape}"
        )
    return np.stack([config_from_lengths(sec, lengths[..., j, :]) for j, sec in enumerate(model.sections)], axis=-2)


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
    return _arc_transform(*_columns(config))


_LAST_ROW = _readonly(np.array([0.0, 0.0, 0.0, 1.0]))


def _arc_transform(s, kappa, phi) -> np.ndarray:
    """Transforms (..., 4, 4) of arcs (s, kappa, phi), each of shape (...); no validation."""
    kx = kappa * np.cos(phi)
    ky = kappa * np.sin(phi)
    rot, pos = arc_entries(_NP, s, kx, ky)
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


def _frames(model: RobotModel, config: np.ndarray) -> list[np.ndarray]:
    """Frames (..., 4, 4) after every section and its connector, of checked configurations."""
    frames = []
    for j, section in enumerate(model.sections):
        A = _arc_transform(*_columns(config[..., j, :]))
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
        return _frames_by_products(model, config)
    return frames


def _frames_by_products(model: RobotModel, config: np.ndarray) -> list[np.ndarray]:
    """:func:`_frames` as the plain products ``I @ A_0 @ C_0 @ A_1 ...``: the same when finite; for
    overflowing configurations it keeps the products' NaN/inf pattern, which the shortcuts change."""
    T = np.broadcast_to(np.eye(4), (*config.shape[:-2], 4, 4))
    frames = []
    for j, section in enumerate(model.sections):
        T = T @ _arc_transform(*_columns(config[..., j, :]))
        if section.connector:
            translation = np.eye(4)
            translation[2, 3] = section.connector
            T = T @ translation
        frames.append(T)
    return frames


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
    base = np.broadcast_to(np.eye(4), (*config.shape[:-2], 4, 4))
    return np.stack([base, *_frames(model, config)], axis=-3)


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
    return _frames(model, check_config(config, model.n_sections))[-1]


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
