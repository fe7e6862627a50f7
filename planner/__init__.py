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
from planner.model import RobotModel, Section, available_models, load_model, model_from_dict
from planner.tangle import tangle, untangle

__all__ = [
    "InvalidInputError",
    "RobotModel",
    "Section",
    "available_models",
    "backbone",
    "config_from_lengths",
    "lengths_from_config",
    "load_model",
    "model_from_dict",
    "section_frames",
    "section_transform",
    "tangle",
    "tip_position",
    "tip_transform",
    "untangle",
]
