"""Deadlines of planning calls: instants on :func:`time.monotonic` after which a call abandons its work.

Every planning call (:meth:`planner.ReachPlanner.solve` and ``track``, :meth:`planner.MotionPlanner.plan`,
:meth:`planner.GraspPlanner.solve`, :func:`planner.roadmap.clear_route`) takes ``deadline=`` (seconds on
``time.monotonic()``, ``None``: none). IPOPT runs are stopped between two iterations
(:meth:`planner.nlp.ShapeSolver.solve`), seed loops and the roadmap check it between their steps, and an
abandoned call answers the status ``"timeout"`` with the best feasible result it has seen.
"""

from __future__ import annotations

import time

from planner.errors import check_number


def check_deadline(deadline, name: str = "deadline") -> float | None:
    """``deadline`` as a float (an instant on :func:`time.monotonic`, s) or ``None``; refuse anything else
    (:class:`planner.InvalidInputError`)."""
    return None if deadline is None else check_number(deadline, name, unit="s on time.monotonic()")


def passed(deadline: float | None) -> bool:
    """Whether ``deadline`` (s on :func:`time.monotonic`, or ``None``: never) has passed."""
    return deadline is not None and time.monotonic() >= deadline


class Deadline:
    """The deadline of one planning call, and whether the call abandoned work because of it.

    Parameters
    ----------
    at : float or None
        The instant (s on :func:`time.monotonic`); ``None``: none.
    """

    __slots__ = ("abandoned", "at")

    def __init__(self, at: float | None):
        self.at = at
        self.abandoned = False

    def expired(self) -> bool:
        """Whether the deadline has passed; once it has, the call counts as abandoned (work was left undone)."""
        if not self.abandoned and passed(self.at):
            self.abandoned = True
        return self.abandoned

    def note(self, outcome) -> None:
        """Count a solve stopped at the deadline (a :class:`planner.nlp.SolveOutcome`) as abandoned work."""
        self.abandoned |= outcome.stopped
