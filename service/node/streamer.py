"""The setpoint streamer: one tangled setpoint per control tick, spliced preemption, the safety gate.

Every sample passes :func:`planner.limit_violations` immediately before it is published; a violation
stops the stream and is reported, it is never published. The sample is copied under the lock and
published outside it: a stalled transport never blocks the plan worker or the state intake. Tests drive
:meth:`SetpointStreamer.tick` directly.

A brake (:meth:`SetpointStreamer.brake_next_tick`) is taken by the streaming thread itself at its next
tick: from the state of the last published setpoint, a :class:`planner.Tracker` brakes the stream to rest
inside every box, so a stop needs no planning and starts one tick after it is asked for.

A new trajectory is installed at a :class:`StreamPoint` read before it was planned. Every stop
(:meth:`SetpointStreamer.cancel`) ends an epoch: a point read before it is void, so a motion planned
before a stop never executes after it. Every stream is addressed to one controller (its id is in
every setpoint); a splice keeps the controller of the stream it joins.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from planner import (
    InvalidInputError,
    MotionState,
    Robot,
    Tracker,
    TrackStatus,
    TrackStep,
    TrackTarget,
    Trajectory,
    TrajectoryState,
    limit_violations,
)
from service.node.stream_state import (
    ActiveStream,
    BrakeRequest,
    BrakeTaken,
    LiveStream,
    StreamPoint,
    Taken,
    starts_at,
    state_of_step,
)
from service.protocol import messages

log = logging.getLogger(__name__)

#: A live target moves on with its velocity for at most this long (s) after it was set; then it holds
#: (a source that stalls does not drag the trunk along).
MAX_EXTRAPOLATION = 0.1
#: A live takeover waits at most this long (s) for a tick in progress to publish its sample.
IN_FLIGHT_WAIT = 0.05


class SetpointStreamer:
    """Streams the samples of the active trajectory and splices replacements in without a jump.

    Parameters
    ----------
    robot : Robot
    publish : callable
        ``publish(payload: bytes)``: puts one setpoint message on the wire.
    publish_final : callable, optional
        Puts a trajectory's final setpoint (the rest a controller holds) on the wire; ``publish`` if not
        given. The service blocks on congestion for it: a moving sample may be lost, never the rest.
    rate_hz : float
        Control rate (Hz); every trajectory must be sampled at it.
    session : str
        The publishing service's session id, carried in every setpoint.
    clock, sleep : callable
        ``time.perf_counter`` and ``time.sleep`` by default.
    on_change : callable, optional
        Called (outside the lock) when streaming starts, finishes or stops on an error.
    recorder : optional
        An observer with ``clock()`` and ``on_setpoint(time, seq, cable_lengths)`` (a
        :class:`planner.view.ServiceRecorder`), told of every published setpoint.
    """

    def __init__(
        self,
        robot: Robot,
        publish: Callable[[bytes], None],
        *,
        rate_hz: float,
        session: str = "",
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
        on_change: Callable[[], None] | None = None,
        recorder=None,
        publish_final: Callable[[bytes], None] | None = None,
    ):
        self.robot = robot
        self.rate_hz = float(rate_hz)
        self.session = session
        self._recorder = recorder
        self._publish = publish
        self._publish_final = publish if publish_final is None else publish_final
        self._clock = clock
        self._sleep = sleep
        # a stream that starts from rest is ticked at once, not at the next tick of the idle schedule (with the
        # default sleep; an injected one keeps its schedule)
        self._started = threading.Event()
        self._idle_wait = self._started.wait if sleep is time.sleep else lambda delay: bool(sleep(delay))
        self._on_change = on_change
        self._lock = threading.Lock()
        self._active: ActiveStream | None = None
        self._seq = 0
        self._published = 0
        self._last_error: str | None = None
        self._commanded = MotionState.at_rest(robot.straight_lengths)
        self._last_sent: tuple[str | None, np.ndarray] | None = None  # (controller, cable lengths) of the last
        self._epoch = 0
        self._cancel_reason = ""
        self._halted: str | None = None  # why the stream was closed for good
        self._publish_lock = threading.Lock()
        self._in_flight = False  # a tick has taken a sample and not yet made it the commanded state
        self._settled = threading.Condition(self._lock)  # notified when a tick's sample has become the commanded state
        self._brake_request: BrakeRequest | None = None  # taken by the next tick

    # ------------------------------------------------------------------ state read by the others

    def snapshot(self) -> dict:
        """Status: ``executing``, ``trajectory``, ``streaming_to``, ``seq`` (next), ``published``, ``last_error``."""
        with self._lock:
            active = self._active
            return {
                "executing": active is not None,
                "trajectory": active.trajectory_id if active else None,
                "streaming_to": active.controller if active else None,
                "seq": self._seq,
                "published": self._published,
                "last_error": self._last_error,
            }

    def last_setpoint(self) -> tuple[str | None, np.ndarray] | None:
        """``(controller, cable_lengths)`` of the last published setpoint (None before any)."""
        with self._lock:
            return self._last_sent

    def commanded(self) -> MotionState:
        """The state of the last published setpoint (the rest pose before any)."""
        with self._lock:
            commanded = self._commanded
        if isinstance(commanded, TrackStep):  # (a live tick keeps its step: the state is built when asked for)
            commanded = state_of_step(self.robot, commanded)
        return commanded

    def point(self, lead: float) -> StreamPoint:
        """Where a replacement can start: a sample ``lead`` s ahead of the stream and its state, or rest.

        The point is on the trajectory the stream will be in then: the one streaming now, or a
        replacement waiting for its splice if the stream reaches it first (so replacements that arrive
        faster than they take effect still take effect). Idle: ``index`` and ``state`` are None.
        """
        with self._lock:
            active = self._active
            if active is None:
                return StreamPoint(None, None, self._epoch)
            if active.live is not None:
                return StreamPoint(None, None, self._epoch, active.controller, active.trajectory_id)
            ahead = int(np.ceil(lead * self.rate_hz))
            at, index = active, active.index + ahead
            # follow the replacements still waiting: the stream will run through them
            while at.pending is not None and index >= at.pending[0]:
                index, at = index - at.pending[0], at.pending[1]
            traj = at.trajectory
            index = min(index, traj.n_samples - 1)
            return StreamPoint(index, traj.state_at_sample(index), self._epoch, active.controller)

    def splice_point(self, lead: float) -> tuple[int, TrajectoryState] | None:
        """``(index, state)`` of :meth:`point` while executing; ``None`` when idle."""
        point = self.point(lead)
        return None if point.index is None else (point.index, point.state)

    def cancel(self, reason: str) -> int:
        """End the epoch: every point read before is void (a stop overtakes whatever was being planned).

        Parameters
        ----------
        reason : str
            Why (a stop request, the controller's loss), told to whoever planned from a void point.

        Returns
        -------
        int
            The new epoch (a point read from now on carries it).
        """
        with self._lock:
            self._epoch += 1
            self._cancel_reason = reason
            return self._epoch

    def epoch(self) -> int:
        """The number of stops so far (see :meth:`cancel`)."""
        with self._lock:
            return self._epoch

    def cancelled(self, since: StreamPoint | int) -> str | None:
        """Why a point (or an epoch) is void: the last stop, loss of the controller or halt since it was read;
        None while it holds."""
        epoch = since.epoch if isinstance(since, StreamPoint) else since
        with self._lock:
            if self._halted is not None:
                return self._halted
            return None if epoch == self._epoch else self._cancel_reason

    def install(
        self, trajectory_id: str, trajectory: Trajectory, at: StreamPoint | int | None, controller: str | None = None
    ) -> bool:
        """Hand a checked trajectory to the stream; False if the stream moved meanwhile (plan again) or the
        point is void (a stop came after it: :meth:`cancelled`).

        ``at`` is the :class:`StreamPoint` the trajectory was planned from (or, without the epoch check, its
        sample index, or ``None`` for a start from rest). A start from rest is only accepted while idle and
        is addressed to ``controller``; a splice switches at the point's sample, in the trajectory streaming
        now or in a replacement still waiting for its splice, keeps the stream's controller, and is refused
        unless the new trajectory starts exactly at that sample (the stream never jumps).
        """
        if isinstance(at, StreamPoint):
            epoch, splice = at.epoch, at.index
        else:
            epoch, splice = None, at
        with self._lock:
            if self._halted is not None or (epoch is not None and epoch != self._epoch):
                return False
            active = self._active
            if active is not None and active.live is not None:
                return False  # nothing is spliced into a live stream: it brakes, and the next starts from rest
            if splice is None:
                if active is not None:
                    return False
                self._active = ActiveStream(trajectory_id, trajectory, controller)
                started = True
            else:
                # The index is of the trajectory the stream will be in then: the one streaming now or a
                # replacement waiting for its splice. It is found by where the new one starts (a
                # replacement starts exactly where it is spliced in), so the stream never jumps.
                at = active
                while at is not None:
                    first = at.index if at is active else 0
                    traj = at.trajectory
                    if first <= splice < traj.n_samples and starts_at(trajectory, traj, splice):
                        at.pending = (splice, ActiveStream(trajectory_id, trajectory, at.controller))  # replaces any
                        break
                    at = None if at.pending is None else at.pending[1]
                if at is None:
                    log.debug(
                        "splice at %d refused: the stream is at sample %d of %s (%d samples)%s",
                        splice,
                        -1 if active is None else active.index,
                        None if active is None else active.trajectory_id,
                        0 if active is None else active.trajectory.n_samples,
                        ""
                        if active is None or active.pending is None
                        else f", {active.pending[1].trajectory_id} waiting",
                    )
                    return False
                started = False
        if started:
            self._started.set()
            if self._on_change is not None:
                self._on_change()
        return True

    # ------------------------------------------------------------------ live streams (teleop)

    def follow(
        self,
        trajectory_id: str,
        tracker: Tracker,
        target: TrackTarget,
        at: StreamPoint,
        start: MotionState | None = None,
        controller: str | None = None,
    ) -> tuple[bool, str]:
        """Stream a live target from the next tick on: every tick ``tracker`` moves the commanded state one tick
        towards the target :meth:`retarget` set last (jerk-limited, inside every box).

        From rest (``at`` read while idle) it starts at ``start`` for ``controller``; while a trajectory runs it
        takes over from the state of the last published setpoint (a tick in progress is waited for) and keeps
        its controller. The tracker is reset to that state and belongs to the stream until it ends. ``(False,
        why)`` when the point is void (a stop came after it), the stream is halted, live already or no longer
        idle, or the running motion cannot be followed from here."""
        if not isinstance(tracker, Tracker) or tracker.rate_hz != self.rate_hz:
            raise InvalidInputError(f"tracker: expected a planner.Tracker at {self.rate_hz:g} Hz")
        with self._lock:
            self._settled.wait_for(lambda: not self._in_flight, timeout=IN_FLIGHT_WAIT)
            if self._halted is not None or at.epoch != self._epoch:
                return False, self._halted or self._cancel_reason or "a stop came after the point"
            active = self._active
            if active is not None and active.live is not None:
                return False, f"{active.trajectory_id} streams live"
            if at.index is None and active is not None:
                return False, "the stream started meanwhile"
            if at.index is not None and active is None:
                return False, "the stream ended meanwhile"
            if active is None and start is None:
                return False, "no start state for a stream from rest"
            if active is not None and self._in_flight:
                return False, "the stream moved on meanwhile"  # (the caller tries again)
            origin = start if active is None else self._commanded
            if isinstance(origin, TrackStep):
                origin = state_of_step(self.robot, origin)
            try:  # (a reset is a few tens of microseconds: it does not hold up a tick)
                tracker.reset(origin)
            except InvalidInputError as exc:
                return False, f"the motion cannot be followed from here: {exc}"
            if active is not None:
                controller = active.controller
            self._active = ActiveStream(trajectory_id, None, controller, live=LiveStream(tracker, target))
            started = active is None
        if started:
            self._started.set()
            if self._on_change is not None:
                self._on_change()
        return True, ""

    def retarget(self, trajectory_id: str, target: TrackTarget | None) -> bool:
        """Give the live stream ``trajectory_id`` a new target from the next tick on (None: brake to rest and
        end); False when it is not streaming (braked, preempted, stopped)."""
        with self._lock:
            active = self._active
            if active is None or active.live is None or active.trajectory_id != trajectory_id:
                return False
            if active.live.braking is not None:
                return False
            active.live.target, active.live.set_at, active.live.held = target, active.index, None
            if target is None:
                active.live.braking = "its source"
            return True

    def brake_live(self, reason: str) -> str | None:
        """Brake the live stream to rest (it ends there); its id, or None when no live stream runs."""
        with self._lock:
            active = self._active
            if active is None or active.live is None:
                return None
            active.live.brake(reason)
            return active.trajectory_id

    def settle_live(self, reason: str, within: float) -> str | None:
        """End the live stream at its target if that is at rest (a rate command let go: the target stopped where
        it got to), arriving within ``within`` s, else braking there; brake at once when the target moves or
        there is none. The stream's id, or None when no live stream runs."""
        with self._lock:
            active = self._active
            if active is None or active.live is None:
                return None
            live = active.live
            if live.braking is None:
                if live.target is not None and not live.target.moving and live.settle_until is None:
                    live.settle_until = active.index + max(1, round(within * self.rate_hz))
                    live.settle_reason = reason
                elif live.settle_until is None:
                    live.braking = reason
            return active.trajectory_id

    def live_step(self, trajectory_id: str) -> TrackStep | None:
        """The last tick of the live stream ``trajectory_id`` (None when it is not streaming or has not ticked)."""
        with self._lock:
            active = self._active
            if active is None or active.live is None or active.trajectory_id != trajectory_id:
                return None
            return active.live.last

    def wait_live_end(self, timeout: float) -> bool:
        """Wait (polling each tick, at most ``timeout`` s) until no live stream runs; whether none does."""
        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                if self._active is None or self._active.live is None:
                    return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(1.0 / self.rate_hz)

    def brake_next_tick(self, label: str, tracker: Tracker, reason: str, timeout: float) -> BrakeTaken | None:
        """Brake the stream to rest from its next tick on, as the live stream ``label``, with ``tracker``.

        The streaming thread takes the request at the start of its next tick: it resets ``tracker`` to the
        state of the last published setpoint and, when a brake from there is proved to stay inside every box,
        publishes that brake's first sample in the same tick. The stream keeps its controller; anything spliced
        into it is dropped. ``tracker`` belongs to the stream until it ends. Returns what the tick did
        (:class:`BrakeTaken`), or None when no tick took the request within ``timeout`` s (the streaming thread
        is stalled: the request is withdrawn)."""
        if not isinstance(tracker, Tracker) or tracker.rate_hz != self.rate_hz:
            raise InvalidInputError(f"tracker: expected a planner.Tracker at {self.rate_hz:g} Hz")
        request = BrakeRequest(label, tracker, reason)
        with self._lock:
            if self._active is None:
                return BrakeTaken(Taken.AT_REST)
            self._brake_request = request
        if not request.taken.wait(timeout):
            with self._lock:
                if self._brake_request is request:
                    self._brake_request = None
        return request.outcome

    def _take_brake(self, request: BrakeRequest) -> None:
        """Take a brake request (the streaming thread, under the lock, before the tick's sample is chosen)."""
        active = self._active
        if active is None:
            request.outcome = BrakeTaken(Taken.AT_REST)
        elif active.live is not None:
            active.live.brake(request.reason)
            request.outcome = BrakeTaken(Taken.LIVE, active.trajectory_id)
        elif active.index == 0:  # from rest, nothing of it published: it does not start
            self._active = None
            request.outcome = BrakeTaken(Taken.AT_REST, active.trajectory_id)
        else:
            try:  # (from the last published sample, of this trajectory; a reset takes tens of microseconds)
                request.tracker.reset(self._commanded)
            except InvalidInputError as exc:
                request.outcome = BrakeTaken(Taken.REFUSED, why=str(exc))
            else:
                live = LiveStream(request.tracker, None, braking=request.reason)
                self._active = ActiveStream(request.label, None, active.controller, live=live)
                request.outcome = BrakeTaken(Taken.BRAKING, request.label, request.tracker.time_to_rest())
        request.taken.set()

    def stop(self, reason: str) -> None:
        """Stop streaming at once (the controller holds its last setpoint); also ends the epoch."""
        with self._lock:
            self._active = None
            self._last_error = self._cancel_reason = reason
            self._epoch += 1

    def halt(self, reason: str) -> None:
        """Stop streaming at once and for good: nothing is installed or published any more."""
        with self._lock:
            self._active = None
            self._last_error = self._halted = self._cancel_reason = reason
            self._epoch += 1
        with self._publish_lock:  # a put in progress ends before this returns
            pass

    # ------------------------------------------------------------------ streaming

    def tick(self) -> bool:
        """Publish the next sample, if executing; returns whether one was published."""
        with self._lock:
            if self._brake_request is not None:
                request, self._brake_request = self._brake_request, None
                self._take_brake(request)
            active = self._active
            if active is None:
                return False
            if active.live is not None:
                i, t, cables, final, state = self._step_live(active)
            else:
                # switch to the replacement spliced at this sample (and to its own, if that one is spliced in at
                # its first sample: each replacement starts in the state of the sample it replaces)
                while active.pending is not None and active.index >= active.pending[0]:
                    active = self._active = active.pending[1]
                traj, i = active.trajectory, active.index
                t, cables, final, state = float(traj.t[i]), traj.cable_lengths[i], i == traj.n_samples - 1, None
            seq = self._seq
            active.index = i + 1
            self._in_flight = True  # (until the commanded state is this sample's: a live takeover waits)
        problems = limit_violations(self.robot, cables)
        if problems:
            return self._stopped(active, f"setpoint {i} of trajectory {active.trajectory_id} refused: {problems[0]}")
        payload = messages.setpoint_message(
            active.trajectory_id, seq, t, cables, final, session=self.session, controller=active.controller
        )
        with self._publish_lock:  # (halt() waits for a put in progress: none follows it)
            if self._halted is not None:
                with self._lock:
                    self._in_flight = False
                    self._settled.notify_all()
                return False
            try:
                (self._publish_final if final else self._publish)(payload)
            except zenoh.ZError as exc:  # (the thread goes on: a stop or a new motion can still stream)
                return self._stopped(active, f"setpoint {i} of trajectory {active.trajectory_id} not sent: {exc}")
        if self._recorder is not None:  # outside the lock: it only copies onto a queue
            self._recorder.on_setpoint(self._recorder.clock(), seq, cables)
        with self._lock:
            self._seq = seq + 1
            self._published += 1
            self._commanded = state if state is not None else active.trajectory.state_at_sample(i)
            self._last_sent = (active.controller, cables)
            self._in_flight = False
            self._settled.notify_all()
            if final and self._active is active:
                self._active = None
        if final and self._on_change is not None:
            self._on_change()
        return True

    def _stopped(self, active: ActiveStream, error: str) -> bool:
        """End ``active`` with ``error`` (its sample was not published); False, for :meth:`tick`."""
        log.error("%s; streaming stopped", error)
        with self._lock:
            if self._active is active:
                self._active = None
            self._last_error = error
            self._in_flight = False
            self._settled.notify_all()
        if self._on_change is not None:
            self._on_change()
        return False

    def _step_live(self, active: ActiveStream):
        """One tick of a live stream (under the lock): ``(index, time, cables, final, state)``."""
        live, i = active.live, active.index
        target = None
        if live.settle_until is not None and i >= live.settle_until and live.braking is None:
            live.braking = live.settle_reason  # (not there in time: brake where it is)
        if live.braking is None and live.target is not None:
            target = live.target
            if target.moving and i > live.set_at:
                ahead = (i - live.set_at) / self.rate_hz
                target = target.advanced(ahead) if ahead <= MAX_EXTRAPOLATION else live.held
                if target is None:  # the source stalled: hold where the target got to
                    target = live.held = live.target.advanced(MAX_EXTRAPOLATION).stopped()
        step = live.tracker.step(target)
        live.last = step
        final = target is None and step.status == TrackStatus.AT_REST
        if live.settle_until is not None and target is not None and step.status == TrackStatus.ARRIVED:
            final = not live.tracker.moving
        return i, i / self.rate_hz, step.cable_lengths, final, step

    def run(self, stop: threading.Event) -> None:
        """Tick at the control rate until ``stop`` is set (the streaming thread's body)."""
        period = 1.0 / self.rate_hz
        next_tick = self._clock()
        while not stop.is_set():
            published = self.tick()
            next_tick += period
            delay = next_tick - self._clock()
            if delay > 0:
                if published:
                    self._sleep(delay)
                elif self._idle_wait(delay):  # idle, and a stream started: its first tick now, the rate from it
                    self._started.clear()
                    next_tick = self._clock()
            elif delay < -10 * period:  # fell far behind (machine stalled): do not burst
                next_tick = self._clock()
