"""Operator modes (paper Sec. IV): joystick commands to shapes, and the target a held command moves.

:class:`Teleop` maps one command to a shape (:mod:`planner.teleop._modes` documents the four modes);
:class:`TeleopFollower` turns the held command into the target a :class:`planner.Tracker` follows every
control tick.
"""

from planner.teleop._follow import PATH_CHECKS, TeleopFollower, TeleopTarget
from planner.teleop._modes import (
    DEFLECTION_SLACK,
    INSET,
    KAPPA_RATE,
    MAX_STEP,
    MODES,
    PHI_RATE,
    SCALES,
    SECTION_MODES,
    TIP_SPEED,
    TIP_TOLERANCE,
    Teleop,
    TeleopCommand,
)

__all__ = [
    "DEFLECTION_SLACK",
    "INSET",
    "KAPPA_RATE",
    "MAX_STEP",
    "MODES",
    "PATH_CHECKS",
    "PHI_RATE",
    "SCALES",
    "SECTION_MODES",
    "TIP_SPEED",
    "TIP_TOLERANCE",
    "Teleop",
    "TeleopCommand",
    "TeleopFollower",
    "TeleopTarget",
]
