"""Whole-arm grasp planning: wrap sections of the trunk around a cylinder (a pipe, a cone, a branch).

:class:`GraspPlanner` solves a CasADi/IPOPT NLP assembled from the same terms as reach
(:mod:`planner.nlp`: the length boxes, actuator travel and bend limits) with its own objective
(:mod:`planner.grasp._problem`), seeded from the paper's analysis of a section's bend
(:mod:`planner.grasp._seeds`), and checks every answer with numpy: the limits, the wrap angle and the
clearance, the trunk clear of itself (:mod:`planner.grasp._geometry`). :func:`grasp_mode` is the paper's
single-section grasp mode; :func:`plot_grasp` draws a plan.
"""

from planner.grasp._geometry import (
    CHECK_POINTS,
    clearance_of,
    gap_profile,
    least_clearance_of,
    self_clearance_of,
    wrap_angle_of,
)
from planner.grasp._mode import grasp_mode
from planner.grasp._planner import GraspPlanner, plan_grasp
from planner.grasp._plot import plot_grasp
from planner.grasp._problem import grasp_parameters, grasp_problem
from planner.grasp._types import CONTACT_BAND, GRASPED_ANGLE, GraspGoal, GraspResult, GraspStatus

__all__ = [
    "CHECK_POINTS",
    "CONTACT_BAND",
    "GRASPED_ANGLE",
    "GraspGoal",
    "GraspPlanner",
    "GraspResult",
    "GraspStatus",
    "clearance_of",
    "gap_profile",
    "grasp_mode",
    "grasp_parameters",
    "grasp_problem",
    "least_clearance_of",
    "plan_grasp",
    "plot_grasp",
    "self_clearance_of",
    "wrap_angle_of",
]
