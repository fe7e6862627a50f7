"""Robot description: sections and models (what a model file says, validated).

The derived per-model data the planner computes with (cable-angle tables, boxes,
the affine actuator map, ...) lives in :class:`planner.Robot`, built once from a
:class:`RobotModel`. Model files are read by :mod:`planner.modelfile`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.errors import ANGLE_MAX, InvalidInputError, is_real, readonly_array

#: How a section is actuated: ``"intrinsic"`` actuators extend along the section
#: (OctArm's McKibben muscles); ``"tendon"`` cables are routed through guide discs
#: (Air-Octor).
ACTUATIONS = ("intrinsic", "tendon")


@dataclass(frozen=True)
class Section:
    """One constant-curvature section and its actuators (or cables).

    Parameters
    ----------
    actuation : {"intrinsic", "tendon"}
        ``"intrinsic"``: actuators inside the section extend along it (OctArm);
        ``"tendon"``: cables routed through ``guides`` guide discs (Air-Octor).
    radius : float
        Distance d from the backbone to the actuators/cables (m), > 0.
    cable_angles : tuple of float
        Angles psi_i of the N actuators/cables in the common no-twist frame (rad);
        N >= 3, equally spaced.
    length_min, length_max : float
        Limits of every actuator/cable length *through this section* (m),
        0 < length_min < length_max.
    velocity_max, acceleration_max, jerk_max : float
        Actuator motion limits (m/s, m/s^2, m/s^3), > 0.
    guides : int or None
        Number n of cable guides (tendon sections only), >= 1.
    connector : float
        Length of the rigid connector after this section (m), >= 0.
    actuator_min, actuator_max : float or None
        Travel limits on the tangled cable length measured at the actuator (m),
        tendon sections only; ``None`` for no extra limit.
    name : str
        Label used in output.
    trunk_radius : float or None
        Radius of the trunk's outer surface (m), > 0: what touches objects and obstacles.
        ``None`` (default): the cable radius ``radius``.

    Attributes
    ----------
    cos_psi, sin_psi : ndarray, shape (N,)
        Cosines and sines of the cable angles (read-only), computed once.
    """

    actuation: str
    radius: float
    cable_angles: tuple[float, ...]
    length_min: float
    length_max: float
    velocity_max: float
    acceleration_max: float
    jerk_max: float
    guides: int | None = None
    connector: float = 0.0
    actuator_min: float | None = None
    actuator_max: float | None = None
    name: str = ""
    trunk_radius: float | None = None
    cos_psi: np.ndarray = field(init=False, repr=False, compare=False)
    sin_psi: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if self.actuation not in ACTUATIONS:
            raise InvalidInputError(f"actuation: must be one of {ACTUATIONS}, got {self.actuation!r}")
        for key in ("radius", "length_min", "length_max", "velocity_max", "acceleration_max", "jerk_max"):
            value = getattr(self, key)
            if not is_real(value) or not math.isfinite(value) or value <= 0:
                raise InvalidInputError(f"{key}: must be a finite number > 0, got {value!r}")
        if self.length_min >= self.length_max:
            raise InvalidInputError(
                f"length_min: must be < length_max, got length_min={self.length_min} >= length_max={self.length_max}"
            )
        if not is_real(self.connector) or not math.isfinite(self.connector) or self.connector < 0:
            raise InvalidInputError(f"connector: must be a finite number >= 0, got {self.connector!r}")
        if self.actuation == "tendon":
            if isinstance(self.guides, bool) or not isinstance(self.guides, int) or self.guides < 1:
                raise InvalidInputError(f"guides: tendon sections need an integer >= 1, got {self.guides!r}")
        elif self.guides is not None:
            raise InvalidInputError("guides: only tendon sections have cable guides; remove it for intrinsic sections")
        if self.actuation == "intrinsic" and (self.actuator_min is not None or self.actuator_max is not None):
            raise InvalidInputError(
                "actuator_min/actuator_max: only tendon sections have tangled actuator travel limits; "
                "intrinsic actuators are limited by length_min/length_max"
            )
        for key in ("actuator_min", "actuator_max", "trunk_radius"):
            value = getattr(self, key)
            if value is not None and (not is_real(value) or not math.isfinite(value) or value <= 0):
                raise InvalidInputError(f"{key}: must be a finite number > 0, got {value!r}")
        if self.actuator_min is not None and self.actuator_max is not None and self.actuator_min >= self.actuator_max:
            raise InvalidInputError(
                f"actuator_min: must be < actuator_max, got {self.actuator_min} >= {self.actuator_max}"
            )
        if isinstance(self.cable_angles, (list, np.ndarray)):
            object.__setattr__(self, "cable_angles", tuple(float(a) for a in np.ravel(self.cable_angles)))
        check_cable_angles(self.cable_angles)
        object.__setattr__(self, "cos_psi", readonly_array(np.cos(self.cable_angles)))
        object.__setattr__(self, "sin_psi", readonly_array(np.sin(self.cable_angles)))

    @property
    def n_cables(self) -> int:
        """Number N of actuators/cables."""
        return len(self.cable_angles)

    @property
    def is_tendon(self) -> bool:
        """True for tendon (cable) sections."""
        return self.actuation == "tendon"

    @property
    def psi(self) -> np.ndarray:
        """Cable angles as an array, shape (N,), rad."""
        return np.asarray(self.cable_angles, dtype=float)

    @property
    def outer_radius(self) -> float:
        """Radius of the trunk's outer surface (m): ``trunk_radius``, else the cable radius."""
        return self.radius if self.trunk_radius is None else self.trunk_radius

    @property
    def length_mid(self) -> float:
        """Mid-range length (m): the straight rest pose used as the cold start."""
        return 0.5 * (self.length_min + self.length_max)


@dataclass(frozen=True)
class RobotModel:
    """A multi-section continuum robot, base to tip.

    Parameters
    ----------
    name : str
        Robot name; also the default zenoh key prefix ``continuum/<name>``.
    sections : tuple of Section
        Sections from the base (proximal) to the tip (distal).
    description : str
        Free text.
    source : str
        File the model was loaded from, or ``""``.
    environment : planner.Environment or None
        The robot's surroundings (a model file's ``[environment]``); ``None``: the default, the base plane
        as mount and no obstacles (:class:`planner.Environment`).
    """

    name: str
    sections: tuple[Section, ...]
    description: str = ""
    source: str = field(default="", compare=False)
    environment: object = field(default=None, compare=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or not all(c.isalnum() or c in "-_." for c in self.name):
            raise InvalidInputError(
                f"name: must be a non-empty string of letters, digits, '-', '_' or '.', got {self.name!r}"
            )
        if isinstance(self.sections, list):
            object.__setattr__(self, "sections", tuple(self.sections))
        if not self.sections:
            raise InvalidInputError("sections: a model needs at least one section")
        if not all(isinstance(s, Section) for s in self.sections):
            raise InvalidInputError("sections: every entry must be a Section")
        actuations = {s.actuation for s in self.sections}
        if len(actuations) > 1:
            raise InvalidInputError(
                f"sections: all sections must have one actuation (intrinsic or tendon), got {sorted(actuations)}"
            )
        if self.environment is not None:
            from planner.environment import Environment  # the environment package builds on the model

            if not isinstance(self.environment, Environment):
                raise InvalidInputError(
                    f"environment: expected a planner.Environment or None, got {type(self.environment).__name__}"
                )
        counts = {s.n_cables for s in self.sections}
        if len(counts) > 1:
            raise InvalidInputError(
                f"sections: every section must have the same number of cables, got {sorted(counts)}"
            )

    @property
    def n_sections(self) -> int:
        """Number of sections."""
        return len(self.sections)

    @property
    def n_cables(self) -> int:
        """Cables (actuators) per section, N."""
        return self.sections[0].n_cables

    @property
    def is_tendon(self) -> bool:
        """True when the sections are cable driven (tangling applies)."""
        return self.sections[0].is_tendon

    @property
    def length_min(self) -> np.ndarray:
        """Per-section lower length limits, shape (n_sections,), m."""
        return np.array([s.length_min for s in self.sections])

    @property
    def length_max(self) -> np.ndarray:
        """Per-section upper length limits, shape (n_sections,), m."""
        return np.array([s.length_max for s in self.sections])

    def straight_lengths(self) -> np.ndarray:
        """Section lengths of the straight mid-length pose, shape (n_sections, N), m."""
        return np.repeat(np.array([[s.length_mid] for s in self.sections]), self.n_cables, axis=1)

    def straight_config(self) -> np.ndarray:
        """Straight mid-length pose, shape (n_sections, 3) of (s, kappa, phi)."""
        return np.array([[s.length_mid, 0.0, 0.0] for s in self.sections])


def check_cable_angles(angles, degrees_hint: str = "give them in rad (math.radians)") -> None:
    """Refuse cable angles (rad) that are fewer than 3, not finite, or not equally spaced.

    Angles that are not equally spaced and include one of more than a full turn
    (:data:`planner.errors.ANGLE_MAX`) are almost always degrees: the message says
    so, ending with ``degrees_hint`` (what to do instead; a model file offers
    ``cable_angles_deg``).

    Raises
    ------
    InvalidInputError
    """
    if not isinstance(angles, tuple) or len(angles) < 3:
        raise InvalidInputError(f"cable_angles: need at least 3 angles, got {angles!r}")
    if not all(is_real(a) and math.isfinite(a) for a in angles):
        raise InvalidInputError("cable_angles: every angle must be a finite number")
    n = len(angles)
    wrapped = np.sort(np.mod(np.asarray(angles, dtype=float), 2 * np.pi))
    gaps = np.diff(np.concatenate([wrapped, wrapped[:1] + 2 * np.pi]))
    if np.allclose(gaps, 2 * np.pi / n, atol=1e-6):
        return
    if max(abs(a) for a in angles) > ANGLE_MAX:
        raise InvalidInputError(
            f"cable_angles: these look like degrees: {degrees_hint} (got {[float(f'{a:g}') for a in angles]} rad: "
            f"more than a full turn, and not equally spaced in rad)"
        )
    raise InvalidInputError(
        f"cable_angles: the {n} cables must be equally spaced ({360 / n:g} deg apart), "
        f"got gaps of {np.round(np.degrees(gaps), 3).tolist()} deg"
    )
