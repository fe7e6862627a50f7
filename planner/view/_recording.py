"""Rerun recording streams and what is logged to them: the layout, the viewer, styles, series and shapes.

``rerun`` is imported only inside functions (:func:`require_rerun`), so importing this module never needs it.
"""

from __future__ import annotations

import logging
import shutil
import socket
import subprocess
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError
from planner.view._geometry import DISK_THICKNESS, cable_colors, geometry, quaternions_z_to

log = logging.getLogger(__name__)

APPLICATION_ID = "continuum-planner"
#: The port of the viewer that ``spawn`` starts or reuses (Rerun's default).
VIEWER_PORT = 9876
TIMELINE = "time"
SEQ_TIMELINE = "seq"


def require_rerun():
    """The ``rerun`` module; raises ImportError saying how to install it."""
    try:
        import rerun as rr
    except ImportError as exc:
        raise ImportError("rerun-sdk is not installed: pip install -e '.[view]' (or pip install rerun-sdk)") from exc
    return rr


def check_path(path, spawn: bool) -> Path | None:
    """``path`` as a Path to a ``.rrd`` file in an existing folder, or None (only with ``spawn``: just the viewer);
    raises InvalidInputError otherwise."""
    if path is None:
        if not spawn:
            raise InvalidInputError("path: give a .rrd file to write, or spawn=True to only show it in a viewer")
        return None
    path = Path(path)
    if path.suffix != ".rrd":
        raise InvalidInputError(f"path: a Rerun recording is a .rrd file, got {str(path)!r}")
    if not path.parent.is_dir():
        raise InvalidInputError(f"path: the folder {str(path.parent)!r} does not exist")
    return path


def check_rate(rate_hz):
    """``rate_hz`` itself if it is a finite number > 0 (Hz) or None; raises InvalidInputError otherwise."""
    if rate_hz is not None and not (isinstance(rate_hz, (int, float)) and 0 < rate_hz < float("inf")):
        raise InvalidInputError(f"geometry_rate_hz: must be a number > 0 (Hz) or None, got {rate_hz!r}")
    return rate_hz


def blueprint(robot=None):
    """The default layout: the 3-D view (looking at ``robot``'s workspace) beside the cable setpoints,
    section lengths and (s, kappa, phi)."""
    import rerun.blueprint as rrb

    eye = None
    if robot is not None:
        size = sum(s.length_max + s.connector for s in robot.sections)
        eye = rrb.EyeControls3D(position=[0.75 * size, -0.75 * size, 0.75 * size], look_target=[0.0, 0.0, 0.4 * size])
    legend = rrb.PlotLegend(corner=rrb.Corner2D.RightBottom)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="robot", eye_controls=eye),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/cables", name="cable setpoints [m]", plot_legend=legend),
                rrb.TimeSeriesView(origin="plots/lengths", name="section lengths [m]", plot_legend=legend),
                rrb.TimeSeriesView(origin="plots/config", name="s [m], kappa [1/m], phi [rad]", plot_legend=legend),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def viewer_executable() -> str | None:
    """The Rerun viewer bundled with rerun-sdk (the same version), else ``rerun`` on the PATH, else None."""
    try:
        import rerun_cli
    except ImportError:
        rerun_cli = None
    if rerun_cli is not None:
        bundled = Path(rerun_cli.__file__).with_name("rerun")
        if bundled.is_file():
            return str(bundled)
    return shutil.which("rerun")


def spawn_viewer() -> bool:
    """Start a Rerun viewer listening on :data:`VIEWER_PORT` unless one already is (at this process's
    priority); False, with a warning, when none can be started."""
    try:
        with socket.create_connection(("127.0.0.1", VIEWER_PORT), timeout=0.2):
            return True
    except OSError:
        pass
    executable = viewer_executable()
    if executable is None:
        log.warning("no Rerun viewer found (pip install rerun-sdk)")
        return False
    try:
        subprocess.Popen(
            [executable, f"--port={VIEWER_PORT}", "--expect-data-soon", "--hide-welcome-screen"],
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    except OSError as exc:
        log.warning("could not start the Rerun viewer %s: %s", executable, exc)
        return False
    return True


def open_recording(path, robot=None, *, viewer: bool = False, recording_id: str | None = None):
    """A Rerun recording stream writing ``path`` (.rrd; None: none) with the default :func:`blueprint`, and
    with ``viewer`` also streaming to the viewer on :data:`VIEWER_PORT` (see :func:`spawn_viewer`)."""
    rr = require_rerun()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
    sinks = [] if path is None else [rr.FileSink(str(path))]
    if viewer:
        sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"))
    if not sinks:
        raise RuntimeError("no Rerun viewer could be started and no file was asked for: nothing to record to")
    rec.set_sinks(*sinks, default_blueprint=blueprint(robot))
    return rec


def time_columns(rr, times, seq=None) -> list:
    """The index of ``send_columns``: ``times`` (K,) (s) on the ``time`` timeline, and ``seq`` (K,) on ``seq``."""
    index = [rr.TimeColumn(TIMELINE, duration=np.asarray(times, dtype=float))]
    if seq is not None:
        index.append(rr.TimeColumn(SEQ_TIMELINE, sequence=np.asarray(seq, dtype=np.int64)))
    return index


def log_styles(rec, robot, *, measured: bool = False) -> None:
    """Static styles: axes (z up), series names and colours, disc sizes, cable colours."""
    rr = require_rerun()
    colors = cable_colors(robot.n_sections, robot.n_cables)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/base", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.008, colors=[[0, 0, 0]]), static=True)
    rec.log("world/connectors", rr.LineStrips3D.from_fields(radii=0.006, colors=[[40, 40, 40]]), static=True)
    rec.log("world/tip", rr.Points3D.from_fields(radii=0.01, colors=[[220, 30, 30]]), static=True)
    for j, section in enumerate(robot.sections):
        name = section.name or f"section {j + 1}"
        sec = f"section{j + 1}"
        strips = rr.LineStrips3D.from_fields
        rec.log(f"world/backbone/{sec}", strips(radii=0.004, colors=[[90, 90, 90]]), static=True)
        rec.log(f"world/cables/{sec}", strips(radii=0.0025, colors=colors[j]), static=True)
        for i in range(robot.n_cables):
            color = colors[j, i]
            style = rr.SeriesLines(names=f"{name} cable {i + 1}", colors=color)
            rec.log(f"plots/cables/{sec}/cable{i + 1}", style, static=True)
            style = rr.SeriesLines(names=f"{name} length {i + 1}", colors=color)
            rec.log(f"plots/lengths/{sec}/length{i + 1}", style, static=True)
            if measured:
                rec.log(
                    f"plots/cables/{sec}/measured/cable{i + 1}",
                    rr.SeriesLines(names=f"{name} cable {i + 1} measured", colors=color // 2 + 127, widths=0.8),
                    static=True,
                )
        if measured:
            rec.log(f"world/measured/backbone/{sec}", strips(radii=0.003, colors=[[70, 130, 220]]), static=True)
        for key, unit in (("s", "m"), ("kappa", "1/m"), ("phi", "rad")):
            rec.log(f"plots/config/{sec}/{key}", rr.SeriesLines(names=f"{name} {key} [{unit}]"), static=True)
        for group, key in limit_keys(section):
            style = rr.SeriesLines(names=f"{name} {key}", colors=colors[j, 0], widths=0.6)
            rec.log(f"plots/{group}/{sec}/{key}", style, static=True)
    rec.log("world/disks", rr.Cylinders3D(colors=[[200, 200, 210, 160]]), static=True)


def limit_keys(section) -> list[tuple[str, str]]:
    """(plot group, attribute) of every limit of ``section`` drawn as a series: lengths, and actuator travel if set."""
    keys = [("lengths", "length_min"), ("lengths", "length_max")]
    return keys + [("cables", k) for k in ("actuator_min", "actuator_max") if getattr(section, k) is not None]


def log_limits(rec, robot, t0: float, t1: float) -> None:
    """Every section's length and actuator travel limits as flat series from ``t0`` to ``t1`` (s)."""
    rr = require_rerun()
    index = time_columns(rr, [t0, t1])
    for j, section in enumerate(robot.sections):
        for group, key in limit_keys(section):
            value = float(getattr(section, key))
            rec.send_columns(f"plots/{group}/section{j + 1}/{key}", index, rr.Scalars.columns(scalars=[value, value]))


def log_shapes(rec, robot, times, config, *, prefix: str = "world", points_per_section: int = 20) -> None:
    """The 3-D entities of shapes ``config`` (G, n, 3) at ``times`` (G,) (s), under ``prefix``."""
    rr = require_rerun()
    config = np.asarray(config, dtype=float)
    count = len(config)
    geo = geometry(robot, config, points_per_section)
    index = time_columns(rr, times)
    ones = np.ones(count, dtype=int)
    for j in range(robot.n_sections):
        strips = rr.LineStrips3D.columns(strips=geo.backbone[j])
        rec.send_columns(f"{prefix}/backbone/section{j + 1}", index, strips.partition(ones))
    if prefix != "world":  # the measured state: its backbone only
        return
    for k, paths in enumerate(geo.cables):
        strips = rr.LineStrips3D.columns(strips=paths.reshape(count * robot.n_cables, -1, 3))
        rec.send_columns(f"world/cables/section{k + 1}", index, strips.partition(ones * robot.n_cables))
    n_conn = geo.connectors.shape[-3]
    if n_conn:
        strips = rr.LineStrips3D.columns(strips=geo.connectors.reshape(-1, 2, 3))
        rec.send_columns("world/connectors", index, strips.partition(ones * n_conn))
    n_disks = geo.disk_radii.size
    disks = rr.Cylinders3D.columns(
        centers=geo.disk_centers.reshape(-1, 3),
        quaternions=quaternions_z_to(geo.disk_normals.reshape(-1, 3)),
        radii=np.tile(geo.disk_radii, count),
        lengths=np.full(count * n_disks, DISK_THICKNESS),
    )
    rec.send_columns("world/disks", index, disks.partition(ones * n_disks))
    rec.send_columns("world/tip", index, rr.Points3D.columns(positions=geo.tip).partition(ones))


def log_series(
    rec, robot, times, cable_lengths, *, section_lengths=None, config=None, seq=None, measured: bool = False
) -> None:
    """Time series at ``times`` (K,) (s) of cable setpoints (K, n, N) (or ``measured`` lengths), and
    optionally of section lengths (K, n, N) and configurations (K, n, 3); ``seq`` (K,) adds that timeline."""
    rr = require_rerun()
    index = time_columns(rr, times, seq)
    for j in range(robot.n_sections):
        sec = f"section{j + 1}" + ("/measured" if measured else "")
        for i in range(robot.n_cables):
            column = rr.Scalars.columns(scalars=np.ascontiguousarray(cable_lengths[:, j, i]))
            rec.send_columns(f"plots/cables/{sec}/cable{i + 1}", index, column)
            if section_lengths is not None:
                column = rr.Scalars.columns(scalars=np.ascontiguousarray(section_lengths[:, j, i]))
                rec.send_columns(f"plots/lengths/{sec}/length{i + 1}", index, column)
        if config is not None:
            for c, key in enumerate(("s", "kappa", "phi")):
                column = rr.Scalars.columns(scalars=np.ascontiguousarray(config[:, j, c]))
                rec.send_columns(f"plots/config/{sec}/{key}", index, column)


def log_goals(rec, robot, positions, directions=(), labels=None, *, entity: str = "world/goals") -> None:
    """Goal points (G, 3) (m) with labels, and tip tangent arrows where a direction (3,) is given (None: none)."""
    rr = require_rerun()
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    labels = [str(v) for v in (labels or range(1, len(positions) + 1))]
    rec.log(entity, rr.Points3D(positions, radii=0.01, colors=[[230, 40, 40]], labels=labels, show_labels=True))
    pairs = [(p, np.asarray(d, dtype=float)) for p, d in zip(positions, directions) if d is not None]
    if pairs:
        size = 0.25 * sum(s.length_mid for s in robot.sections)
        vectors = [size * d / np.linalg.norm(d) for _, d in pairs]
        arrows = rr.Arrows3D(origins=[p for p, _ in pairs], vectors=vectors, colors=[230, 40, 40])
        rec.log(f"{entity}/direction", arrows)
    else:
        rec.log(f"{entity}/direction", rr.Clear(recursive=False))


def _quaternion_of(matrix: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a proper rotation matrix (3, 3)."""
    m = np.asarray(matrix, dtype=float)
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def log_environment(rec, environment, *, extent: float = 1.0, entity: str = "world/environment") -> None:
    """The obstacles (grey, labelled; their margins not drawn) and the mount plane (a square of half-width
    ``extent`` m), static. Nothing for None."""
    if environment is None:
        return
    rr = require_rerun()
    grey = [[150, 150, 150, 160]]
    for i, obstacle in enumerate(environment.obstacles):
        label = [environment.label(i)]
        key = f"{entity}/obstacle_{i}"
        if obstacle.kind == "sphere":
            shape = rr.Ellipsoids3D(
                centers=[obstacle.center], half_sizes=[[obstacle.radius] * 3], colors=grey, labels=label
            )
        elif obstacle.kind == "capsule":
            a, b = np.asarray(obstacle.a), np.asarray(obstacle.b)
            length = float(np.linalg.norm(b - a))
            axis = (b - a) / length if length > 0 else np.array([0.0, 0.0, 1.0])
            shape = rr.Capsules3D(
                lengths=[length],
                radii=[obstacle.radius],
                translations=[a],
                quaternions=quaternions_z_to(axis[None]),
                colors=grey,
                labels=label,
            )
        else:
            shape = rr.Boxes3D(
                centers=[obstacle.center],
                half_sizes=[obstacle.half_extents],
                quaternions=[_quaternion_of(obstacle.matrix)],
                colors=grey,
                labels=label,
            )
        rec.log(key, shape, static=True)
    if environment.mount is not None:
        n = np.asarray(environment.mount.normal)
        rec.log(
            f"{entity}/mount",
            rr.Boxes3D(
                centers=[np.asarray(environment.mount.point) - 0.0005 * n],
                half_sizes=[[extent, extent, 0.0005]],
                quaternions=quaternions_z_to(n[None]),
                colors=[[210, 180, 140, 60]],
                labels=["mount plane"],
            ),
            static=True,
        )


def close_recording(rec) -> None:
    """Flush and close every sink; a viewer that could not be reached is only a warning (the file is written)."""
    try:
        rec.flush()
    except RuntimeError as exc:
        log.warning("rerun: %s", exc)
    rec.disconnect()


def tip_path_strips(rr, points):
    """A LineStrips3D of one tip path ``points`` (K, 3) (m)."""
    return rr.LineStrips3D([points], radii=0.002, colors=[[240, 200, 60]])
