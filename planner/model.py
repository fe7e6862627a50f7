"""Robot description: sections, models, and the TOML model-file loader.

Model files are TOML in SI units (m, rad, m/s, m/s^2, m/s^3). See the README,
section "Model file format", for every key.
"""

from __future__ import annotations

import math
import os
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError

SECTION_KINDS = ("intrinsic", "tendon")

_REQUIRED_SECTION_KEYS = (
    "kind",
    "radius",
    "length_min",
    "length_max",
    "velocity_max",
    "acceleration_max",
    "jerk_max",
)
_OPTIONAL_SECTION_KEYS = (
    "guides",
    "cable_angles",
    "cable_angles_deg",
    "connector",
    "actuator_min",
    "actuator_max",
    "name",
)
_TOP_KEYS = ("name", "description", "defaults", "sections")


@dataclass(frozen=True)
class Section:
    """One constant-curvature section and its actuators (or cables).

    Parameters
    ----------
    kind : {"intrinsic", "tendon"}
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
    """

    kind: str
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

    def __post_init__(self):
        if self.kind not in SECTION_KINDS:
            raise InvalidInputError(f"kind: must be one of {SECTION_KINDS}, got {self.kind!r}")
        for key in ("radius", "length_min", "length_max", "velocity_max", "acceleration_max", "jerk_max"):
            value = getattr(self, key)
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise InvalidInputError(f"{key}: must be a finite number > 0, got {value!r}")
        if self.length_min >= self.length_max:
            raise InvalidInputError(
                f"length_min: must be < length_max, got length_min={self.length_min} >= length_max={self.length_max}"
            )
        if not _is_number(self.connector) or not math.isfinite(self.connector) or self.connector < 0:
            raise InvalidInputError(f"connector: must be a finite number >= 0, got {self.connector!r}")
        if self.kind == "tendon":
            if isinstance(self.guides, bool) or not isinstance(self.guides, int) or self.guides < 1:
                raise InvalidInputError(f"guides: tendon sections need an integer >= 1, got {self.guides!r}")
        elif self.guides is not None:
            raise InvalidInputError("guides: only tendon sections have cable guides; remove it for intrinsic sections")
        if self.kind == "intrinsic" and (self.actuator_min is not None or self.actuator_max is not None):
            raise InvalidInputError(
                "actuator_min/actuator_max: only tendon sections have tangled actuator travel limits; "
                "intrinsic actuators are limited by length_min/length_max"
            )
        for key in ("actuator_min", "actuator_max"):
            value = getattr(self, key)
            if value is not None and (not _is_number(value) or not math.isfinite(value) or value <= 0):
                raise InvalidInputError(f"{key}: must be a finite number > 0, got {value!r}")
        if self.actuator_min is not None and self.actuator_max is not None and self.actuator_min >= self.actuator_max:
            raise InvalidInputError(
                f"actuator_min: must be < actuator_max, got {self.actuator_min} >= {self.actuator_max}"
            )
        if isinstance(self.cable_angles, (list, np.ndarray)):
            object.__setattr__(self, "cable_angles", tuple(float(a) for a in np.ravel(self.cable_angles)))
        _check_cable_angles(self.cable_angles)

    @property
    def n_cables(self) -> int:
        """Number N of actuators/cables."""
        return len(self.cable_angles)

    @property
    def is_tendon(self) -> bool:
        """True for tendon (cable) sections."""
        return self.kind == "tendon"

    @property
    def psi(self) -> np.ndarray:
        """Cable angles as an array, shape (N,), rad."""
        return np.asarray(self.cable_angles, dtype=float)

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
    """

    name: str
    sections: tuple[Section, ...]
    description: str = ""
    source: str = field(default="", compare=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or not _is_key_safe(self.name):
            raise InvalidInputError(
                f"name: must be a non-empty string of letters, digits, '-', '_' or '.', got {self.name!r}"
            )
        if not self.sections:
            raise InvalidInputError("sections: a model needs at least one section")
        if not all(isinstance(s, Section) for s in self.sections):
            raise InvalidInputError("sections: every entry must be a Section")
        kinds = {s.kind for s in self.sections}
        if len(kinds) > 1:
            raise InvalidInputError(
                f"sections: all sections must be of one kind (intrinsic or tendon), got {sorted(kinds)}"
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


def load_model(path) -> RobotModel:
    """Load and validate a robot description file.

    Parameters
    ----------
    path : str or Path
        TOML model file, or the bare name of a model shipped in ``models/``
        (for example ``"air-octor"``).

    Returns
    -------
    model : RobotModel

    Raises
    ------
    InvalidInputError
        If the file is missing, is not valid TOML, or any field is missing,
        of the wrong type, out of range or unknown. The message names the file
        and the field.
    """
    path = resolve_model_path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"{path}: not valid TOML: the file is not UTF-8 text ({exc.reason})") from exc
    except OSError as exc:
        raise InvalidInputError(f"{path}: cannot read the model file: {exc.strerror or exc}") from exc
    try:
        return model_from_dict(data, source=str(path))
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None


def models_dir() -> Path:
    """Directory of the model files shipped with the product.

    ``$CONTINUUM_MODELS`` if set, else ``models/`` of the source tree, else the
    copy installed under ``<prefix>/share/continuum/models``.
    """
    env = os.environ.get("CONTINUUM_MODELS")
    if env:
        return Path(env)
    tree = Path(__file__).resolve().parent.parent / "models"
    if tree.is_dir():
        return tree
    return Path(sys.prefix) / "share" / "continuum" / "models"


def available_models() -> list[str]:
    """Names of the shipped model files (without ``.toml``)."""
    return sorted(p.stem for p in models_dir().glob("*.toml"))


def resolve_model_path(path) -> Path:
    """Map a model name or path to an existing file, or raise InvalidInputError."""
    candidate = Path(path)
    if candidate.is_file():
        return candidate
    shipped = models_dir() / f"{path}.toml"
    if shipped.is_file():
        return shipped
    raise InvalidInputError(
        f"{path}: no such model file; give a path or one of the shipped models: {', '.join(available_models())}"
    )


def model_from_dict(data: dict, source: str = "") -> RobotModel:
    """Build a RobotModel from parsed TOML data (see :func:`load_model`)."""
    if not isinstance(data, dict):
        raise InvalidInputError("model: expected a table")
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise InvalidInputError(f"{unknown[0]}: unknown key; allowed top-level keys: {', '.join(_TOP_KEYS)}")
    for key in ("name", "sections"):
        if key not in data:
            raise InvalidInputError(f"{key}: missing required key")
    name = data["name"]
    if not isinstance(name, str):
        raise InvalidInputError(f"name: must be a string, got {type(name).__name__}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InvalidInputError(f"description: must be a string, got {type(description).__name__}")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise InvalidInputError("defaults: must be a table")
    sections = data["sections"]
    if not isinstance(sections, list) or not sections:
        raise InvalidInputError("sections: must be a non-empty array of tables ([[sections]])")
    built = []
    for index, raw in enumerate(sections):
        if not isinstance(raw, dict):
            raise InvalidInputError(f"sections[{index}]: must be a table")
        merged = {**defaults, **raw}
        try:
            built.append(_section_from_dict(merged, index))
        except InvalidInputError as exc:
            raise InvalidInputError(f"sections[{index}].{exc}") from None
    return RobotModel(name=name, sections=tuple(built), description=description, source=source)


def _section_from_dict(raw: dict, index: int) -> Section:
    allowed = set(_REQUIRED_SECTION_KEYS) | set(_OPTIONAL_SECTION_KEYS)
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise InvalidInputError(f"{unknown[0]}: unknown key; allowed: {', '.join(sorted(allowed))}")
    for key in _REQUIRED_SECTION_KEYS:
        if key not in raw:
            raise InvalidInputError(f"{key}: missing required key")
    if ("cable_angles" in raw) == ("cable_angles_deg" in raw):
        raise InvalidInputError("cable_angles: give exactly one of cable_angles (rad) or cable_angles_deg (degrees)")
    key = "cable_angles" if "cable_angles" in raw else "cable_angles_deg"
    angles = raw[key]
    if not isinstance(angles, list) or not all(_is_number(a) for a in angles):
        raise InvalidInputError(f"{key}: must be an array of numbers")
    if key == "cable_angles_deg":
        angles = [math.radians(a) for a in angles]
    kwargs = {}
    for k in (*_REQUIRED_SECTION_KEYS[1:], "connector", "actuator_min", "actuator_max"):
        if k in raw:
            if not _is_number(raw[k]):
                raise InvalidInputError(f"{k}: must be a number, got {type(raw[k]).__name__}")
            kwargs[k] = float(raw[k])
    kind = raw["kind"]
    if not isinstance(kind, str):
        raise InvalidInputError(f"kind: must be a string, got {type(kind).__name__}")
    guides = raw.get("guides")
    if guides is not None and (isinstance(guides, bool) or not isinstance(guides, int)):
        raise InvalidInputError(f"guides: must be an integer, got {guides!r}")
    label = raw.get("name", f"section {index + 1}")
    if not isinstance(label, str):
        raise InvalidInputError("name: must be a string")
    return Section(kind=kind, cable_angles=tuple(float(a) for a in angles), guides=guides, name=label, **kwargs)


def _check_cable_angles(angles) -> None:
    if not isinstance(angles, tuple) or len(angles) < 3:
        raise InvalidInputError(f"cable_angles: need at least 3 angles, got {angles!r}")
    if not all(_is_number(a) and math.isfinite(a) for a in angles):
        raise InvalidInputError("cable_angles: every angle must be a finite number")
    n = len(angles)
    wrapped = np.sort(np.mod(np.asarray(angles, dtype=float), 2 * np.pi))
    gaps = np.diff(np.concatenate([wrapped, wrapped[:1] + 2 * np.pi]))
    if not np.allclose(gaps, 2 * np.pi / n, atol=1e-6):
        raise InvalidInputError(
            f"cable_angles: the {n} cables must be equally spaced ({360 / n:g} deg apart), "
            f"got gaps of {np.round(np.degrees(gaps), 3).tolist()} deg"
        )


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_key_safe(name: str) -> bool:
    return all(c.isalnum() or c in "-_." for c in name)
