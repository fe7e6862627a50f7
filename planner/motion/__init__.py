"""The motion API: from a start state to one checked motion, by the rules every user of the planner shares.

:class:`MotionPlanner` is what every user of the planner calls -- the zenoh service for each goal and grasp
request (:meth:`MotionPlanner.plan_to`), offline generation from a goals file, the command line and the
demo (:meth:`MotionPlanner.plan`):

1. the start is a :class:`planner.MotionState` (at rest, moving, or projected from measured cable lengths
   with :func:`start_from_measured`); a service picks it by the one start rule, :func:`choose_start`, and
   splices a motion into a running stream by the one splice rule, :func:`splice_lead`;
2. each goal is reach-planned from the previous solution (the first from the start), and planning stops at
   the first goal that is not solved;
3. one jerk-limited trajectory runs from the start through every solved goal (rest-to-rest, or passing
   through with ``pass_through``), holding each goal's dwell, checked against the environment sample by
   sample and routed around what it would pass through; with ``allow_partial`` it runs through the goals
   solved before the first failure, otherwise there is no trajectory unless every goal is solved.
"""

from planner.motion._planner import MAX_ROUNDS, MotionPlanner, first_collision, plan_motion
from planner.motion._start import (
    SPLICE_FLOOR,
    SPLICE_MARGIN,
    START_TOLERANCE,
    StartChoice,
    choose_start,
    splice_lead,
    start_from_measured,
)
from planner.motion._types import MotionPlan

__all__ = [
    "MAX_ROUNDS",
    "SPLICE_FLOOR",
    "SPLICE_MARGIN",
    "START_TOLERANCE",
    "MotionPlan",
    "MotionPlanner",
    "StartChoice",
    "choose_start",
    "first_collision",
    "plan_motion",
    "splice_lead",
    "start_from_measured",
]
