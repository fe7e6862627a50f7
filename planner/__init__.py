"""Shape planning for multi-section continuum robots (pure maths, no transport)."""

from planner.errors import InvalidInputError
from planner.kinematics import (
    backbone,
    config_from_lengths,
    lengths_from_config,
    section_frames,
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
from planner.tangle import tangle, untangle

__all__ = [
    "InvalidInputError",
    "RobotModel",
    "Section",
    "available_models",
    "backbone",
    "config_from_lengths",
    "f_extremes",
    "kappa_2max",
    "kappa_max",
    "kappa_max_at",
    "kappa_max_at_s",
    "lengths_from_config",
    "limits_summary",
    "load_model",
    "model_from_dict",
    "s_at_kappa_max",
    "s_range",
    "section_frames",
    "section_transform",
    "tangle",
    "theta_max_at",
    "tip_position",
    "tip_transform",
    "untangle",
]
