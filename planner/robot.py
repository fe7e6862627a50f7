"""The robot core: everything the planner derives from a model, built once.

:class:`Robot` is an immutable object built from a :class:`planner.RobotModel`:
the per-section cable-angle tables, the length and actuator boxes, the affine
actuator (tangle) map and its inverse, the arc projector for more than three
cables, the rest pose and the motion limits. Every function of the planner
takes a ``Robot``; functions that also accept a ``RobotModel`` build one on
every call (about 0.1 ms), so build it once for repeated calls.

The actuator map
----------------
For equally spaced cables the tangle map is exactly affine in the per-section
lengths. A cable at angle psi spends, in section j with lengths l_j (N,),

    mean(l_j) + (2/N) sum_m (l_jm - mean(l_j)) cos(psi_jm - psi) + c_j
  = sum_m l_jm (1 + 2 cos(psi_jm - psi)) / N + c_j,

because the guide factor ``sinc(kappa s / 2n)`` cancels between the inverse
kinematics and the length formula (see :mod:`planner.kinematics`). So tangled
lengths are ``c = A l + b`` with a constant, unit lower block-triangular ``A``
(the identity for intrinsic robots) and ``b`` the connector lengths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, readonly_array
from planner.limits import kappa_max
from planner.model import RobotModel, Section
from planner.modelfile import plausibility_warnings, slip_first
from planner.tolerances import LENGTH_TOLERANCE


@dataclass(frozen=True, eq=False)
class ActuatorMap:
    """The tangle map ``c = A l + b`` over flattened (n_sections * N,) lengths.

    Attributes
    ----------
    matrix : ndarray, shape (D, D)
        A = d(cable lengths)/d(section lengths), D = n_sections * N.
    offset : ndarray, shape (D,)
        b (m): the connector lengths the distal cables run through.
    inverse : ndarray, shape (D, D)
        A^-1.
    shape : tuple of int
        (n_sections, N).
    residual : ndarray or None, shape (D, D)
        ``I - P`` with ``P`` the block-diagonal projector of each section's lengths
        onto those of a constant-curvature arc, ``P_im = (1 + 2 cos(psi_i - psi_m)) / N``
        (what ``lengths_from_config(config_from_lengths(l))`` does). ``None`` for
        N = 3, where every length triple is an arc. With N > 3 cables the lengths
        must satisfy N - 3 linear conditions per section (four cables:
        l1 + l3 = l2 + l4), otherwise the cables fight each other.
    """

    matrix: np.ndarray
    offset: np.ndarray
    inverse: np.ndarray
    shape: tuple[int, int]
    residual: np.ndarray | None = None

    def _flat(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float).reshape(*np.shape(x)[:-2], -1)

    def cables(self, section_lengths) -> np.ndarray:
        """Cable lengths (..., n, N) from section lengths (..., n, N) (m)."""
        return (self._flat(section_lengths) @ self.matrix.T + self.offset).reshape(np.shape(section_lengths))

    def sections(self, cable_lengths) -> np.ndarray:
        """Section lengths (..., n, N) from cable lengths (..., n, N) (m)."""
        return ((self._flat(cable_lengths) - self.offset) @ self.inverse.T).reshape(np.shape(cable_lengths))

    def cable_rates(self, section_rates) -> np.ndarray:
        """Cable velocities/accelerations from section ones, (..., n, N)."""
        return (self._flat(section_rates) @ self.matrix.T).reshape(np.shape(section_rates))

    def section_rates(self, cable_rates) -> np.ndarray:
        """Section velocities/accelerations from cable ones, (..., n, N)."""
        return (self._flat(cable_rates) @ self.inverse.T).reshape(np.shape(cable_rates))

    def off_arc(self, section_lengths) -> np.ndarray:
        """Largest deviation (m) of each shape (..., n, N) from an arc, over its sections, shape (...)."""
        return np.max(self.off_arc_sections(section_lengths), axis=-1)

    def off_arc_sections(self, section_lengths) -> np.ndarray:
        """Deviation (m) of each section of each shape (..., n, N) from its nearest arc, shape (..., n)."""
        section_lengths = np.asarray(section_lengths, dtype=float)
        if self.residual is None:
            return np.zeros(section_lengths.shape[:-1])
        off = np.abs(self._flat(section_lengths) @ self.residual.T).reshape(section_lengths.shape)
        return np.max(off, axis=-1)

    def project(self, section_lengths) -> np.ndarray:
        """The arc lengths nearest ``section_lengths`` (..., n, N) (least squares per section; identity for N = 3)."""
        section_lengths = np.asarray(section_lengths, dtype=float)
        if self.residual is None:
            return section_lengths.copy()
        flat = self._flat(section_lengths)
        return (flat - flat @ self.residual.T).reshape(section_lengths.shape)


@dataclass(frozen=True, eq=False)
class BoxBounds:
    """The length and actuator travel boxes widened by a tolerance, as (n_sections, 1) columns (m).

    ``robot.box`` holds them at :data:`planner.tolerances.LENGTH_TOLERANCE` (the safety gate's
    hot path); :meth:`of` builds them for any other tolerance.
    """

    length_lo: np.ndarray
    length_hi: np.ndarray
    actuator_lo: np.ndarray | None  # None: no section has a travel limit
    actuator_hi: np.ndarray | None

    @classmethod
    def of(cls, robot: Robot, tolerance: float) -> BoxBounds:
        """The boxes of ``robot`` widened by ``tolerance`` (m)."""
        act = robot.has_actuator_limits
        return cls(
            readonly_array((robot.length_min - tolerance)[:, None]),
            readonly_array((robot.length_max + tolerance)[:, None]),
            readonly_array((robot.actuator_min - tolerance)[:, None]) if act else None,
            readonly_array((robot.actuator_max + tolerance)[:, None]) if act else None,
        )

    def shaped(self, ndim: int) -> tuple:
        """The four bounds shaped to broadcast against sections-first lengths (n_sections, N, ...) of ``ndim``."""
        if ndim == 2:
            return self.length_lo, self.length_hi, self.actuator_lo, self.actuator_hi
        extra = (slice(None), slice(None)) + (None,) * (ndim - 2)
        return tuple(
            None if b is None else b[extra]
            for b in (self.length_lo, self.length_hi, self.actuator_lo, self.actuator_hi)
        )


@dataclass(frozen=True, eq=False)
class ThroughTable:
    """Proximal section j and the angles of every more distal cable that runs through it.

    Attributes
    ----------
    index : int
        j (0-based).
    section : Section
    distal : int
        Number of more distal sections, ``n_sections - 1 - j``.
    cos_psi, sin_psi : ndarray, shape (distal * N,)
        Angles of the cables of sections j + 1, j + 2, ... in turn.
    """

    index: int
    section: Section
    distal: int
    cos_psi: np.ndarray
    sin_psi: np.ndarray


@dataclass(frozen=True, eq=False, init=False)
class Robot:
    """Everything the planner derives from a model, computed once (read-only arrays).

    Parameters
    ----------
    model : RobotModel

    Raises
    ------
    InvalidInputError
        If ``model`` is not a RobotModel, or its limits admit no feasible shape,
        or its straight mid-length pose (the rest pose every plan can fall back
        to) breaks an actuator travel limit; the message says which limit and
        what range the cables can reach. When a value of the model looks like a
        unit slip (:func:`planner.plausibility_warnings`, e.g. a model loaded with
        ``allow_implausible=True``), the message names the slip first.

    Attributes
    ----------
    model : RobotModel
    name : str
    sections : tuple of Section
    n_sections, n_cables : int
    is_tendon : bool
    length_min, length_max : ndarray, shape (n_sections,)
        Section length box (m).
    actuator_min, actuator_max : ndarray, shape (n_sections,)
        Actuator travel box on the tangled lengths (m); -inf / +inf where the
        model gives none.
    has_actuator_limits : bool
    actuators : ActuatorMap
        ``cables = A @ lengths + b``.
    through : tuple of ThroughTable
        One per proximal section (all but the last), for the tangle.
    straight_config : ndarray, shape (n_sections, 3)
    straight_lengths, straight_cables : ndarray, shape (n_sections, N)
        The rest pose: straight, every cable at its mid-range length.
    reach : float
        Every section at length_max plus connectors (m): a bound on how far the tip can be from the base,
        and the planner's length scale. Actuator travel limits can keep the tip shorter: see
        ``straight_reach``.
    straight_reach : float
        How far from the base the limits let the tip go (m): the height of the tallest straight shape
        inside both the section length boxes and the actuator travel limits. No bent shape goes farther
        (a section's tip is at most its mean cable length from its base, and the mean cable lengths
        of any feasible shape make a feasible straight one).
    straight_reach_lengths : ndarray, shape (n_sections,)
        The section lengths (m) of that straight shape.
    kappa_max : ndarray, shape (n_sections,)
        Each section's maximum curvature over every direction (1/m), eq. (3).
    velocity_max, acceleration_max, jerk_max : ndarray, shape (n_sections, N)
        Actuator motion limits (m/s, m/s^2, m/s^3).
    box : BoxBounds
        The length and travel boxes widened by the feasibility contract's
        :data:`planner.tolerances.LENGTH_TOLERANCE`.
    """

    model: RobotModel
    length_min: np.ndarray
    length_max: np.ndarray
    actuator_min: np.ndarray
    actuator_max: np.ndarray
    has_actuator_limits: bool
    actuators: ActuatorMap
    through: tuple[ThroughTable, ...]
    straight_config: np.ndarray
    straight_lengths: np.ndarray
    straight_cables: np.ndarray
    reach: float
    straight_reach: float
    straight_reach_lengths: np.ndarray
    kappa_max: np.ndarray
    velocity_max: np.ndarray
    acceleration_max: np.ndarray
    jerk_max: np.ndarray
    box: BoxBounds

    def __init__(self, model: RobotModel):
        if not isinstance(model, RobotModel):
            raise InvalidInputError(f"model: expected a planner.RobotModel, got {type(model).__name__}")
        sections = model.sections
        N = model.n_cables
        values = {
            "model": model,
            "length_min": readonly_array([s.length_min for s in sections]),
            "length_max": readonly_array([s.length_max for s in sections]),
            "actuator_min": readonly_array([-np.inf if s.actuator_min is None else s.actuator_min for s in sections]),
            "actuator_max": readonly_array([np.inf if s.actuator_max is None else s.actuator_max for s in sections]),
            "has_actuator_limits": any(s.actuator_min is not None or s.actuator_max is not None for s in sections),
            "actuators": _actuator_map(model),
            "through": _through_tables(model),
            "straight_config": readonly_array(model.straight_config()),
            "straight_lengths": readonly_array(model.straight_lengths()),
            "reach": float(sum(s.length_max + s.connector for s in sections)),
            "kappa_max": readonly_array([kappa_max(s) for s in sections]),
            "velocity_max": readonly_array([[s.velocity_max] * N for s in sections]),
            "acceleration_max": readonly_array([[s.acceleration_max] * N for s in sections]),
            "jerk_max": readonly_array([[s.jerk_max] * N for s in sections]),
        }
        values["straight_cables"] = readonly_array(values["actuators"].cables(values["straight_lengths"]))
        for key, value in values.items():
            object.__setattr__(self, key, value)
        object.__setattr__(self, "box", BoxBounds.of(self, LENGTH_TOLERANCE))
        try:
            _check_feasible_set(self)
        except InvalidInputError as exc:  # a unit slip (allowed by the caller) is named before what it breaks
            raise InvalidInputError(slip_first(plausibility_warnings(model), exc)) from None
        lengths = _tallest_straight(self)
        object.__setattr__(self, "straight_reach_lengths", readonly_array(lengths))
        object.__setattr__(self, "straight_reach", float(lengths.sum() + sum(s.connector for s in sections)))

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, {self.n_sections} {self.sections[0].actuation} sections x {self.n_cables} cables)"

    @property
    def name(self) -> str:
        """The model's name."""
        return self.model.name

    @property
    def sections(self) -> tuple[Section, ...]:
        """The model's sections, base first."""
        return self.model.sections

    @property
    def n_sections(self) -> int:
        """Number of sections."""
        return self.model.n_sections

    @property
    def n_cables(self) -> int:
        """Cables (actuators) per section, N."""
        return self.model.n_cables

    @property
    def is_tendon(self) -> bool:
        """True for cable-driven robots (tangling applies)."""
        return self.model.is_tendon

    def tangled_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest tangled length each cable can have with every section inside its box.

        A box bound of the affine map (exact for three cables; with more cables the
        arc conditions make the true range narrower). Shapes (n_sections, N), m.
        """
        A, b = self.actuators.matrix, self.actuators.offset
        lo_l = np.repeat(self.length_min, self.n_cables)
        hi_l = np.repeat(self.length_max, self.n_cables)
        lo = np.where(A > 0, A * lo_l, A * hi_l).sum(axis=1) + b
        hi = np.where(A > 0, A * hi_l, A * lo_l).sum(axis=1) + b
        shape = (self.n_sections, self.n_cables)
        return lo.reshape(shape), hi.reshape(shape)


def as_robot(robot) -> Robot:
    """``robot`` itself, or ``Robot(robot)`` for a RobotModel (built anew on every call)."""
    if isinstance(robot, Robot):
        return robot
    if isinstance(robot, RobotModel):
        return Robot(robot)
    raise InvalidInputError(f"robot: expected a planner.Robot or planner.RobotModel, got {type(robot).__name__}")


def _actuator_map(model: RobotModel) -> ActuatorMap:
    n, N = model.n_sections, model.n_cables
    D = n * N
    matrix = np.eye(D)
    offset = np.zeros(D)
    if model.is_tendon:
        for k in range(1, n):
            for j in range(k):
                prox = model.sections[j]
                block = (1.0 + 2.0 * np.cos(prox.psi[None, :] - model.sections[k].psi[:, None])) / N
                matrix[k * N : (k + 1) * N, j * N : (j + 1) * N] = block
                offset[k * N : (k + 1) * N] += prox.connector
    residual = None
    if N > 3:
        residual = np.zeros((D, D))
        for j, sec in enumerate(model.sections):
            residual[j * N : (j + 1) * N, j * N : (j + 1) * N] = (
                np.eye(N) - (1.0 + 2.0 * np.cos(sec.psi[:, None] - sec.psi[None, :])) / N
            )
        residual = readonly_array(residual)
    return ActuatorMap(
        matrix=readonly_array(matrix),
        offset=readonly_array(offset),
        inverse=readonly_array(np.linalg.inv(matrix)),
        shape=(n, N),
        residual=residual,
    )


def _through_tables(model: RobotModel) -> tuple[ThroughTable, ...]:
    if not model.is_tendon:
        return ()
    out = []
    for j, section in enumerate(model.sections[:-1]):
        distal = model.sections[j + 1 :]
        out.append(
            ThroughTable(
                index=j,
                section=section,
                distal=len(distal),
                cos_psi=readonly_array(np.concatenate([s.cos_psi for s in distal])),
                sin_psi=readonly_array(np.concatenate([s.sin_psi for s in distal])),
            )
        )
    return tuple(out)


def _check_feasible_set(robot: Robot) -> None:
    """Refuse a model whose limits admit no shape, or whose straight rest pose breaks a travel limit."""
    lo, hi = robot.tangled_range()
    for j, section in enumerate(robot.sections):
        a_lo, a_hi = robot.actuator_min[j], robot.actuator_max[j]
        if a_lo > hi[j].max() or a_hi < lo[j].min():
            raise InvalidInputError(
                f"model {robot.name}: section {j + 1} ({section.name}): the feasible set is empty: its actuator "
                f"travel [{section.actuator_min}, {section.actuator_max}] m lies outside every tangled length its "
                f"cables can have with the sections inside their length boxes "
                f"([{float(lo[j].min()):.4g}, {float(hi[j].max()):.4g}] m); fix actuator_min/actuator_max"
            )
        rest = robot.straight_cables[j]
        if np.any(rest < a_lo) or np.any(rest > a_hi):
            raise InvalidInputError(
                f"model {robot.name}: section {j + 1} ({section.name}): the straight mid-length rest pose puts its "
                f"cables at {float(rest.min()):.4g} m at the actuators, outside the actuator travel "
                f"[{section.actuator_min}, {section.actuator_max}] m; the planner needs the rest pose inside every "
                "limit (it is the cold start and the fallback of every plan): fix actuator_min/actuator_max"
            )


def _tallest_straight(robot: Robot) -> np.ndarray:
    """Section lengths (m) of the tallest straight shape inside the length boxes and the travel limits.

    Straight, every cable of a tendon section k has one length at the actuators: the backbone's height
    ``h_k`` at the section's end (it runs through every proximal section and connector); only tendon
    sections have travel limits. The heights a feasible chain reaches are an interval after every section
    (the one before shifted by the connector and the length box, cut by the travel limits): the top of the
    last one is the tallest shape, and walking back picks each section's length."""
    lo = hi = 0.0
    reached, offsets, boxes = [], [], []
    for j, section in enumerate(robot.sections):
        box_lo, box_hi = robot.length_min[j], robot.length_max[j]
        offset = robot.sections[j - 1].connector if j else 0.0
        lo = max(lo + offset + box_lo, robot.actuator_min[j])
        hi = min(hi + offset + box_hi, robot.actuator_max[j])
        if lo > hi:  # unreachable: the rest pose is inside every limit (checked before)
            raise InvalidInputError(f"model {robot.name}: section {j + 1} ({section.name}): no straight shape fits")
        reached.append((lo, hi))
        offsets.append(offset)
        boxes.append((box_lo, box_hi))
    lengths = np.empty(robot.n_sections)
    height = reached[-1][1]
    for j in range(robot.n_sections - 1, -1, -1):
        below = 0.0
        if j:
            lo, hi = reached[j - 1]
            below = min(hi, height - offsets[j] - boxes[j][0])  # the tallest start that leaves this section room
            below = max(below, lo, height - offsets[j] - boxes[j][1])
        lengths[j] = height - offsets[j] - below
        height = below
    return lengths
