"""The safety check every setpoint passes before it leaves the planner.

Nothing that is not finite, or that breaks a section length limit or an
actuator travel limit, may be published to a controller or written as a
setpoint. :func:`limit_violations` is that check; it recomputes everything from
the tangled cable lengths themselves (untangling them), so it does not trust
whatever produced them.
"""

from __future__ import annotations

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import config_from_lengths, lengths_from_config
from planner.model import RobotModel
from planner.tangle import tangle, untangle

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
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        return [f"non-finite setpoint at index {tuple(int(i) for i in bad)}"]
    out = []
    for j, section in enumerate(model.sections):
        lo, hi = section.actuator_min, section.actuator_max
        if lo is not None and np.any(arr[..., j, :] < lo - tolerance):
            out.append(_first(arr[..., j, :] < lo - tolerance, arr[..., j, :], f"section {j + 1} actuator", "<", lo))
        if hi is not None and np.any(arr[..., j, :] > hi + tolerance):
            out.append(_first(arr[..., j, :] > hi + tolerance, arr[..., j, :], f"section {j + 1} actuator", ">", hi))
    try:
        lengths = untangle(model, arr)
    except InvalidInputError as exc:
        return [*out, f"setpoints do not untangle: {exc}"]
    for j, section in enumerate(model.sections):
        own = lengths[..., j, :]
        if np.any(own < section.length_min - tolerance):
            out.append(
                _first(own < section.length_min - tolerance, own, f"section {j + 1} length", "<", section.length_min)
            )
        if np.any(own > section.length_max + tolerance):
            out.append(
                _first(own > section.length_max + tolerance, own, f"section {j + 1} length", ">", section.length_max)
            )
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
