"""The last gate: the check every setpoint passes before it leaves the planner.

Nothing that is not finite, or that breaks a section length limit, an actuator
travel limit or (with more than three cables) the arc condition, may be
published to a controller or written as a setpoint. :func:`limit_violations`
is that check. It does not trust whatever produced the setpoints: it untangles
the tangled cable lengths itself (the geometric untangle, not the affine map
the trajectory planner uses) and then applies the feasibility contract of
:mod:`planner.feasibility`.
"""

from __future__ import annotations

import numpy as np

from planner.arcs import any_true, sections_first
from planner.errors import InvalidInputError
from planner.feasibility import limit_report, report_sections_first
from planner.robot import as_robot
from planner.tangle import untangle_sections_first
from planner.tolerances import LENGTH_TOLERANCE


def limit_violations(robot, cable_lengths, *, tolerance: float = LENGTH_TOLERANCE) -> list[str]:
    """Every way a batch of tangled cable setpoints breaks the robot's limits.

    Parameters
    ----------
    robot : Robot or RobotModel
    cable_lengths : array_like, shape (..., n_sections, N)
        Tangled cable lengths at the actuators (m).
    tolerance : float
        Slack on every length and travel limit (m).

    Returns
    -------
    violations : list of str
        Empty when every setpoint is finite, untangles, and is inside every box
        and on its arcs; otherwise one message per kind of violation, naming the
        section, cable and sample.
    """
    robot = as_robot(robot)
    arr = np.asarray(cable_lengths, dtype=float)
    want = (robot.n_sections, robot.n_cables)
    if arr.ndim < 2 or arr.shape[-2:] != want:
        return [f"setpoint shape {arr.shape} does not end in {want}"]
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        return [f"non-finite setpoint at index {tuple(int(i) for i in bad)}"]
    if any_true(arr <= 0):
        return [f"setpoints do not untangle: cable lengths must be > 0 m, got min {arr.min():g}"]
    cables = sections_first(arr) if arr.ndim == 2 else np.ascontiguousarray(sections_first(arr))
    try:
        lengths = untangle_sections_first(robot, cables.copy())
    except InvalidInputError as exc:
        travel = limit_report(robot, arr, arr, tolerance=tolerance).messages(robot)
        return [m for m in travel if " actuator " in m] + [f"setpoints do not untangle: {exc}"]
    report = report_sections_first(robot, lengths, cables, tolerance, cable_lengths=arr)
    return [] if report.below_length is None and report.off_arc is None else report.messages(robot)
