"""Trajectory files: CSV (setpoint table) and NPZ (all arrays). Plots: :mod:`planner.plots`.

CSV layout: one header line naming every column with its unit, then one row
per sample, comma separated, every number in its shortest form that reads back
bit for bit (Python's ``repr``)::

    t [s], goal [number], section1.s [m], section1.kappa [1/m], section1.phi [rad], ...,
    section1.length1 [m], ..., section1.cable1 [m], ..., tip.x [m], tip.y [m], tip.z [m]

``t`` is ``k / rate`` for every sample but the last, which is exactly the end
of the motion (0.25 to 1.25 periods after the one before it). ``goal`` is the
1-based number of the goal the sample moves towards or holds at (as in the
command's table and the plot). ``sectionJ.lengthI`` is cable I's length
through section J only (untangled); ``sectionJ.cableI`` is the tangled
setpoint of that cable at its actuator. Files are written to a temporary name
and renamed, so a failed write never leaves a partial file behind.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError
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
    goal : ndarray of int, shape (K,)
        1-based number of the goal each sample moves towards or holds at.
    config : ndarray, shape (K, n_sections, 3)
        (s [m], kappa [1/m], phi [rad]).
    section_lengths, cable_lengths : ndarray, shape (K, n_sections, N)
        Untangled lengths and tangled setpoints (m).
    tip_position : ndarray, shape (K, 3)
        Tip position (m).
    """

    t: np.ndarray
    goal: np.ndarray
    config: np.ndarray
    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    tip_position: np.ndarray


def csv_columns(model) -> list[str]:
    """Column names (with units) of a trajectory CSV for ``model`` (a Robot or RobotModel)."""
    n, N = model.n_sections, model.n_cables
    cols = ["t [s]", "goal [number]"]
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


def _check_model(model, traj) -> None:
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


def write_csv(path, model, traj: Trajectory, *, progress: Callable[[int], None] | None = None) -> Path:
    """Write the setpoint table of ``traj`` as CSV (see the module docstring).

    Parameters
    ----------
    path : str or Path
    model : Robot or RobotModel
        The robot the trajectory was planned for.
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
    goal = (traj.waypoint_index(traj.t) + 1).tolist()
    header = ",".join(csv_columns(model))

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="ascii", newline="\n") as fh:
            fh.write(header + "\n")
            for begin in range(0, table.shape[0], _CHUNK):
                chunk = table[begin : begin + _CHUNK]
                numbers = zip(chunk.tolist(), goal[begin : begin + _CHUNK])
                fh.write("".join(f"{row[0]!r},{g}," + ",".join(map(repr, row[1:])) + "\n" for row, g in numbers))
                if progress is not None:
                    progress(chunk.shape[0])

    _atomic(path, write)
    log.info("wrote %d samples to %s", table.shape[0], path)
    return path


def read_csv(path, model) -> TrajectoryTable:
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
    col = 2
    config = data[:, col : col + 3 * n].reshape(K, n, 3)
    col += 3 * n
    lengths = data[:, col : col + n * N].reshape(K, n, N)
    col += n * N
    cables = data[:, col : col + n * N].reshape(K, n, N)
    col += n * N
    tip = data[:, col : col + 3]
    goal = data[:, 1].astype(int)
    return TrajectoryTable(
        t=data[:, 0], goal=goal, config=config, section_lengths=lengths, cable_lengths=cables, tip_position=tip
    )


def write_npz(path, model, traj: Trajectory) -> Path:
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
            "waypoint_dwell",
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
