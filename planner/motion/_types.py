"""The outcome of a motion plan."""

from __future__ import annotations

from dataclasses import dataclass

from planner.reach import ReachResult, ReachStatus
from planner.trajectory import MotionState, Trajectory, TrajectoryStatus


@dataclass(frozen=True, eq=False)
class MotionPlan:
    """Outcome of :meth:`MotionPlanner.plan`.

    Attributes
    ----------
    status : ReachStatus
        ``"solved"``: every goal reached and the trajectory planned; otherwise the
        reach status of the first goal that was not solved (``"unreachable"`` or
        ``"failed"``), ``"failed"`` when the trajectory could not be generated, or
        ``"timeout"``: abandoned, the deadline passed before the plan was done
        (no trajectory, whatever ``allow_partial`` says).
    trajectory : Trajectory or None
        From the start through every solved goal (see the module docstring).
    reaches : tuple of ReachResult
        One per goal attempted, in order.
    reached : int
        Number of goals the trajectory covers (0 without one).
    message : str
        Human-readable summary naming any goal that was not reached.
    start : MotionState
        Where the plan starts.
    trajectory_status : TrajectoryStatus or None
        Why the trajectory failed, when it did.
    via : int
        Collision-free intermediate shapes inserted where a straight leg would have passed through an
        obstacle (they are rest points of the trajectory, not goals).
    clearance : float
        Least clearance (m) of any trajectory sample from the environment (``inf`` without one).
    """

    status: ReachStatus
    trajectory: Trajectory | None
    reaches: tuple[ReachResult, ...]
    reached: int
    message: str
    start: MotionState
    trajectory_status: TrajectoryStatus | None = None
    via: int = 0
    clearance: float = float("inf")

    @property
    def executable(self) -> Trajectory | None:
        """The trajectory a controller may be given: only a solved plan's (None otherwise)."""
        return self.trajectory if self.status == ReachStatus.SOLVED else None

    def why_not_executed(self) -> str:
        """Why :attr:`executable` is None, for a reply ("" when it is not)."""
        if self.executable is not None:
            return ""
        if self.reaches and self.reaches[0].status == ReachStatus.SOLVED and self.status != ReachStatus.TIMEOUT:
            return self.message  # the goals were reached, the trajectory failed: the message says why
        return f"{self.message}; not executed (only solved plans are executed)"
