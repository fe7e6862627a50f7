"""Where a motion starts and where it joins a running stream: the one start rule and the one splice rule
that every planned motion follows (a goal, a grasp, teleop's first target).

The start rule (:func:`choose_start`): while a stream runs, a motion starts from its commanded state at
the splice point, for the controller it streams to (a motion that is to execute needs that controller to
be the followed one: a stream braking for a controller that went takes nothing new). From rest it starts
where the followed controller is, by its fresh, trusted measured state, except that when the last
setpoint went to that controller and the measurement is within :data:`START_TOLERANCE` of it, it starts
from that setpoint, so the stream the controller follows goes on without a step. Without a usable
measured state a motion that is to execute has no start; a plan-only one starts from the last commanded
state.

The splice rule (:func:`splice_lead`): a motion planned while a stream runs is spliced in a lead ahead of
the stream, three times as long as the last plan of its kind took, at least :data:`SPLICE_FLOOR`, and
twice as far each time the stream outran the plan.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_array, check_number
from planner.feasibility import limit_report
from planner.robot import as_robot
from planner.tangle import tangle, untangle
from planner.trajectory import MotionState

log = logging.getLogger("planner.motion")

#: Farthest (m) a measured state may be outside the limits and still be a start (the projection onto the
#: limits moves no cable farther), and farthest a measured state may be from the last setpoint for a
#: motion to start from that setpoint instead.
START_TOLERANCE = 1e-3
#: Shortest lead (s) ahead of a running stream at which a planned motion is spliced in.
SPLICE_FLOOR = 0.02
#: A splice point is this many times the last plan's duration ahead.
SPLICE_MARGIN = 3.0


@dataclass(frozen=True)
class StartChoice:
    """Where a motion starts (:func:`choose_start`).

    Attributes
    ----------
    state : MotionState or None
        The start; None when a motion that is to execute has none (``why`` says what is missing).
    controller : str or None
        The controller the motion is for (None: none known, a plan-only start).
    source : {"stream", "setpoint", "measured", "commanded", "none"}
        Where the start came from: the running stream, the last setpoint (the measurement agreeing), the
        measurement, the last commanded state (plan-only, nothing measured), or nowhere.
    why : str
        Why there is no start ("" when there is).
    """

    state: MotionState | None
    controller: str | None
    source: str
    why: str = ""


def choose_start(
    robot,
    commanded: MotionState,
    *,
    execute: bool,
    streaming_to: str | None = None,
    running: bool = False,
    followed: str | None = None,
    measured: MotionState | None = None,
    unmeasured: str = "",
    last_setpoint: tuple[str, np.ndarray] | None = None,
) -> StartChoice:
    """The one start rule of every motion (see the module notes).

    Parameters
    ----------
    robot : Robot
    commanded : MotionState
        The stream's commanded state at the splice point (``running``) or its last one (at rest).
    execute : bool
        Whether the motion is to be executed (a plan-only motion may start without a measurement).
    streaming_to : str, optional
        The controller the running stream is for.
    running : bool
        Whether a stream is running (then ``commanded`` is its state at the splice point).
    followed : str, optional
        The controller the service follows now.
    measured : MotionState, optional
        The followed controller's fresh, trusted measured state projected into the limits (at rest).
    unmeasured : str
        Why there is no ``measured`` state.
    last_setpoint : (str, ndarray of shape (n_sections, N)), optional
        The controller the last setpoint went to and its tangled cable lengths (m).

    Returns
    -------
    StartChoice
    """
    robot = as_robot(robot)
    if not isinstance(commanded, MotionState):
        raise InvalidInputError(f"commanded: expected a planner.MotionState, got {type(commanded).__name__}")
    if running:
        if execute and streaming_to != followed:
            why = f"no controller: {streaming_to}, which the stream is for, is gone (it brakes to rest)"
            return StartChoice(None, None, "none", why)
        return StartChoice(commanded, streaming_to, "stream")
    at_rest = MotionState.at_rest(commanded.section_lengths)
    if measured is None:
        if execute:
            return StartChoice(None, None, "none", unmeasured or "no measured state")
        return StartChoice(at_rest, None, "commanded")
    if last_setpoint is not None and last_setpoint[0] == followed:
        gap = np.abs(tangle(robot, measured.section_lengths) - np.asarray(last_setpoint[1], dtype=float)).max()
        if gap <= START_TOLERANCE:
            return StartChoice(at_rest, followed, "setpoint")
    return StartChoice(measured, followed, "measured")


def splice_lead(planning_seconds: float, attempt: int) -> float:
    """How far ahead (s) of a running stream a motion is spliced in: ``max(SPLICE_FLOOR, SPLICE_MARGIN x
    planning_seconds) x 2^attempt``, ``planning_seconds`` being how long the last plan of its kind took and
    ``attempt`` how often the stream has outrun this one (0 first)."""
    seconds = check_number(planning_seconds, "planning_seconds", low=0.0, strict=False, unit="s")
    if not isinstance(attempt, int) or attempt < 0:
        raise InvalidInputError(f"attempt: expected an int >= 0, got {attempt!r}")
    return max(SPLICE_FLOOR, SPLICE_MARGIN * seconds) * 2.0**attempt


def start_from_measured(robot, cable_lengths, *, tolerance: float | None = None) -> MotionState:
    """A rest state from measured tangled cable lengths, projected into the limits.

    Untangles the measurement, clips every section length into its box and, with
    more than three cables, projects each section onto the nearest arc. Measured
    noise of a controller holding a limit is thereby absorbed; a measurement that
    is still outside a limit after that (an actuator beyond its travel) is refused.

    Parameters
    ----------
    robot : Robot or RobotModel
    cable_lengths : array_like, shape (n_sections, N)
        Measured tangled lengths (m).
    tolerance : float, optional
        Farthest (m) the projection may move any tangled cable length: a state farther outside the
        limits is refused, so that a motion started from the projection starts within ``tolerance``
        of where the robot is. ``None``: any distance.

    Returns
    -------
    MotionState
        At rest at the projected lengths.

    Raises
    ------
    InvalidInputError
        If the lengths do not untangle, the projected shape breaks a limit, or the projection moved
        a cable farther than ``tolerance``.
    """
    robot = as_robot(robot)
    measured = check_array(cable_lengths, "cable_lengths", last_dims=(robot.n_sections, robot.n_cables))
    lengths = untangle(robot, measured)
    lengths = np.clip(lengths, robot.length_min[:, None], robot.length_max[:, None])
    lengths = robot.actuators.project(lengths)
    cables = tangle(robot, lengths)
    report = limit_report(robot, lengths, cables)
    if not report.ok:
        raise InvalidInputError(
            f"measured state: outside the limits after projection: {'; '.join(report.messages(robot))}"
        )
    if tolerance is not None:
        moved = np.abs(cables - measured)
        j, i = np.unravel_index(int(np.argmax(moved)), moved.shape)
        if moved[j, i] > check_number(tolerance, "tolerance", low=0.0, strict=False, unit="m"):
            raise InvalidInputError(
                f"measured state: {moved[j, i] * 1e3:.2f} mm outside the limits (cable {i + 1} of section {j + 1}); "
                f"at most {tolerance * 1e3:g} mm is absorbed: bring the robot inside its limits"
            )
    return MotionState.at_rest(lengths)
