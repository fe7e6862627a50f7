"""The one start rule and the one splice rule every motion follows (planner.choose_start, planner.splice_lead),
case by case, and the one planner call from a start and a goal (MotionPlanner.plan_to)."""

from __future__ import annotations

import numpy as np
import pytest

import planner
from planner.motion import SPLICE_FLOOR, START_TOLERANCE

ROBOT = planner.load_robot("air-octor")


def _rest(offset: float) -> planner.MotionState:
    return planner.MotionState.at_rest(ROBOT.straight_lengths + offset)


COMMANDED = _rest(0.0)
MEASURED = _rest(0.004)


def _cables(state: planner.MotionState) -> np.ndarray:
    return planner.tangle(ROBOT, state.section_lengths)


@pytest.mark.parametrize("execute", [True, False])
def test_a_running_stream_starts_a_motion_from_its_state_at_the_splice_point(execute):
    lengths = COMMANDED.section_lengths
    moving = planner.MotionState(lengths, np.full_like(lengths, 0.01), np.zeros_like(lengths))
    choice = planner.choose_start(ROBOT, moving, execute=execute, running=True, streaming_to="a", followed="a")
    assert choice.state is moving and choice.controller == "a" and choice.source == "stream" and not choice.why


def test_a_running_stream_for_a_controller_that_went_takes_no_motion_that_executes():
    choice = planner.choose_start(ROBOT, COMMANDED, execute=True, running=True, streaming_to="a", followed="b")
    assert choice.state is None and "a, which the stream is for, is gone" in choice.why
    plan_only = planner.choose_start(ROBOT, COMMANDED, execute=False, running=True, streaming_to="a", followed="b")
    assert plan_only.state is COMMANDED


def test_from_rest_a_motion_starts_where_the_controller_measures_the_robot():
    choice = planner.choose_start(ROBOT, COMMANDED, execute=True, followed="a", measured=MEASURED)
    assert choice.state is MEASURED and choice.controller == "a" and choice.source == "measured"


@pytest.mark.parametrize(
    ("gap", "controller", "source"),
    [
        (0.5 * START_TOLERANCE, "a", "setpoint"),  # the measurement agrees with the last setpoint to this controller
        (2.0 * START_TOLERANCE, "a", "measured"),  # it does not: where the robot is
        (0.0, "b", "measured"),  # the last setpoint went to another controller
    ],
)
def test_from_rest_the_last_setpoint_is_the_start_only_when_the_measurement_agrees(gap, controller, source):
    setpoint = _cables(MEASURED) + np.where(np.arange(ROBOT.n_cables) == 0, gap, 0.0)
    choice = planner.choose_start(
        ROBOT, COMMANDED, execute=True, followed="a", measured=MEASURED, last_setpoint=(controller, setpoint)
    )
    assert choice.source == source
    expected = COMMANDED if source == "setpoint" else MEASURED
    np.testing.assert_array_equal(choice.state.section_lengths, expected.section_lengths)
    assert np.all(choice.state.section_velocity == 0.0)


def test_without_a_measurement_only_a_plan_only_motion_has_a_start():
    choice = planner.choose_start(ROBOT, COMMANDED, execute=True, unmeasured="no state from controller a yet")
    assert choice.state is None and choice.why == "no state from controller a yet"
    plan_only = planner.choose_start(ROBOT, COMMANDED, execute=False, unmeasured="no state")
    assert plan_only.source == "commanded" and plan_only.controller is None
    np.testing.assert_array_equal(plan_only.state.section_lengths, COMMANDED.section_lengths)


def test_the_splice_lead_is_three_plans_ahead_at_least_the_floor_and_doubles_per_attempt():
    assert planner.splice_lead(0.0, 0) == SPLICE_FLOOR
    assert planner.splice_lead(0.001, 0) == SPLICE_FLOOR
    assert planner.splice_lead(0.1, 0) == pytest.approx(0.3)
    assert [planner.splice_lead(0.1, k) for k in range(4)] == pytest.approx([0.3, 0.6, 1.2, 2.4])
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(planner.InvalidInputError, match="planning_seconds"):
            planner.splice_lead(bad, 0)
    with pytest.raises(planner.InvalidInputError, match="attempt"):
        planner.splice_lead(0.1, -1)


@pytest.mark.slow
def test_plan_to_refuses_what_is_not_a_goal_and_a_start_that_is_not_a_state():
    motion = planner.MotionPlanner(ROBOT, jit=False)
    with pytest.raises(planner.InvalidInputError, match="Goal, TipGoal or GraspGoal"):
        motion.plan_to(None, np.array([0.1, 0.0, 0.5]))
    with pytest.raises(planner.InvalidInputError, match="MotionState"):
        motion.plan_to(ROBOT.straight_lengths, planner.TipGoal(position=[0.0, 0.0, 0.5]))


@pytest.mark.slow
def test_plan_to_a_tip_goal_is_the_plan_and_only_a_solved_plan_is_executable():
    motion = planner.MotionPlanner(ROBOT, jit=False)
    tip = planner.tip_position(ROBOT, planner.configs_from_section_lengths(ROBOT, ROBOT.straight_lengths * 0.9))
    plan = motion.plan_to(None, planner.TipGoal(position=tip))
    assert plan.status == planner.ReachStatus.SOLVED and plan.executable is plan.trajectory is not None
    assert plan.why_not_executed() == ""
    plan_only = motion.plan_to(None, planner.TipGoal(position=tip), execute=False)
    assert plan_only.trajectory is None and plan_only.executable is None
    far = motion.plan_to(None, planner.TipGoal(position=[0.0, 0.0, 10.0]))
    assert far.status != planner.ReachStatus.SOLVED and far.executable is None
    assert "not executed (only solved plans are executed)" in far.why_not_executed()
