"""Shape planning for multi-section continuum robots (pure maths, no transport).

Build a :class:`Robot` once from a model (``Robot(load_model("air-octor"))``) and
pass it to every function; see docs/conventions.md for the conventions (SI
units, the common phi frame) and docs/python-api.md for the Python API.
"""

from planner.clearance import environment_clearance, environment_violations
from planner.environment import Box, Capsule, Environment, Plane, Sphere, load_environment
from planner.errors import InvalidInputError
from planner.feasibility import (
    config_violations,
    configs_feasible,
    section_length_violations,
    section_lengths_feasible,
)
from planner.goals import Goal, GoalsFile, load_goals
from planner.grasp import GraspGoal, GraspPlanner, GraspResult, GraspStatus, grasp_mode, plan_grasp
from planner.kinematics import (
    backbone,
    config_from_lengths,
    configs_from_section_lengths,
    lengths_from_config,
    section_frames,
    section_lengths_from_configs,
    section_transform,
    tip_position,
    tip_transform,
)
from planner.limits import (
    f_extremes,
    kappa_2max,
    kappa_max,
    kappa_max_at,
    kappa_max_at_s,
    limits_summary,
    s_at_kappa_max,
    s_range,
    theta_max_at,
)
from planner.model import RobotModel, Section
from planner.modelfile import available_models, load_model, model_from_dict, plausibility_warnings
from planner.motion import (
    MotionPlan,
    MotionPlanner,
    StartChoice,
    choose_start,
    plan_motion,
    splice_lead,
    start_from_measured,
)
from planner.reach import ReachOptions, ReachPlanner, ReachResult, ReachStatus, TipGoal, plan_reach
from planner.robot import ActuatorMap, Robot
from planner.safety import limit_violations
from planner.tangle import tangle, untangle
from planner.teleop import Teleop, TeleopCommand, TeleopFollower, TeleopTarget
from planner.tolerances import ARC_TOLERANCE, LENGTH_TOLERANCE
from planner.trajectory import (
    MotionLimits,
    MotionState,
    Tracker,
    TrackingCoordinates,
    TrackStatus,
    TrackStep,
    TrackTarget,
    Trajectory,
    TrajectoryError,
    TrajectoryState,
    TrajectoryStatus,
    Waypoints,
    limits_from_robot,
    plan_stop,
    plan_trajectory,
)
from planner.workspace import (
    OccupancyGrid,
    Reachability,
    ReachabilityMap,
    Verdict,
    WorkspaceBoundary,
    WorkspaceSample,
    occupancy_grid,
    reachability,
    sample_workspace,
    workspace_boundary,
)

__version__ = "0.2.0"


def load_robot(path, *, allow_implausible: bool = False) -> Robot:
    """``Robot(load_model(path))``: a shipped model name or a TOML file, ready to plan with."""
    return Robot(load_model(path, allow_implausible=allow_implausible))


__all__ = [
    "ARC_TOLERANCE",
    "LENGTH_TOLERANCE",
    "ActuatorMap",
    "Box",
    "Capsule",
    "Environment",
    "Goal",
    "GoalsFile",
    "GraspGoal",
    "GraspPlanner",
    "GraspResult",
    "GraspStatus",
    "InvalidInputError",
    "MotionLimits",
    "MotionPlan",
    "MotionPlanner",
    "MotionState",
    "OccupancyGrid",
    "Plane",
    "ReachOptions",
    "ReachPlanner",
    "ReachResult",
    "ReachStatus",
    "Reachability",
    "ReachabilityMap",
    "Robot",
    "RobotModel",
    "Section",
    "Sphere",
    "StartChoice",
    "Teleop",
    "TeleopCommand",
    "TeleopFollower",
    "TeleopTarget",
    "TipGoal",
    "TrackStatus",
    "TrackStep",
    "TrackTarget",
    "Tracker",
    "TrackingCoordinates",
    "Trajectory",
    "TrajectoryError",
    "TrajectoryState",
    "TrajectoryStatus",
    "Verdict",
    "Waypoints",
    "WorkspaceBoundary",
    "WorkspaceSample",
    "available_models",
    "backbone",
    "choose_start",
    "config_from_lengths",
    "config_violations",
    "configs_feasible",
    "configs_from_section_lengths",
    "environment_clearance",
    "environment_violations",
    "f_extremes",
    "grasp_mode",
    "kappa_2max",
    "kappa_max",
    "kappa_max_at",
    "kappa_max_at_s",
    "lengths_from_config",
    "limit_violations",
    "limits_from_robot",
    "limits_summary",
    "load_environment",
    "load_goals",
    "load_model",
    "load_robot",
    "model_from_dict",
    "occupancy_grid",
    "plan_grasp",
    "plan_motion",
    "plan_reach",
    "plan_stop",
    "plan_trajectory",
    "plausibility_warnings",
    "reachability",
    "s_at_kappa_max",
    "s_range",
    "sample_workspace",
    "section_frames",
    "section_length_violations",
    "section_lengths_feasible",
    "section_lengths_from_configs",
    "section_transform",
    "splice_lead",
    "start_from_measured",
    "tangle",
    "theta_max_at",
    "tip_position",
    "tip_transform",
    "untangle",
    "workspace_boundary",
]
