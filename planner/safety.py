"""The last gate: the check every setpoint passes before it leaves the planner.

Nothing that is not finite, or that breaks a section length limit, an actuator
travel limit or (with more than three cables) the arc condition, may be
published to a controller or written as a setpoint. :func:`limit_violations`
is that check. It does not trust whatever produced the setpoints: it untangles
the tangled cable lengths itself (the geometric untangle, not the affine map
the trajectory planner uses) and then applies the feasibility contract of
:mod:`planner.feasibility`. :func:`step_violation` is the check on what comes back:
measured states that move faster than the actuators can.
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


#: Measured cable lengths may move between two state messages this many times as fast as the
#: actuators' velocity limit allows (controller tracking overshoot, clock jitter) ...
STEP_FACTOR = 2.0
#: ... plus this much (m): sensor noise and quantisation.
STEP_SLACK = 1e-3


def step_violation(robot, before, after, dt: float) -> str | None:
    """Why two measured states of one controller, ``dt`` s apart, cannot both be real; ``None`` if they can.

    A cable cannot move farther in ``dt`` than its actuator's velocity limit allows, within the
    allowance ``STEP_FACTOR * velocity_max * dt + STEP_SLACK``; a measured state that does is a
    fault (a sensor glitch, a restarted controller reporting another pose, or another source of
    state messages).

    Parameters
    ----------
    robot : Robot or RobotModel
    before, after : array_like, shape (n_sections, N)
        Measured tangled cable lengths (m), ``after`` the later one.
    dt : float
        Time between them on the controller's clock (s).

    Returns
    -------
    str or None
        The largest step, the cable and the allowance, or ``None`` when every step is allowed.
    """
    robot = as_robot(robot)
    before = np.asarray(before, dtype=float)
    after = np.asarray(after, dtype=float)
    if not dt >= 0.0:
        return f"it is dated before the previous one (dt = {dt:g} s)"
    step = np.abs(after - before)
    allowed = STEP_FACTOR * np.asarray(robot.velocity_max) * dt + STEP_SLACK
    excess = step - allowed
    j, i = np.unravel_index(int(np.argmax(excess)), excess.shape)
    if excess[j, i] <= 0.0:
        return None
    return (
        f"cable {i + 1} of section {j + 1} moved {step[j, i] * 1e3:.1f} mm in {dt * 1e3:.1f} ms, more than its "
        f"actuator can ({allowed[j, i] * 1e3:.2f} mm at {robot.velocity_max[j, i]:g} m/s)"
    )
