"""The safety check every setpoint passes before it leaves the planner.

Nothing that is not finite, or that breaks a section length limit or an
actuator travel limit, may be published to a controller or written as a
setpoint. :func:`limit_violations` is that check; it recomputes everything from
the tangled cable lengths themselves (untangling them), so it does not trust
whatever produced them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import (
    _any,
    _PerObject,
    _readonly,
    config_from_lengths,
    lengths_from_config,
    section_lengths_from_configs,
)
from planner.model import RobotModel
from planner.tangle import _check_positive, _sections_first, _sections_last, _untangle, tangle

# Numerical slack (m) allowed on every length limit: far below any actuator's
# resolution, far above floating-point round-off of the tangle map.
LIMIT_TOLERANCE = 1e-9
# With N > 3 cables a section's lengths must lie on a constant-curvature arc (for
# four cables l1 + l3 = l2 + l4); largest allowed deviation (m).
ARC_TOLERANCE = 1e-6


def limit_violations(model: RobotModel, cable_lengths, *, tolerance: float = LIMIT_TOLERANCE) -> list[str]:
    """Every way a batch of tangled cable setpoints breaks the model's limits.

    Parameters
    ----------
    model : RobotModel
    cable_lengths : array_like, shape (..., n_sections, N)
        Tangled cable lengths at the actuators (m).
    tolerance : float
        Slack on every limit (m).

    Returns
    -------
    violations : list of str
        Empty when every setpoint is finite and inside every box; otherwise one
        message per kind of violation, naming the section, cable and sample.
    """
    arr = np.asarray(cable_lengths, dtype=float)
    want = (model.n_sections, model.n_cables)
    if arr.ndim < 2 or arr.shape[-2:] != want:
        return [f"setpoint shape {arr.shape} does not end in {want}"]
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        return [f"non-finite setpoint at index {tuple(int(i) for i in bad)}"]
    # Computed sections first, (n_sections, N) or (n_sections, N, samples); every box is checked for all
    # sections at once, and only when one is broken do the per-section loops write the messages.
    lengths = _sections_first(arr.reshape(-1, *want) if arr.ndim > 3 else arr).copy()
    act_lo, act_hi, len_lo, len_hi = _boxes(model).bounds(tolerance, lengths.ndim)
    out = []
    if act_lo is not None and _outside(lengths, act_lo, act_hi):
        for j, section in enumerate(model.sections):
            lo, hi, own = section.actuator_min, section.actuator_max, arr[..., j, :]
            if lo is not None and np.any(own < lo - tolerance):
                out.append(_first(own < lo - tolerance, own, f"section {j + 1} actuator", "<", lo))
            if hi is not None and np.any(own > hi + tolerance):
                out.append(_first(own > hi + tolerance, own, f"section {j + 1} actuator", ">", hi))
    try:
        _check_positive(lengths, "cable_lengths")
        lengths = _untangle(model, lengths)
    except InvalidInputError as exc:
        return [*out, f"setpoints do not untangle: {exc}"]
    inside = not _outside(lengths, len_lo, len_hi)
    if inside and model.n_cables <= 3:
        return out  # the usual case: nothing more to check, no message to write
    lengths = _sections_last(lengths).reshape(arr.shape)
    if not inside:
        for j, section in enumerate(model.sections):
            lo, hi, own = section.length_min, section.length_max, lengths[..., j, :]
            if np.any(own < lo - tolerance):
                out.append(_first(own < lo - tolerance, own, f"section {j + 1} length", "<", lo))
            if np.any(own > hi + tolerance):
                out.append(_first(own > hi + tolerance, own, f"section {j + 1} length", ">", hi))
    if model.n_cables > 3:
        for j, section in enumerate(model.sections):
            own = lengths[..., j, :]
            arc = lengths_from_config(section, config_from_lengths(section, own))
            off = np.abs(arc - own).max() if own.size else 0.0
            if off > ARC_TOLERANCE:
                out.append(
                    f"section {j + 1} lengths are {off:.3g} m away from any constant-curvature arc "
                    f"(allowed {ARC_TOLERANCE:g} m with {model.n_cables} cables)"
                )
    return out


@dataclass(frozen=True, eq=False)
class _Boxes:
    """Per-section limits as arrays (n_sections, 1); a missing actuator limit is -inf / +inf."""

    length_min: np.ndarray
    length_max: np.ndarray
    actuator_min: np.ndarray | None  # None: no section has an actuator limit
    actuator_max: np.ndarray | None
    _bounds: dict = field(default_factory=dict, repr=False)

    def bounds(self, tolerance: float, ndim: int) -> tuple:
        """``(actuator_min - tol, actuator_max + tol, length_min - tol, length_max + tol)``, shaped to
        broadcast against lengths (n_sections, N) (``ndim`` 2) or (n_sections, N, samples) (3)."""
        try:
            return self._bounds[tolerance, ndim]
        except KeyError:
            pass
        except TypeError:  # an unhashable tolerance (an array): not cached
            return self._shifted(tolerance, ndim)
        if len(self._bounds) >= 8:
            self._bounds.clear()
        self._bounds[tolerance, ndim] = bounds = self._shifted(tolerance, ndim)
        return bounds

    def _shifted(self, tolerance, ndim: int) -> tuple:
        expand = (slice(None), slice(None)) + (None,) * (ndim - 2)
        lo_a = None if self.actuator_min is None else (self.actuator_min - tolerance)[expand]
        hi_a = None if self.actuator_max is None else (self.actuator_max + tolerance)[expand]
        return lo_a, hi_a, (self.length_min - tolerance)[expand], (self.length_max + tolerance)[expand]


def _build_boxes(model: RobotModel) -> _Boxes:
    def column(values):
        return _readonly(np.array(values, dtype=float)[:, None])

    sections = model.sections
    length_min = column([s.length_min for s in sections])
    length_max = column([s.length_max for s in sections])
    if all(s.actuator_min is None and s.actuator_max is None for s in sections):
        return _Boxes(length_min, length_max, None, None)
    actuator_min = column([-np.inf if s.actuator_min is None else s.actuator_min for s in sections])
    actuator_max = column([np.inf if s.actuator_max is None else s.actuator_max for s in sections])
    return _Boxes(length_min, length_max, actuator_min, actuator_max)


_boxes = _PerObject(_build_boxes)


def _outside(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether any of ``values`` is below ``lo`` or above ``hi``."""
    return _any((values < lo) | (values > hi))


def section_length_violations(model: RobotModel, section_lengths, *, tolerance: float = LIMIT_TOLERANCE) -> list[str]:
    """Like :func:`limit_violations` for untangled per-section lengths ``(..., n_sections, N)``."""
    arr = np.asarray(section_lengths, dtype=float)
    if not np.all(np.isfinite(arr)):
        return ["non-finite section length"]
    try:
        cables = tangle(model, arr)
    except InvalidInputError as exc:
        return [f"section lengths do not tangle: {exc}"]
    return limit_violations(model, cables, tolerance=tolerance)


def _first(mask: np.ndarray, values: np.ndarray, what: str, op: str, limit: float) -> str:
    index = tuple(int(i) for i in np.argwhere(mask)[0])
    value = float(values[index])
    where = f" at sample {index[:-1]}" if len(index) > 1 else ""
    return f"{what} {index[-1] + 1}{where}: {value:.6g} m {op} limit {limit:.6g} m"


def configs_within_limits(model: RobotModel, configs, *, tolerance: float = 0.0) -> np.ndarray:
    """Which configurations keep every length and actuator limit (a mask, no messages).

    Parameters
    ----------
    model : RobotModel
    configs : array_like, shape (..., n_sections, 3)
        (s, kappa, phi) per section; entries that are not finite, have s <= 0,
        kappa < 0 or (tendon) bend more than 90 deg between guides are simply
        ``False``, not errors.
    tolerance : float
        Slack on every limit (m).

    Returns
    -------
    ok : ndarray of bool, shape (...)
    """
    configs = np.asarray(configs, dtype=float)
    if configs.ndim < 2 or configs.shape[-2:] != (model.n_sections, 3):
        raise InvalidInputError(f"configs: expected shape (..., {model.n_sections}, 3), got {configs.shape}")
    s, kappa = configs[..., 0], configs[..., 1]
    ok = np.all(np.isfinite(configs), axis=(-2, -1))
    with np.errstate(invalid="ignore"):
        ok &= np.all((s > 0) & (kappa >= 0), axis=-1)
        for j, sec in enumerate(model.sections):
            if sec.is_tendon:
                ok &= kappa[..., j] * s[..., j] <= np.pi * sec.guides
            # A curvature too large for the radius gives a cable length <= 0: outside every box.
            bend = 1.0 + kappa[..., j, None] * sec.radius * np.cos(sec.psi - configs[..., j, 2, None])
            ok &= np.all(bend > 0, axis=-1)
    safe = np.where(ok[..., None, None], configs, model.straight_config())
    lengths = section_lengths_from_configs(model, safe)
    cables = tangle(model, lengths)
    for j, sec in enumerate(model.sections):
        own = lengths[..., j, :]
        ok &= np.all((own >= sec.length_min - tolerance) & (own <= sec.length_max + tolerance), axis=-1)
        if sec.actuator_min is not None:
            ok &= np.all(cables[..., j, :] >= sec.actuator_min - tolerance, axis=-1)
        if sec.actuator_max is not None:
            ok &= np.all(cables[..., j, :] <= sec.actuator_max + tolerance, axis=-1)
    return ok
