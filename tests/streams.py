"""Checks of a received setpoint stream, shared by the service and teleop tests.

The stream is published with congestion control "drop" (a slow subscriber never slows it), so a
subscriber on a starved machine may miss a few setpoints, which the gaps in ``seq`` show: the stream
must arrive in order and lose at most :data:`MAX_LOST` of what arrived, and finite differences are
taken over each run of consecutive ``seq`` only.
"""

from __future__ import annotations

import numpy as np

#: Largest share of the setpoints a subscriber may miss.
MAX_LOST = 0.01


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
