"""The feasibility contract: which shapes keep every limit, as a mask or as messages, from one code path.

A shape is feasible when

* every per-section (untangled) cable length lies in ``[length_min, length_max]``
  of its section, within :data:`LENGTH_TOLERANCE`;
* for tendon robots, every tangled length at the actuator lies in
  ``[actuator_min, actuator_max]`` where the model gives them, within
  :data:`LENGTH_TOLERANCE`;
* with more than three cables per section, each section's lengths are those of
  a constant-curvature arc (N - 3 linear conditions, e.g. l1 + l3 = l2 + l4),
  within :data:`ARC_TOLERANCE`;
* everything is finite (and, for configurations, s > 0, kappa >= 0, at most
  90 deg of bend between two guides).

:func:`limit_report` evaluates these checks on arrays of section and cable
lengths; the masks (``*_feasible``) and the messages (``*_violations``) are
both read off its result. :func:`planner.safety.limit_violations`, the last gate
before anything is published, untangles measured-or-planned cable lengths
itself and then calls the same report.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planner.arcs import any_true, sections_first, sections_last
from planner.errors import InvalidInputError, check_array
from planner.kinematics import section_lengths_from_configs
from planner.robot import BoxBounds, Robot, as_robot
from planner.tangle import tangle
from planner.tolerances import ARC_TOLERANCE, LENGTH_TOLERANCE


class LimitReport(NamedTuple):
    """Outcome of every check on a batch of shapes (see :func:`limit_report`); immutable.

    Attributes
    ----------
    ok : ndarray of bool, shape (...), or bool for one shape
        Per shape: every check passed.
    below_length, above_length : ndarray of bool, shape (..., n_sections, N) or None
        Section lengths outside their box (None: every shape feasible).
    below_actuator, above_actuator : ndarray of bool, shape (..., n_sections, N) or None
        Tangled lengths outside the actuator travel (None: every shape feasible, or no travel limits).
    off_arc : ndarray of float, shape (..., n_sections) or None
        Distance of each section from its nearest arc (m); None for N = 3 or when
        every section of every shape is within :data:`ARC_TOLERANCE` of its arc.
    section_lengths, cable_lengths : ndarray, shape (..., n_sections, N)
        The lengths that were checked (m).
    """

    ok: np.ndarray | bool
    below_length: np.ndarray | None
    above_length: np.ndarray | None
    below_actuator: np.ndarray | None
    above_actuator: np.ndarray | None
    off_arc: np.ndarray | None
    section_lengths: np.ndarray
    cable_lengths: np.ndarray

    def messages(self, robot: Robot) -> list[str]:
        """One message per kind of violation, naming the section, cable, sample, value and limit."""
        out = []
        checks = (
            (self.below_actuator, self.cable_lengths, "actuator", "<", robot.actuator_min),
            (self.above_actuator, self.cable_lengths, "actuator", ">", robot.actuator_max),
            (self.below_length, self.section_lengths, "length", "<", robot.length_min),
            (self.above_length, self.section_lengths, "length", ">", robot.length_max),
        )
        for mask, values, what, op, limits in checks:
            if mask is not None and any_true(mask):
                index = tuple(int(i) for i in np.argwhere(mask)[0])
                *sample, j, i = index
                where = f" at sample {tuple(sample)}" if sample else ""
                out.append(
                    f"section {j + 1} {what} {i + 1}{where}: {float(values[index]):.6g} m {op} limit "
                    f"{float(limits[j]):.6g} m"
                )
        if self.off_arc is not None:
            index = tuple(int(i) for i in np.argwhere(self.off_arc > ARC_TOLERANCE)[0])
            *sample, j = index
            where = f" at sample {tuple(sample)}" if sample else ""
            out.append(
                f"section {j + 1} lengths{where} are {float(self.off_arc[index]):.3g} m away from any "
                f"constant-curvature arc (allowed {ARC_TOLERANCE:g} m with {robot.n_cables} cables)"
            )
        return out


def limit_report(
    robot: Robot, section_lengths: np.ndarray, cable_lengths: np.ndarray, *, tolerance: float = LENGTH_TOLERANCE
) -> LimitReport:
    """Check shapes given by both their section lengths and their tangled lengths (no validation).

    Parameters
    ----------
    robot : Robot
    section_lengths, cable_lengths : ndarray, shape (..., n_sections, N)
        Finite per-section and tangled lengths of the same shapes (m).
    tolerance : float
        Slack on every length and travel limit (m); the arc condition always
        uses :data:`ARC_TOLERANCE`.

    Returns
    -------
    LimitReport
    """
    return report_sections_first(
        robot, sections_first(section_lengths), sections_first(cable_lengths), tolerance, section_lengths, cable_lengths
    )


def report_sections_first(robot: Robot, L, C, tolerance: float, section_lengths=None, cable_lengths=None):
    """:func:`limit_report` of lengths in the sections-first layout (n_sections, N, ...).

    The hot path of the safety gate: every box is compared for all sections at once in the
    layout the tangle computes in; the per-kind masks that name the violations are formed
    only when some shape is infeasible. ``section_lengths`` and ``cable_lengths`` are the
    same arrays in the public layout (..., n_sections, N), made when needed.
    """
    if tolerance == LENGTH_TOLERANCE:
        box = robot.box
    else:
        box = BoxBounds.of(robot, tolerance)
    lo_l, hi_l, lo_a, hi_a = box.shaped(L.ndim)
    bad = (L < lo_l) | (L > hi_l)
    if lo_a is not None:
        bad |= (C < lo_a) | (C > hi_a)
    off = None
    if robot.actuators.residual is not None:
        if section_lengths is None:
            section_lengths = sections_last(L)
        off = robot.actuators.off_arc_sections(section_lengths)
        if not any_true(off > ARC_TOLERANCE):
            off = None
    if not any_true(bad) and off is None:
        ok = np.ones(L.shape[2:], dtype=bool) if L.ndim > 2 else True
        return LimitReport(ok, None, None, None, None, None, section_lengths, cable_lengths)
    if section_lengths is None:
        section_lengths = sections_last(L)
    if cable_lengths is None:
        cable_lengths = sections_last(C)
    below_l, above_l = sections_last(L < lo_l), sections_last(L > hi_l)
    below_a = above_a = None
    if lo_a is not None:
        below_a, above_a = sections_last(C < lo_a), sections_last(C > hi_a)
    ok = ~np.any(bad, axis=(0, 1))
    if off is not None:
        ok = ok & ~np.any(off > ARC_TOLERANCE, axis=-1)
    return LimitReport(ok, below_l, above_l, below_a, above_a, off, section_lengths, cable_lengths)


def section_length_violations(robot, section_lengths, *, tolerance: float = LENGTH_TOLERANCE) -> list[str]:
    """Every limit that per-section lengths (..., n_sections, N) break, as messages (empty: feasible)."""
    robot = as_robot(robot)
    try:
        arr = check_array(section_lengths, "section_lengths", last_dims=(robot.n_sections, robot.n_cables))
        cables = tangle(robot, arr)
    except InvalidInputError as exc:
        return [f"section lengths do not tangle: {exc}"]
    return limit_report(robot, arr, cables, tolerance=tolerance).messages(robot)


def section_lengths_feasible(
    robot, section_lengths, *, cable_lengths=None, tolerance: float = LENGTH_TOLERANCE
) -> np.ndarray:
    """Mask (...) of per-section lengths (..., n_sections, N) that keep every limit.

    ``cable_lengths`` (their tangled lengths) may be passed when already known;
    otherwise they are computed with :func:`planner.tangle`. Lengths <= 0 raise.
    """
    robot = as_robot(robot)
    arr = np.asarray(section_lengths, dtype=float)
    cables = tangle(robot, arr) if cable_lengths is None else np.asarray(cable_lengths, dtype=float)
    return limit_report(robot, arr, cables, tolerance=tolerance).ok


def configs_feasible(robot, configs, *, tolerance: float = LENGTH_TOLERANCE) -> np.ndarray:
    """Mask of configurations that keep every length and actuator limit.

    Parameters
    ----------
    robot : Robot or RobotModel
    configs : array_like, shape (..., n_sections, 3)
        (s, kappa, phi) per section; entries that are not finite, have s <= 0,
        kappa < 0, (tendon) bend more than 90 deg between guides or a cable
        length <= 0 are simply ``False``, not errors.
    tolerance : float
        Slack on every limit (m).

    Returns
    -------
    ok : ndarray of bool, shape (...)
    """
    robot = as_robot(robot)
    configs = np.asarray(configs, dtype=float)
    if configs.ndim < 2 or configs.shape[-2:] != (robot.n_sections, 3):
        raise InvalidInputError(f"configs: expected shape (..., {robot.n_sections}, 3), got {configs.shape}")
    valid = _valid_configs(robot, configs)
    safe = np.where(valid[..., None, None], configs, robot.straight_config)
    lengths = section_lengths_from_configs(robot, safe)
    report = limit_report(robot, lengths, tangle(robot, lengths), tolerance=tolerance)
    return valid & report.ok


def config_violations(robot, config, *, tolerance: float = LENGTH_TOLERANCE) -> list[str]:
    """Every limit that configurations (..., n_sections, 3) break, as messages (empty: feasible)."""
    robot = as_robot(robot)
    try:
        lengths = section_lengths_from_configs(robot, config)
    except InvalidInputError as exc:
        return [str(exc)]
    return section_length_violations(robot, lengths, tolerance=tolerance)


def _valid_configs(robot: Robot, configs: np.ndarray) -> np.ndarray:
    """Configurations the length formula accepts: finite, s > 0, kappa >= 0, within the guide bend, lengths > 0."""
    s, kappa = configs[..., 0], configs[..., 1]
    ok = np.all(np.isfinite(configs), axis=(-2, -1))
    with np.errstate(invalid="ignore"):
        ok &= np.all((s > 0) & (kappa >= 0), axis=-1)
        for j, sec in enumerate(robot.sections):
            if sec.is_tendon:
                ok &= kappa[..., j] * s[..., j] <= np.pi * sec.guides
            # A curvature too large for the radius gives a cable length <= 0: outside every box.
            bend = 1.0 + kappa[..., j, None] * sec.radius * np.cos(sec.psi - configs[..., j, 2, None])
            ok &= np.all(bend > 0, axis=-1)
    return ok
