"""Shape planning for multi-section continuum robots (pure maths, no transport)."""

from planner.errors import InvalidInputError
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
from planner.model import RobotModel, Section, available_models, load_model, model_from_dict
from planner.reach import ReachOptions, ReachPlanner, ReachResult, ReachStatus, TipGoal, plan_reach
from planner.tangle import tangle, untangle
from planner.trajectory import MotionLimits, Trajectory, TrajectoryError, limits_from_model, plan_trajectory

__all__ = [
    "InvalidInputError",
    "MotionLimits",
    "ReachOptions",
    "ReachPlanner",
    "ReachResult",
    "ReachStatus",
    "RobotModel",
    "Section",
    "TipGoal",
    "Trajectory",
    "TrajectoryError",
    "available_models",
    "backbone",
    "config_from_lengths",
    "configs_from_section_lengths",
    "f_extremes",
    "kappa_2max",
    "kappa_max",
    "kappa_max_at",
    "kappa_max_at_s",
    "lengths_from_config",
    "limits_from_model",
    "limits_summary",
    "load_model",
    "model_from_dict",
    "plan_reach",
    "plan_trajectory",
    "s_at_kappa_max",
    "s_range",
    "section_frames",
    "section_lengths_from_configs",
    "section_transform",
    "tangle",
    "theta_max_at",
    "tip_position",
    "tip_transform",
    "untangle",
]
