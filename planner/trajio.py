"""Trajectory files: CSV (setpoint table), NPZ (all arrays) and a PNG overview plot.

CSV layout: one header line naming every column with its unit, then one row
per sample, comma separated, every number with 17 significant digits (so it
reads back bit for bit)::

    t [s], section1.s [m], section1.kappa [1/m], section1.phi [rad], ...,
    section1.length1 [m], ..., section1.cable1 [m], ..., tip.x [m], tip.y [m], tip.z [m]

``sectionJ.lengthI`` is cable I's length through section J only (untangled);
``sectionJ.cableI`` is the tangled setpoint of that cable at its actuator.
Files are written to a temporary name and renamed, so a failed write never
leaves a partial file behind.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import backbone
from planner.model import RobotModel
from planner.trajectory import Trajectory

log = logging.getLogger(__name__)

_CHUNK = 2000


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """The arrays of a trajectory CSV file.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times (s).
    config : ndarray, shape (K, n_sections, 3)
        (s [m], kappa [1/m], phi [rad]).
    section_lengths, cable_lengths : ndarray, shape (K, n_sections, N)
        Untangled lengths and tangled setpoints (m).
    tip_position : ndarray, shape (K, 3)
        Tip position (m).
    """

    t: np.ndarray
    config: np.ndarray
    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    tip_position: np.ndarray


def csv_columns(model: RobotModel) -> list[str]:
    """Column names (with units) of a trajectory CSV for ``model``."""
    n, N = model.n_sections, model.n_cables
    cols = ["t [s]"]
    for j in range(1, n + 1):
        cols += [f"section{j}.s [m]", f"section{j}.kappa [1/m]", f"section{j}.phi [rad]"]
    cols += [f"section{j}.length{i} [m]" for j in range(1, n + 1) for i in range(1, N + 1)]
    cols += [f"section{j}.cable{i} [m]" for j in range(1, n + 1) for i in range(1, N + 1)]
    cols += ["tip.x [m]", "tip.y [m]", "tip.z [m]"]
    return cols


def _table(traj) -> np.ndarray:
    K = traj.t.shape[0]
    return np.column_stack(
        [
            traj.t,
            np.asarray(traj.config).reshape(K, -1),
            np.asarray(traj.section_lengths).reshape(K, -1),
            np.asarray(traj.cable_lengths).reshape(K, -1),
            traj.tip_position,
        ]
    )


def _check_model(model: RobotModel, traj) -> None:
    name = getattr(traj, "model_name", "")
    if name and name != model.name:
        raise InvalidInputError(f"model: the trajectory was planned for {name!r}, not {model.name!r}")
    want = (model.n_sections, model.n_cables)
    if np.shape(traj.section_lengths)[1:] != want:
        raise InvalidInputError(f"trajectory: section_lengths must be (K, {want[0]}, {want[1]}) for {model.name}")


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_csv(path, model: RobotModel, traj: Trajectory, *, progress: Callable[[int], None] | None = None) -> Path:
    """Write the setpoint table of ``traj`` as CSV (see the module docstring).

    Parameters
    ----------
    path : str or Path
    model : RobotModel
        The model the trajectory was planned for.
    traj : Trajectory
    progress : callable, optional
        Called with the number of rows written after every chunk.

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    _check_model(model, traj)
    table = _table(traj)
    header = ",".join(csv_columns(model))

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="ascii", newline="\n") as fh:
            fh.write(header + "\n")
            for begin in range(0, table.shape[0], _CHUNK):
                chunk = table[begin : begin + _CHUNK]
                np.savetxt(fh, chunk, fmt="%.17g", delimiter=",")
                if progress is not None:
                    progress(chunk.shape[0])

    _atomic(path, write)
    log.info("wrote %d samples to %s", table.shape[0], path)
    return path


def read_csv(path, model: RobotModel) -> TrajectoryTable:
    """Read a trajectory CSV written by :func:`write_csv`.

    Raises
    ------
    InvalidInputError
        Missing file, a header that does not match ``model``'s columns, or
        rows that are not numbers; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such trajectory file")
    with open(path, encoding="ascii") as fh:
        header = fh.readline().rstrip("\n").split(",")
        want = csv_columns(model)
        if header != want:
            first = next((k for k, (w, h) in enumerate(zip(want, header)) if w != h), min(len(want), len(header)))
            got = header[first] if first < len(header) else "(none)"
            expected = want[first] if first < len(want) else "(none)"
            raise InvalidInputError(
                f"{path}: header does not match model {model.name} ({len(want)} columns expected, got "
                f"{len(header)}): column {first + 1} is {got!r}, expected {expected!r}"
            )
        try:
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise InvalidInputError(f"{path}: rows must be {len(want)} comma-separated numbers: {exc}") from None
    if data.shape[1] != len(want):
        raise InvalidInputError(f"{path}: expected {len(want)} columns per row, got {data.shape[1]}")
    n, N = model.n_sections, model.n_cables
    K = data.shape[0]
    col = 1
    config = data[:, col : col + 3 * n].reshape(K, n, 3)
    col += 3 * n
    lengths = data[:, col : col + n * N].reshape(K, n, N)
    col += n * N
    cables = data[:, col : col + n * N].reshape(K, n, N)
    col += n * N
    tip = data[:, col : col + 3]
    return TrajectoryTable(t=data[:, 0], config=config, section_lengths=lengths, cable_lengths=cables, tip_position=tip)


def write_npz(path, model: RobotModel, traj: Trajectory) -> Path:
    """Write every array of ``traj`` (and its limits and metadata) to a NumPy ``.npz`` file.

    Keys: the :class:`~planner.trajectory.Trajectory` array fields by name,
    ``limits_velocity``/``limits_acceleration``/``limits_jerk`` (n_sections, N),
    ``duration``, ``rate_hz``, ``retime_factor``, ``model`` and ``columns`` (the
    CSV column names).
    """
    path = Path(path)
    _check_model(model, traj)
    arrays = {
        name: np.asarray(getattr(traj, name))
        for name in (
            "t",
            "section_lengths",
            "config",
            "cable_lengths",
            "tip_position",
            "section_velocity",
            "section_acceleration",
            "cable_velocity",
            "cable_acceleration",
            "waypoint_times",
            "rest_at",
        )
    }
    arrays.update(
        limits_velocity=np.asarray(traj.limits.velocity),
        limits_acceleration=np.asarray(traj.limits.acceleration),
        limits_jerk=np.asarray(traj.limits.jerk),
        duration=np.float64(traj.duration),
        rate_hz=np.float64(traj.rate_hz),
        retime_factor=np.float64(traj.retime_factor),
        model=np.str_(model.name),
        columns=np.array(csv_columns(model)),
    )

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    _atomic(path, write)
    return path


def plot_trajectory(path, model: RobotModel, traj: Trajectory, *, snapshots: int = 8) -> Path:
    """Save a PNG overview: setpoints, lengths and rates against time with limits, and 3-D backbones.

    Panels: tangled cable setpoints with the actuator travel limits; untangled
    section lengths with the length box; cable velocities with the velocity
    limits; ``snapshots`` backbone shapes in 3-D (:func:`planner.backbone`).
    Uses matplotlib's non-interactive Agg backend.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    _check_model(model, traj)
    N = model.n_cables
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig = plt.figure(figsize=(14, 9), layout="constrained")
    grid = fig.add_gridspec(3, 2)
    ax_c = fig.add_subplot(grid[0, 0])
    ax_l = fig.add_subplot(grid[1, 0], sharex=ax_c)
    ax_v = fig.add_subplot(grid[2, 0], sharex=ax_c)
    ax_3d = fig.add_subplot(grid[:, 1], projection="3d")
    t = traj.t
    for j, section in enumerate(model.sections):
        color = colors[j % len(colors)]
        label = section.name or f"section {j + 1}"
        for i in range(N):
            kw = {"label": label} if i == 0 else {}
            ax_c.plot(t, traj.cable_lengths[:, j, i], color=color, lw=1, **kw)
            ax_l.plot(t, traj.section_lengths[:, j, i], color=color, lw=1, **kw)
            ax_v.plot(t, traj.cable_velocity[:, j, i], color=color, lw=1, **kw)
        for bound in (section.actuator_min, section.actuator_max):
            if bound is not None:
                ax_c.axhline(bound, color=color, ls="--", lw=0.8)
        for bound in (section.length_min, section.length_max):
            ax_l.axhline(bound, color=color, ls="--", lw=0.8)
        vmax = float(np.max(traj.limits.velocity[j]))
        for bound in (-vmax, vmax):
            ax_v.axhline(bound, color=color, ls="--", lw=0.8)
    ax_c.set_ylabel("cable setpoint [m]")
    ax_c.set_title(f"{model.name}: tangled setpoints (dashed: actuator travel limits)")
    ax_l.set_ylabel("section length [m]")
    ax_l.set_title("untangled per-section lengths (dashed: length limits)")
    ax_v.set_ylabel("cable velocity [m/s]")
    ax_v.set_xlabel("t [s]")
    ax_v.set_title("setpoint velocities (dashed: velocity limits)")
    for ax in (ax_c, ax_l, ax_v):
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize="small")
    count = max(2, min(int(snapshots), traj.t.size))
    index = np.unique(np.linspace(0, traj.t.size - 1, count).round().astype(int))
    shapes = backbone(model, traj.config[index])
    cmap = plt.get_cmap("viridis")
    for k, (i, pts) in enumerate(zip(index, shapes)):
        ax_3d.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=cmap(k / max(1, len(index) - 1)), label=f"t = {t[i]:.2f} s")
    ax_3d.plot(*traj.tip_position.T, color="k", lw=0.6, ls=":", label="tip path")
    span = float(np.max(np.ptp(shapes.reshape(-1, 3), axis=0))) or 1.0
    centre = 0.5 * (shapes.reshape(-1, 3).max(axis=0) + shapes.reshape(-1, 3).min(axis=0))
    for setter, c in zip((ax_3d.set_xlim, ax_3d.set_ylim, ax_3d.set_zlim), centre):
        setter(c - 0.55 * span, c + 0.55 * span)
    ax_3d.set_xlabel("x [m]")
    ax_3d.set_ylabel("y [m]")
    ax_3d.set_zlabel("z [m]")
    ax_3d.set_title("backbone snapshots")
    ax_3d.legend(loc="upper left", fontsize="small")

    def write(tmp: Path) -> None:
        fig.savefig(tmp, dpi=100, format="png")

    try:
        _atomic(path, write)
    finally:
        plt.close(fig)
    return path
