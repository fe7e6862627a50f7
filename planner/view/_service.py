"""The planner service's recorder: :class:`ServiceRecorder` in the service, and its recording process.

The service's side only queues samples and forwards them, pickled, to a child process
(``python -m planner.view``, :func:`child_main`) that does all the Rerun work.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import pickle
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import configs_from_section_lengths
from planner.robot import as_robot
from planner.tangle import untangle
from planner.trajectory import Trajectory
from planner.view._recording import (
    TIMELINE,
    check_path,
    check_rate,
    close_recording,
    log_goals,
    log_limits,
    log_series,
    log_shapes,
    log_styles,
    open_recording,
    require_rerun,
    spawn_viewer,
    tip_path_strips,
)

log = logging.getLogger(__name__)

#: How often a ServiceRecorder forwards what was queued to its recording process (s).
FLUSH_PERIOD = 0.05


class ServiceRecorder:
    """A thread-safe Rerun recorder for the planner service: every plan, every setpoint, the measured state.

    The ``on_*`` methods only copy the sample onto a queue and return (about a microsecond; they never
    raise and never block on Rerun). Every :data:`FLUSH_PERIOD` s a thread forwards what was queued, packed into a few
    arrays, to a child process (``python -m planner.view``, at the lowest scheduling priority) that does
    all the Rerun work: the service's threads share neither the GIL nor a core's time slice with it.
    Times are on ``clock`` (``time.monotonic`` by default): the recording's ``time`` is ``wall_time``
    minus the clock when the recorder was made.

    Parameters
    ----------
    path : str or Path or None
        The .rrd file, written as the service runs; None: only the viewer.
    robot : Robot
    spawn : bool
        Also show it in a new Rerun viewer.
    geometry_rate_hz : float
        Rate of the 3-D shapes of the commanded and the measured state (Hz).
    clock : callable
    background : bool
        Run the child at the lowest priority (Linux ``SCHED_IDLE``, else ``nice 19``): it never takes a
        core from the service's threads; on a saturated CPU it falls behind (and catches up at close).
    """

    def __init__(self, path, robot, *, spawn=False, geometry_rate_hz=30.0, clock=time.monotonic, background=True):
        self.robot = as_robot(robot)
        self.path = check_path(path, spawn)
        if importlib.util.find_spec("rerun") is None:
            require_rerun()
        self.clock = clock
        self.start = clock()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._lock = threading.Lock()
        self._counts = {"plans": 0, "setpoints": 0, "states": 0, "dropped": 0, "errors": 0}
        self._shape = (self.robot.n_sections, self.robot.n_cables)
        env = dict(os.environ)  # the child imports this very package, installed or not (the repo root)
        env["PYTHONPATH"] = os.pathsep.join(
            filter(None, [str(Path(__file__).resolve().parents[2]), env.get("PYTHONPATH")])
        )
        self._child = subprocess.Popen(
            [sys.executable, "-m", "planner.view"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env
        )
        rate = float(check_rate(geometry_rate_hz) or 30.0)
        path = None if self.path is None else str(self.path)
        viewer = spawn and spawn_viewer()  # from here: the viewer does not inherit the child's low priority
        self._send({"path": path, "model": self.robot.model, "viewer": viewer, "rate": rate, "background": background})
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._forward, name="rerun-recorder", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ called by the service

    def on_setpoint(self, wall_time: float, seq: int, cable_lengths) -> None:
        """One published setpoint: ``wall_time`` (s, on ``clock``), its ``seq``, cable lengths (n, N) (m)."""
        self._put("setpoint", wall_time, seq, cable_lengths)

    def on_state(self, wall_time: float, cable_lengths) -> None:
        """One measured state: ``wall_time`` (s, on ``clock``), tangled cable lengths (n, N) (m)."""
        self._put("state", wall_time, 0, cable_lengths)

    def on_plan(self, request_id: str, trajectory: Trajectory, goal_position, goal_direction=None, wall_time=None):
        """A trajectory handed to the stream (at ``wall_time``, default now) for the goal at ``goal_position``
        (3,) (m) with the tip tangent ``goal_direction`` (3,) or None; only its tip path is recorded."""
        try:
            plan = (
                float(self.clock() if wall_time is None else wall_time) - self.start,
                str(request_id),
                np.array(trajectory.tip_position, dtype=float),
                float(trajectory.duration),
                int(trajectory.n_samples),
                np.array(goal_position, dtype=float).reshape(3),
                None if goal_direction is None else np.array(goal_direction, dtype=float).reshape(3),
            )
        except (AttributeError, TypeError, ValueError) as exc:
            log.error("rerun recorder: plan %r not recorded: %s", request_id, exc)
            self._count("errors")
            return
        self._put("plan", plan)

    def _put(self, kind: str, *item) -> None:
        """Queue one sample (never raises: a sample of the wrong shape is counted as an error)."""
        if self._closed:
            self._count("dropped")
        elif kind == "plan":
            self._queue.put((kind, *item))
        else:
            try:
                lengths = np.array(item[2], dtype=float)
                if lengths.shape != self._shape:
                    raise ValueError(f"expected shape {self._shape}, got {lengths.shape}")
                self._queue.put((kind, float(item[0]), int(item[1]), lengths))
            except (TypeError, ValueError, OverflowError) as exc:
                self._count("errors")
                log.debug("rerun recorder: %s not recorded: %s", kind, exc)

    def counts(self) -> dict:
        """``plans``, ``setpoints`` and ``states`` forwarded, ``dropped`` (after close, or the child gone),
        ``errors``; after :meth:`close` also ``logged`` (what the child logged, by kind)."""
        with self._lock:
            return dict(self._counts)

    def close(self, timeout: float = 60.0) -> None:
        """Forward everything still queued, let the child finish the file and wait for it (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join()
        self._forward_once()  # a caller that checked just before the close
        try:
            self._child.stdin.close()
            result = pickle.load(self._child.stdout)
            self._child.wait(timeout)
        except (OSError, EOFError, pickle.UnpicklingError, subprocess.TimeoutExpired) as exc:
            log.error("rerun recorder: the recording process did not finish cleanly (%s); %s", exc, self.path)
            self._child.kill()
            self._child.wait()
            result = {}
        with self._lock:
            self._counts["logged"] = result.get("logged", {})
            self._counts["errors"] += result.get("errors", 0)

    def __enter__(self) -> ServiceRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ the forwarding thread

    def _count(self, key: str, count: int = 1) -> None:
        with self._lock:
            self._counts[key] += count

    def _send(self, message) -> bool:
        if self._child.returncode is not None:
            return False
        try:
            pickle.dump(message, self._child.stdin, protocol=pickle.HIGHEST_PROTOCOL)
            self._child.stdin.flush()
            return True
        except OSError as exc:
            log.error("rerun recorder: the recording process is gone (%s); nothing more is recorded", exc)
            self._child.poll()
            return False

    def _forward(self) -> None:
        while not self._stop.wait(FLUSH_PERIOD):
            self._forward_once()

    def _forward_once(self) -> None:
        items = []
        while True:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                break
        if not items:
            return
        if not self._send(self._pack(items)):
            self._count("dropped", len(items))
            return
        for kind, key in (("plan", "plans"), ("setpoint", "setpoints"), ("state", "states")):
            self._count(key, sum(1 for x in items if x[0] == kind))

    def _pack(self, items: list) -> dict:
        batch = {"plan": [x[1] for x in items if x[0] == "plan"]}
        for kind in ("setpoint", "state"):
            rows = [x for x in items if x[0] == kind]
            if rows:
                times = np.array([x[1] for x in rows]) - self.start
                batch[kind] = (times, np.array([x[2] for x in rows], dtype=np.int64), np.stack([x[3] for x in rows]))
        return batch


class _StreamLogger:
    """The child's side of a :class:`ServiceRecorder`: logs the forwarded batches to Rerun."""

    def __init__(self, config: dict):
        self.robot = as_robot(config["model"])
        self.rate = config["rate"]
        self.rec = open_recording(config["path"], self.robot, viewer=config["viewer"])
        log_styles(self.rec, self.robot, measured=True)
        self.last_bucket = {"setpoint": -np.inf, "state": -np.inf}
        self.logged = {"plans": 0, "setpoints": 0, "states": 0}

    def log(self, batch: dict) -> None:
        for t, request_id, tip_path, duration, samples, position, direction in batch.get("plan", ()):
            self._plan(t, request_id, tip_path, duration, samples, position, direction)
        for kind in ("setpoint", "state"):
            if kind not in batch:
                continue
            times, seq, cables = batch[kind]
            try:
                lengths = untangle(self.robot, cables)
                config = configs_from_section_lengths(self.robot, lengths)
            except InvalidInputError as exc:  # a measured state no arc has
                log.debug("no shape for a batch of %ss: %s", kind, exc)
                lengths = config = None
            if kind == "setpoint":
                log_series(self.rec, self.robot, times, cables, section_lengths=lengths, config=config, seq=seq)
            else:
                log_series(self.rec, self.robot, times, cables, measured=True)
            buckets = np.floor(times * self.rate)  # one shape per 1 / rate
            _, picks = np.unique(buckets, return_index=True)
            picks = picks[buckets[picks] > self.last_bucket[kind]]
            if picks.size and config is not None:
                self.last_bucket[kind] = buckets[picks[-1]]
                prefix = "world" if kind == "setpoint" else "world/measured"
                log_shapes(self.rec, self.robot, times[picks], config[picks], prefix=prefix)
            self.logged[f"{kind}s"] += len(times)

    def _plan(self, t, request_id, tip_path, duration, samples, position, direction) -> None:
        rr = require_rerun()
        t = max(t, 0.0)
        self.rec.set_time(TIMELINE, duration=t)
        log_goals(self.rec, self.robot, [position], [direction], [request_id], entity="world/goal")
        self.rec.log("world/plan/tip_path", tip_path_strips(rr, tip_path))
        self.rec.log("events", rr.TextLog(f"plan {request_id}: {duration:.3f} s, {samples} samples"))
        log_limits(self.rec, self.robot, t, t + duration)
        self.logged["plans"] += 1


def child_main() -> None:
    """``python -m planner.view``: the recording process of a :class:`ServiceRecorder` (pickles on stdin)."""
    result = os.fdopen(os.dup(1), "wb")  # stdout carries only the result; anything printed goes to stderr
    os.dup2(2, 1)
    logging.basicConfig(level=logging.WARNING, format="rerun recorder: %(levelname)s: %(message)s")
    source = sys.stdin.buffer
    config = pickle.load(source)
    if config["background"]:  # before rerun starts its threads, which inherit it
        if hasattr(os, "SCHED_IDLE"):  # Linux: runs only when a core would otherwise be idle
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        elif hasattr(os, "nice"):
            os.nice(19)
    logger = _StreamLogger(config)
    errors = 0
    while True:
        try:
            batch = pickle.load(source)
        except EOFError:
            break
        try:
            logger.log(batch)
        except Exception:
            log.exception("could not log a batch")
            errors += 1
    close_recording(logger.rec)
    pickle.dump({"logged": logger.logged, "errors": errors}, result)
    result.flush()
