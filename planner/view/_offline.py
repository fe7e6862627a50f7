"""Recordings of a planned trajectory or one reach answer, written to an ``.rrd`` file and/or shown in a viewer."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import check_config
from planner.robot import as_robot
from planner.trajectory import Trajectory
from planner.view._geometry import geometry_samples
from planner.view._recording import (
    TIMELINE,
    check_path,
    check_rate,
    close_recording,
    log_environment,
    log_goals,
    log_limits,
    log_series,
    log_shapes,
    log_styles,
    open_recording,
    require_rerun,
    spawn_viewer,
    tip_path_strips,
)


@contextlib.contextmanager
def _written(path: Path | None, robot, spawn: bool):
    """A recording with the static styles, written to a temporary name and renamed once complete."""
    tmp = None if path is None else path.with_name(f".{path.name}.tmp-{os.getpid()}")
    rec = open_recording(tmp, robot, viewer=spawn and spawn_viewer())
    try:
        log_styles(rec, robot)
        yield rec
        close_recording(rec)
        if tmp is not None:
            os.replace(tmp, path)
    finally:
        if tmp is not None and tmp.exists():
            rec.disconnect()
            tmp.unlink()


def record_trajectory(
    path,
    robot,
    traj: Trajectory,
    goals=None,
    spawn: bool = False,
    *,
    geometry_rate_hz: float | None = 50.0,
    environment=None,
) -> Path | None:
    """Write a Rerun recording of a trajectory: shapes, discs, cables, tip path, goals and every series.

    Parameters
    ----------
    path : str or Path or None
        The .rrd file (written to a temporary name and renamed when complete); None: only the viewer.
    robot : Robot
    traj : Trajectory
        Planned for ``robot``; its series are logged at every sample time ``traj.t`` (s).
    goals : sequence of Goal or TipGoal, optional
        Drawn as numbered points with their tip tangents.
    spawn : bool
        Also show it in a new Rerun viewer (where one can run).
    geometry_rate_hz : float or None
        Rate of the 3-D shapes (Hz); None: every sample.
    environment : Environment, optional
        Obstacles and mount plane to draw.

    Returns
    -------
    Path or None
    """
    robot = as_robot(robot)
    path = check_path(path, spawn)
    check_rate(geometry_rate_hz)
    if not isinstance(traj, Trajectory):
        raise InvalidInputError(f"traj: expected a planner.Trajectory, got {type(traj).__name__}")
    if traj.model_name and traj.model_name != robot.name:
        raise InvalidInputError(f"traj: planned for model {traj.model_name!r}, not {robot.name!r}")
    with _written(path, robot, spawn) as rec:
        rec.log("world/tip_path", tip_path_strips(require_rerun(), traj.tip_position), static=True)
        log_environment(rec, environment, extent=0.5 * robot.reach)
        if goals:
            targets = [getattr(g, "target", g) for g in goals]
            rec.set_time(TIMELINE, duration=0.0)
            log_goals(rec, robot, [g.position for g in targets], [g.direction for g in targets])
        log_limits(rec, robot, float(traj.t[0]), float(traj.t[-1]))
        log_series(rec, robot, traj.t, traj.cable_lengths, section_lengths=traj.section_lengths, config=traj.config)
        picks = geometry_samples(traj.t, geometry_rate_hz)
        log_shapes(rec, robot, traj.t[picks], traj.config[picks])
    return path


def record_reach(path, robot, result, goal, spawn: bool = False, *, environment=None) -> Path | None:
    """Write a Rerun recording of one reach answer at time 0: its shape, cables and lengths, and the goal.

    Parameters
    ----------
    path : str or Path or None
        The .rrd file; None: only the viewer.
    robot : Robot
    result : ReachResult
    goal : TipGoal
    spawn : bool
        Also show it in a new Rerun viewer.
    environment : Environment, optional
        Obstacles and mount plane to draw.

    Returns
    -------
    Path or None
    """
    robot = as_robot(robot)
    path = check_path(path, spawn)
    config = check_config(result.config, robot.n_sections, "result.config")
    cables, lengths = (np.asarray(x, dtype=float)[None] for x in (result.cable_lengths, result.section_lengths))
    with _written(path, robot, spawn) as rec:
        rec.set_time(TIMELINE, duration=0.0)
        log_environment(rec, environment, extent=0.5 * robot.reach)
        log_goals(rec, robot, [goal.position], [goal.direction], [f"goal ({result.status})"])
        log_limits(rec, robot, 0.0, 0.0)
        log_series(rec, robot, [0.0], cables, section_lengths=lengths, config=config[None])
        log_shapes(rec, robot, [0.0], config[None])
    return path
