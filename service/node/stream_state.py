"""What the setpoint streamer keeps: the stream being published (a trajectory or a live stream), a brake
waiting for the next tick, and the point a replacement starts from. Mutable records are guarded by the
streamer's lock; :class:`StreamPoint` and :class:`BrakeTaken` are what it tells others."""

from __future__ import annotations

import enum
import threading
from dataclasses import dataclass, field

import numpy as np

from planner import Robot, Tracker, TrackStep, TrackTarget, Trajectory, TrajectoryState


@dataclass
class LiveStream:
    """A stream computed tick by tick: a tracker following a target that its source changes at will."""

    tracker: Tracker
    target: TrackTarget | None  # None: brake to rest
    set_at: int = 0  # the sample index the target was set for (it moves on with its velocity from there)
    braking: str | None = None  # why it brakes to rest (and then ends)
    last: TrackStep | None = None
    held: TrackTarget | None = None  # the target stopped where it got to, once its source stalls
    settle_until: int | None = None  # settling onto a target at rest: ends on arrival, brakes at this index
    settle_reason: str = ""

    def brake(self, reason: str) -> None:
        """Brake to rest from the next tick on (and end there); a stream braking already keeps its first reason."""
        if self.braking is None:
            self.braking = reason


@dataclass
class BrakeRequest:
    """A brake for the streaming thread to take at its next tick (:meth:`SetpointStreamer.brake_next_tick`)."""

    label: str
    tracker: Tracker
    reason: str
    taken: threading.Event = field(default_factory=threading.Event)
    outcome: BrakeTaken | None = None


class Taken(enum.StrEnum):
    """What the streaming thread did with a brake request."""

    BRAKING = "braking"  # the stream brakes from this tick on
    LIVE = "live"  # a live stream was told to brake (it brakes itself)
    AT_REST = "at_rest"  # nothing was streaming, or nothing of the motion had been published yet: it was dropped
    REFUSED = "refused"  # no brake from the commanded state is proved to stay inside every box: the stream runs on


@dataclass(frozen=True)
class BrakeTaken:
    """What the streaming thread did with a brake request.

    Attributes
    ----------
    status : Taken
    stream : str or None
        The id of the stream that brakes (the request's label, or the live stream's own).
    duration : float or None
        With ``"braking"``: how long (s) braking to rest takes.
    why : str
        With ``"refused"``: the box.
    """

    status: Taken
    stream: str | None = None
    duration: float | None = None
    why: str = ""


@dataclass
class ActiveStream:
    """A trajectory being streamed (mutable, guarded by the streamer's lock)."""

    trajectory_id: str
    trajectory: Trajectory | None  # None for a live stream
    controller: str | None
    index: int = 0  # next sample to publish
    pending: tuple[int, ActiveStream] | None = None  # (splice index, replacement)
    live: LiveStream | None = None


@dataclass(frozen=True)
class StreamPoint:
    """Where a new trajectory may start, read from the stream before planning it.

    Attributes
    ----------
    index : int or None
        The sample (of the trajectory the stream will be in then) at which to switch; ``None`` when
        the stream is idle (the new trajectory starts from rest, from the robot's measured state).
    state : TrajectoryState or None
        That sample's commanded state (position, velocity, acceleration); ``None`` when idle.
    epoch : int
        The number of stops so far: a stop after this point was read makes it void.
    controller : str or None
        The controller the running stream is addressed to (``None`` when idle).
    live : str or None
        The id of a live stream (:meth:`SetpointStreamer.follow`) running now: its future is not known, so
        ``index`` and ``state`` are None and nothing can be spliced into it (brake it, and start from rest).
    """

    index: int | None
    state: TrajectoryState | None
    epoch: int
    controller: str | None = None
    live: str | None = None


def starts_at(new: Trajectory, old: Trajectory, index: int) -> bool:
    """Whether ``new`` starts in the state of sample ``index`` of ``old`` (lengths, rates, accelerations)."""
    return bool(
        np.allclose(new.cable_lengths[0], old.cable_lengths[index], rtol=0.0, atol=1e-12)
        and np.allclose(new.cable_velocity[0], old.cable_velocity[index], rtol=0.0, atol=1e-9)
        and np.allclose(new.cable_acceleration[0], old.cable_acceleration[index], rtol=0.0, atol=1e-6)
    )


def state_of_step(robot: Robot, step: TrackStep) -> TrajectoryState:
    """The commanded state of a live tick."""
    amap = robot.actuators
    return TrajectoryState(
        section_lengths=amap.sections(step.cable_lengths),
        section_velocity=amap.section_rates(step.cable_velocity),
        section_acceleration=amap.section_rates(step.cable_acceleration),
        t=0.0,
        cable_lengths=step.cable_lengths,
        cable_velocity=step.cable_velocity,
        cable_acceleration=step.cable_acceleration,
    )
