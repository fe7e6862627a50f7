"""Uniform sampling of the feasible configuration space and the tips it reaches, vectorised.

"Uniform" is with respect to volume in length space: every section's lengths are
drawn uniformly in its length box -- exactly (the cube itself) for three cables; for
N > 3 cables uniformly on the three-dimensional set of arc lengths inside the box
(``l_i = m + a cos psi_i + b sin psi_i``, rejection from a bounding box of
``(m, a, b)``, section by section). Shapes that break an actuator travel limit (tendon
robots: the tangled lengths couple the sections) or that no arc through the guides
produces are rejected. The kept shapes are judged by the feasibility contract itself
(:func:`planner.feasibility.report_sections_first` on the lengths and, through the
affine actuator map, the tangled lengths).

Everything runs on chunks of shapes in the sections-first layout the tangle computes
in, with the arc formulas of :mod:`planner.formulas`: more than a million shapes per
second for a three-section model on two cores (``bench/workspace.py``).
"""

from __future__ import annotations

import contextlib
import logging
import math
from dataclasses import dataclass

import numpy as np

from planner.arcs import arc_from_lengths
from planner.errors import InvalidInputError, check_bool, check_int
from planner.feasibility import report_sections_first
from planner.formulas import NP, arc_entries
from planner.model import Section
from planner.robot import Robot, as_robot
from planner.tolerances import LENGTH_TOLERANCE

log = logging.getLogger(__name__)

#: Shapes drawn per chunk (the memory of a chunk is about 200 bytes per shape and section).
CHUNK = 1 << 14
#: Runs of at least this many shapes show a progress bar when ``progress`` is None (on a terminal).
PROGRESS_FROM = 1_000_000
# Give up when fewer than one draw in this many is feasible.
_MAX_DRAWS_PER_SHAPE = 1000


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class WorkspaceSample:
    """Uniformly sampled feasible shapes and their tips. Arrays are read-only.

    Attributes
    ----------
    robot : Robot
    points : ndarray, shape (n, 3)
        Tip positions (m), base frame.
    configs : ndarray, shape (n, n_sections, 3)
        ``(s [m], kappa [1/m], phi [rad])`` per section; ``points[i]`` is the tip of ``configs[i]``.
    draws : int
        Shapes drawn in the length boxes to keep these ``n`` (the rest broke an actuator limit).
    """

    robot: Robot
    points: np.ndarray
    configs: np.ndarray
    draws: int

    def __len__(self) -> int:
        return len(self.points)

    @property
    def acceptance(self) -> float:
        """Fraction of the draws that were feasible (1.0 for an empty sample)."""
        return len(self.points) / self.draws if self.draws else 1.0


def sample_workspace(robot, n: int, rng: np.random.Generator, *, progress: bool | None = None) -> WorkspaceSample:
    """Uniform sample of the feasible shapes (in length space) and their tips.

    Parameters
    ----------
    robot : Robot or RobotModel
    n : int
        Number of shapes, >= 0.
    rng : numpy.random.Generator
        The only source of randomness (seed it for a reproducible sample).
    progress : bool or None
        Show a tqdm progress bar on stderr; ``None`` (default): for runs of at least
        :data:`PROGRESS_FROM` shapes, when stderr is a terminal.

    Returns
    -------
    WorkspaceSample
        ``points`` (n, 3) and ``configs`` (n, n_sections, 3).

    Raises
    ------
    InvalidInputError
        Bad ``n``, ``rng`` not a numpy Generator, or limits under which fewer than one
        draw in 1000 is feasible.
    """
    robot = as_robot(robot)
    n = check_int(n, "n", low=0)
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(
            f"rng: expected a numpy.random.Generator (numpy.random.default_rng(seed)), got {type(rng).__name__}"
        )
    if progress is not None:
        check_bool(progress, "progress")
    disable = (None if n >= PROGRESS_FROM else True) if progress is None else not progress
    points = np.empty((n, 3))
    configs = np.empty((n, robot.n_sections, 3))
    have = draws = 0
    with _progress_bar(n, f"{robot.name} workspace", disable) as bar:
        while have < n:
            if draws > _MAX_DRAWS_PER_SHAPE * max(n, CHUNK):
                raise InvalidInputError(
                    f"{robot.name}: only {have} feasible shapes in {draws} draws; the actuator limits exclude "
                    "almost all of the length boxes"
                )
            size = min(CHUNK, max(2 * (n - have), 1024))
            tips, cfg = _chunk(robot, size, rng)
            take = min(len(tips), n - have)
            points[have : have + take] = tips[:take]
            configs[have : have + take] = cfg[:take]
            have += take
            draws += size if take == len(tips) else _draws_for(take, len(tips), size)
            bar.update(take)
    log.debug("%s: %d shapes from %d draws", robot.name, n, draws)
    return WorkspaceSample(robot, _readonly(points), _readonly(configs), draws)


class _NoBar:
    """What a disabled progress bar does: nothing."""

    def update(self, _count: int) -> None:
        pass


def _progress_bar(n: int, desc: str, disable: bool | None):
    """A tqdm bar on stderr, or (``disable`` true) a stand-in: tqdm is imported only when a bar may show."""
    if disable is True:
        return contextlib.nullcontext(_NoBar())
    from tqdm import tqdm

    return tqdm(total=n, desc=desc, unit="shape", unit_scale=True, disable=disable)


def _draws_for(take: int, kept: int, size: int) -> int:
    """Draws that produced the first ``take`` of ``kept`` shapes kept out of ``size`` (in proportion)."""
    return math.ceil(size * take / kept)


def _chunk(robot: Robot, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Tips (K, 3) and configurations (K, n, 3) of the feasible shapes among ``size`` draws."""
    lengths = np.stack([_section_lengths(sec, size, rng) for sec in robot.sections])  # (n, N, size)
    if robot.is_tendon and robot.has_actuator_limits:
        flat = lengths.reshape(robot.n_sections * robot.n_cables, size)
        cables = (robot.actuators.matrix @ flat + robot.actuators.offset[:, None]).reshape(lengths.shape)
    else:
        cables = lengths  # intrinsic: the identity; tendon without travel limits: nothing to check
    ok = report_sections_first(robot, lengths, cables, LENGTH_TOLERANCE).ok
    if not np.all(ok):
        lengths = np.ascontiguousarray(lengths[:, :, ok])
    arcs = [_arcs(sec, lengths[j]) for j, sec in enumerate(robot.sections)]
    keep = np.logical_and.reduce([a[3] for a in arcs])
    configs = np.empty((int(keep.sum()), robot.n_sections, 3))
    entries = []
    for j, (s, kappa, phi, _) in enumerate(arcs):
        s, kappa, phi = s[keep], kappa[keep], phi[keep]
        configs[:, j, 0], configs[:, j, 1], configs[:, j, 2] = s, kappa, phi
        entries.append(arc_entries(NP, s, kappa * np.cos(phi), kappa * np.sin(phi)))
    return tips_of_chain(robot, entries), configs


def tips_of_chain(robot: Robot, entries: list) -> np.ndarray:
    """Tip positions (K, 3) from every section's arc transform entries (:func:`planner.formulas.arc_entries`).

    The chain ``A_1 C_1 A_2 C_2 ... A_n C_n`` applied to the origin, evaluated right to
    left on vectors (``v <- p_j + R_j (c_j e_z + v)``): the same product as
    :func:`planner.tip_transform` without forming 4x4 matrices.
    """
    v = None
    for (rot, pos), section in zip(reversed(entries), reversed(robot.sections)):
        c = section.connector
        w = (0.0, 0.0, c) if v is None else (v[0], v[1], v[2] + c)
        v = [pos[i] + rot[i][0] * w[0] + rot[i][1] * w[1] + rot[i][2] * w[2] for i in range(3)]
    return np.stack(v, axis=-1)


def _section_lengths(section: Section, size: int, rng: np.random.Generator) -> np.ndarray:
    """``size`` length vectors (N, size) uniform on the section's arc lengths inside its box."""
    lo, span = section.length_min, section.length_max - section.length_min
    if section.n_cables == 3:  # every length triple is an arc: the cube itself
        return lo + span * rng.random((3, size))
    # N > 3: l = m + a cos psi + b sin psi with m the mean length; a = (2/N) sum (l_i - mid) cos psi_i, so
    # |a| <= (span/N) sum |cos psi_i| (and likewise b): a bounding box of (m, a, b), rejected to the box.
    a_max = span / section.n_cables * float(np.abs(section.cos_psi).sum())
    b_max = span / section.n_cables * float(np.abs(section.sin_psi).sum())
    parts, have = [], 0
    while have < size:
        u = rng.random((3, 2 * size))
        m, a, b = lo + span * u[0], a_max * (2.0 * u[1] - 1.0), b_max * (2.0 * u[2] - 1.0)
        lengths = m + a * section.cos_psi[:, None] + b * section.sin_psi[:, None]
        inside = np.all((lengths >= section.length_min) & (lengths <= section.length_max), axis=0)
        parts.append(lengths[:, inside])
        have += int(inside.sum())
    return np.concatenate(parts, axis=1)[:, :size]


def _arcs(section: Section, lengths: np.ndarray):
    """(s, kappa, phi, ok) of lengths (N, K); ``ok`` False where no arc through the guides has them."""
    try:
        s, kappa, phi = arc_from_lengths(section, lengths)
        return s, kappa, phi, np.ones(lengths.shape[1], dtype=bool)
    except InvalidInputError:  # rare (very few guides): find the offending shapes by halving the batch
        if lengths.shape[1] == 1:
            nan = np.full(1, np.nan)
            return nan, nan, nan, np.zeros(1, dtype=bool)
        half = lengths.shape[1] // 2
        first = _arcs(section, np.ascontiguousarray(lengths[:, :half]))
        second = _arcs(section, np.ascontiguousarray(lengths[:, half:]))
        return tuple(np.concatenate([a, b]) for a, b in zip(first, second))
