"""Rerun recordings of the robot: reach answers, trajectories and the live setpoint stream.

The only module that imports ``rerun`` (rerun-sdk, the optional extra ``pip install -e '.[view]'``),
and only inside functions: ``import planner`` never needs it. A recording is an ``.rrd`` file; open it
with ``rerun FILE.rrd`` (``python -m rerun FILE.rrd``). Everything is in SI units on one timeline,
``time`` (s: the trajectory's own time, or the service's wall clock since the recorder started); the
service's setpoints are also on the ``seq`` timeline. Entities (``j``, ``i`` 1-based):

=========================================  =============  ==============================================
``world/backbone/section<j>``              LineStrips3D   the backbone of section j (its arc)
``world/connectors``                       LineStrips3D   the rigid connectors after the sections
``world/disks``                            Cylinders3D    guide discs (tendon) or end plates (intrinsic)
``world/cables/section<j>``                LineStrips3D   one strip per cable of section j: from the base
                                                          disc through every hole to its end disc
``world/tip``, ``world/tip_path``          Points3D, ...  the tip and its planned path
``world/goals``, ``world/goals/direction`` Points3D, ...  the goals and their tip tangents
``plots/cables/section<j>/cable<i>``       Scalars        the tangled cable setpoints (m)
``plots/cables/section<j>/actuator_min``   Scalars        its travel limits, when the model has them
``plots/lengths/section<j>/length<i>``     Scalars        per-section lengths, and ``length_min/max``
``plots/config/section<j>/s|kappa|phi``    Scalars        m, 1/m, rad
=========================================  =============  ==============================================

A :class:`ServiceRecorder` adds ``plots/cables/section<j>/measured/cable<i>`` and
``world/measured/backbone/section<j>`` (the controller's state), ``world/goal`` and
``world/plan/tip_path`` per plan, and ``events`` (a text log). The 3-D entities are logged at
``geometry_rate_hz`` (50 Hz for a trajectory, with its last sample; 30 Hz for the service), the time
series at every sample. The default layout (:func:`blueprint`) puts the 3-D view beside the plots.

The package: ``_geometry`` (numpy geometry of the shapes), ``_recording`` (Rerun streams, layout,
viewer and what is logged), ``_offline`` (:func:`record_trajectory`, :func:`record_reach`),
``_service`` (:class:`ServiceRecorder` and its recording process, ``python -m planner.view``).
"""

from planner.view._geometry import (
    DISK_SCALE,
    DISK_THICKNESS,
    INTRINSIC_STATIONS,
    Geometry,
    cable_colors,
    geometry,
    geometry_samples,
    quaternions_z_to,
    stations,
)
from planner.view._offline import record_reach, record_trajectory
from planner.view._recording import (
    APPLICATION_ID,
    SEQ_TIMELINE,
    TIMELINE,
    VIEWER_PORT,
    blueprint,
    log_goals,
    log_limits,
    log_series,
    log_shapes,
    log_styles,
    open_recording,
    require_rerun,
    spawn_viewer,
    viewer_executable,
)
from planner.view._service import FLUSH_PERIOD, ServiceRecorder

__all__ = [
    "APPLICATION_ID",
    "DISK_SCALE",
    "DISK_THICKNESS",
    "FLUSH_PERIOD",
    "INTRINSIC_STATIONS",
    "SEQ_TIMELINE",
    "TIMELINE",
    "VIEWER_PORT",
    "Geometry",
    "ServiceRecorder",
    "blueprint",
    "cable_colors",
    "geometry",
    "geometry_samples",
    "log_goals",
    "log_limits",
    "log_series",
    "log_shapes",
    "log_styles",
    "open_recording",
    "quaternions_z_to",
    "record_reach",
    "record_trajectory",
    "require_rerun",
    "spawn_viewer",
    "stations",
    "viewer_executable",
]
