"""The start of a motion for the stream: the stream's and the followed controller's state, handed to the
one start rule (:func:`planner.choose_start`)."""

from __future__ import annotations

from planner import StartChoice, choose_start
from service.node.state_intake import StateIntake
from service.node.streamer import SetpointStreamer, StreamPoint


def start_for(point: StreamPoint, intake: StateIntake, streamer: SetpointStreamer, execute: bool) -> StartChoice:
    """Where a motion from ``point`` starts (:func:`planner.choose_start`), from what the stream and the intake
    know now: the running stream's state at ``point`` and its controller, or at rest the followed
    controller's measured state and the last setpoint."""
    if point.index is not None:
        return choose_start(
            intake.robot,
            point.state,
            execute=execute,
            running=True,
            streaming_to=point.controller,
            followed=intake.followed(),
        )
    followed, measured, why = intake.start()
    return choose_start(
        intake.robot,
        streamer.commanded(),
        execute=execute,
        followed=followed,
        measured=measured,
        unmeasured=why,
        last_setpoint=streamer.last_setpoint(),
    )
