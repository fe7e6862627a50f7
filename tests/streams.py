"""Checks of a received setpoint stream, shared by the service and teleop tests.

The stream is published with congestion control "drop" (a slow subscriber never slows it), so a
subscriber on a starved machine may miss a few setpoints, which the gaps in ``seq`` show: the stream
must arrive in order and lose at most :data:`MAX_LOST` of what arrived, and finite differences are
taken over each run of consecutive ``seq`` only.
"""

from __future__ import annotations

import threading

import numpy as np
import zenoh

#: Largest share of the setpoints a subscriber may miss.
MAX_LOST = 0.01


#: Samples zenoh queues for a :func:`subscribe` subscriber (about two minutes of a 500 Hz stream).
QUEUED = 1 << 16


class _Drained:
    """A subscriber whose samples zenoh queues and one thread hands on (see :func:`subscribe`)."""

    def __init__(self, session, key, on_sample):
        self._subscriber = session.declare_subscriber(key, zenoh.handlers.FifoChannel(QUEUED))
        self._queue = self._subscriber.handler
        self._thread = threading.Thread(target=self._drain, args=(on_sample,), daemon=True, name=f"drain {key}")
        self._thread.start()

    def _drain(self, on_sample):
        while True:
            try:
                sample = self._queue.recv()
            except zenoh.ZError:  # closed: undeclared, or the session closed
                return
            on_sample(sample)

    def undeclare(self):
        self._subscriber.undeclare()
        self._thread.join(timeout=5.0)


def subscribe(session, key, on_sample):
    """Subscribe ``on_sample`` to ``key`` through a queue zenoh fills without Python's lock.

    A plain callback subscriber runs in zenoh's receive task and needs the interpreter's lock for every
    sample: in a test process that also runs a 500 Hz service, a starved lock backs up the connection and
    the stream's congestion control "drop" then drops setpoints before they reach the test. Queued, the
    receive task never waits for Python, and a thread of this process hands the samples on in order.
    """
    return _Drained(session, key, on_sample)


def has_last_setpoint(status: dict, last_seq: int | None) -> bool:
    """Whether a subscriber whose newest setpoint has ``seq`` ``last_seq`` (None: it has none) holds the last
    one the service published (the status's ``seq`` is the next one; the status says idle as soon as the final
    setpoint is put, and on a starved machine the subscriber gets it later)."""
    return status["seq"] == 0 or (last_seq is not None and last_seq >= status["seq"] - 1)


def assert_in_order(seqs, samples: int | None = None) -> None:
    """Every ``seq`` after the one before, and at most :data:`MAX_LOST` of the stream lost (of ``samples``
    published, when given; else of the span from the first ``seq`` to the last)."""
    seqs = np.asarray(seqs)
    assert np.all(np.diff(seqs) >= 1), "repeats or reordering in seq"
    span = seqs[-1] - seqs[0] + 1 if samples is None else samples
    lost = span - len(seqs)
    assert lost <= MAX_LOST * len(seqs), f"{lost} of {span} setpoints lost (more than {MAX_LOST:.0%})"


def consecutive_runs(seqs) -> list[np.ndarray]:
    """Index ranges of the runs of consecutive ``seq``."""
    seqs = np.asarray(seqs)
    return np.split(np.arange(len(seqs)), np.flatnonzero(np.diff(seqs) != 1) + 1)
