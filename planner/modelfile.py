"""Model files: TOML in SI units, the shipped models, and checks for unit slips.

Every key is documented in docs/models.md and in the annotated
template ``models/TEMPLATE.toml``. Errors name the file and the field, and a
value inherited from ``[defaults]`` is named as ``[defaults].<key>``.

Values far outside what any continuum robot has in SI units (a radius of 45 m,
a 220 m section) are almost always millimetres or centimetres typed into an SI
file; :func:`load_model` refuses them unless ``allow_implausible=True`` and says
which unit the value looks like. These checks look at each value on its own and
run first, before any check that combines values (``length_min < length_max``,
the feasible set of :class:`planner.Robot`), so that a slip is reported as
itself and not as whatever it breaks further on.
"""

from __future__ import annotations

import math
import os
import sys
import tomllib
from pathlib import Path

from planner.errors import InvalidInputError, is_real
from planner.model import RobotModel, Section, check_cable_angles

_REQUIRED_SECTION_KEYS = (
    "actuation",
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
    "trunk_radius",
    "name",
)
_NUMBER_KEYS = (*_REQUIRED_SECTION_KEYS[1:], "connector", "actuator_min", "actuator_max", "trunk_radius")
_TOP_KEYS = ("name", "description", "defaults", "sections", "environment")

#: Plausible ranges of each value for a continuum robot, in SI units (m, m/s, m/s^2, m/s^3).
PLAUSIBLE = {
    "radius": (1e-3, 0.5),
    "trunk_radius": (1e-3, 0.5),
    "length_min": (5e-3, 5.0),
    "length_max": (5e-3, 5.0),
    "connector": (0.0, 2.0),
    "actuator_min": (5e-3, 20.0),
    "actuator_max": (5e-3, 20.0),
    "velocity_max": (1e-5, 5.0),
    "acceleration_max": (1e-5, 100.0),
    "jerk_max": (1e-5, 1e4),
}
#: The SI unit of each value of :data:`PLAUSIBLE` (m unless listed), and how the messages say it.
_SI_UNITS = {"velocity_max": "/s", "acceleration_max": "/s^2", "jerk_max": "/s^3"}
_QUANTITIES = {
    "": "lengths are in metres",
    "/s": "velocities are in m/s",
    "/s^2": "accelerations are in m/s^2",
    "/s^3": "jerks are in m/s^3",
}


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
    """Names of the shipped model files (without ``.toml``; the template is not a model)."""
    return sorted(p.stem for p in models_dir().glob("*.toml") if p.stem != "TEMPLATE")


def resolve_model_path(path) -> Path:
    """Map a model name or a path to an existing file, or raise InvalidInputError.

    A bare name (no directory part, no ``.toml``) is a shipped model; anything
    else is a path. A file in the working directory that happens to have a
    shipped model's name is therefore never picked up by accident.
    """
    text = str(path)
    candidate = Path(text)
    is_name = text in available_models() and os.sep not in text and not text.endswith(".toml")
    if is_name:
        return models_dir() / f"{text}.toml"
    if candidate.is_file():
        return candidate
    raise InvalidInputError(
        f"{text}: no such model file; give a path or one of the shipped models: {', '.join(available_models())}"
    )


def load_model(path, *, allow_implausible: bool = False) -> RobotModel:
    """Load and validate a robot description file.

    Parameters
    ----------
    path : str or Path
        TOML model file, or the bare name of a shipped model (``"air-octor"``).
    allow_implausible : bool
        Accept values outside the plausible SI ranges (:data:`PLAUSIBLE`);
        by default such a file is refused with a message saying which unit the
        value looks like.

    Returns
    -------
    model : RobotModel

    Raises
    ------
    InvalidInputError
        If the file is missing, is not valid TOML, or any field is missing, of
        the wrong type, out of range or unknown. The message names the file and
        the field.
    """
    path = resolve_model_path(path)
    data = read_toml(path, "model file")
    insist = "(pass --force / allow_implausible=True to load it anyway)"
    slips = unit_slips(data)  # each value on its own, before anything that combines values
    if slips and not allow_implausible:
        raise InvalidInputError(f"{path}: {first_slip(slips)} {insist}")
    try:
        model = model_from_dict(data, source=str(path))
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {slip_first(slips, exc)}") from None
    if not allow_implausible:
        slips = plausibility_warnings(model, data)
        if slips:
            raise InvalidInputError(f"{path}: {first_slip(slips)} {insist}")
    return model


def read_toml(path, what: str) -> dict:
    """The parsed TOML file ``path``; InvalidInputError naming the file when it cannot be read or parsed."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{path}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"{path}: not valid TOML: the file is not UTF-8 text ({exc.reason})") from exc
    except OSError as exc:
        raise InvalidInputError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from exc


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
            raise InvalidInputError(f"{_origin(exc, raw, defaults, index)}{exc}") from None
    environment = None
    if "environment" in data:
        from planner.environment import Environment  # the environment package builds on the model

        environment = Environment.from_dict(data["environment"], "environment")
    return RobotModel(name=name, sections=tuple(built), description=description, source=source, environment=environment)


def _origin(exc: InvalidInputError, raw: dict, defaults: dict, index: int) -> str:
    """``[defaults].`` when the key an error names was inherited from [defaults], else ``sections[i].``."""
    key = str(exc).split(":", 1)[0].split("/", 1)[0].strip()
    keys = ("cable_angles", "cable_angles_deg") if key == "cable_angles" else (key,)
    if any(k in defaults for k in keys) and not any(k in raw for k in keys):
        return "[defaults]."
    return f"sections[{index}]."


def _section_from_dict(raw: dict, index: int) -> Section:
    allowed = set(_REQUIRED_SECTION_KEYS) | set(_OPTIONAL_SECTION_KEYS)
    unknown = sorted(set(raw) - allowed)
    if unknown:
        hint = " (the section's actuation is now the key 'actuation')" if unknown[0] == "kind" else ""
        raise InvalidInputError(f"{unknown[0]}: unknown key{hint}; allowed: {', '.join(sorted(allowed))}")
    for key in _REQUIRED_SECTION_KEYS:
        if key not in raw:
            raise InvalidInputError(f"{key}: missing required key")
    if ("cable_angles" in raw) == ("cable_angles_deg" in raw):
        raise InvalidInputError("cable_angles: give exactly one of cable_angles (rad) or cable_angles_deg (degrees)")
    key = "cable_angles" if "cable_angles" in raw else "cable_angles_deg"
    angles = raw[key]
    if not isinstance(angles, list) or not all(is_real(a) for a in angles):
        raise InvalidInputError(f"{key}: must be an array of numbers")
    if key == "cable_angles_deg":
        angles = [math.radians(a) for a in angles]
    else:
        check_cable_angles(tuple(float(a) for a in angles), "use cable_angles_deg")
    kwargs = {}
    for k in _NUMBER_KEYS:
        if k in raw:
            if not is_real(raw[k]):
                raise InvalidInputError(f"{k}: must be a number, got {type(raw[k]).__name__}")
            kwargs[k] = float(raw[k])
    actuation = raw["actuation"]
    if not isinstance(actuation, str):
        raise InvalidInputError(f"actuation: must be a string, got {type(actuation).__name__}")
    guides = raw.get("guides")
    if guides is not None and (isinstance(guides, bool) or not isinstance(guides, int)):
        raise InvalidInputError(f"guides: must be an integer, got {guides!r}")
    label = raw.get("name", f"section {index + 1}")
    if not isinstance(label, str):
        raise InvalidInputError("name: must be a string")
    return Section(
        actuation=actuation, cable_angles=tuple(float(a) for a in angles), guides=guides, name=label, **kwargs
    )


def unit_slips(data) -> list[str]:
    """The values of a parsed model file outside their plausible SI range, each with the unit it looks like.

    Each value is judged on its own (:data:`PLAUSIBLE`), straight from the file: this runs before the
    model is built, so that no check combining values (``length_min < length_max``, actuator travel
    against the tangled lengths) reports a slip as something else. Values that are not numbers are left
    to :func:`model_from_dict`.

    Parameters
    ----------
    data : dict
        The parsed TOML file.

    Returns
    -------
    slips : list of str
        One message per value (a value of ``[defaults]`` once, as ``[defaults].<key>``), in file order
        of the sections; empty when every value is plausible.
    """
    if not isinstance(data, dict):
        return []
    defaults = data.get("defaults", {})
    defaults = defaults if isinstance(defaults, dict) else {}
    sections = data.get("sections", [])
    sections = sections if isinstance(sections, list) else []
    out, seen = [], set()
    for index, raw in enumerate(sections):
        if not isinstance(raw, dict):
            continue
        merged = {**defaults, **raw}
        for key in PLAUSIBLE:
            value = merged.get(key)
            if not is_real(value) or not math.isfinite(value) or value <= 0:
                continue  # not a number, or not positive: model_from_dict says what is allowed
            where = f"[defaults].{key}" if key in defaults and key not in raw else f"sections[{index}].{key}"
            slip = _unit_slip(where, key, float(value))
            if slip and where not in seen:
                seen.add(where)
                out.append(slip)
    return out


def slip_first(slips: list[str], exc: Exception) -> str:
    """The message of ``exc`` (a check that combines values), led by the first unit slip when there is one."""
    if not slips:
        return str(exc)
    return f"{first_slip(slips)}; fix that first (it probably causes this: {exc})"


def first_slip(slips: list[str]) -> str:
    """The first of ``slips`` (non-empty), naming the other values out of range too."""
    others = [slip.split(" is outside ", 1)[0] for slip in slips[1:] if " is outside " in slip]
    return slips[0] + (f" (also out of range: {', '.join(others)})" if others else "")


def plausibility_warnings(model: RobotModel, data: dict | None = None) -> list[str]:
    """Values outside the plausible SI range of a continuum robot, each with the unit it looks like.

    Parameters
    ----------
    model : RobotModel
    data : dict, optional
        The parsed file, to name values as the file has them: ``sections[1].length_max``, or
        ``[defaults].length_max`` for a value inherited from ``[defaults]``. Without it a value is named
        by its section: ``section 2 (distal) length_max``.

    Returns
    -------
    warnings : list of str
        Empty for a plausible model. Ranges: :data:`PLAUSIBLE`; then a cable radius not below
        ``length_max``.
    """
    defaults = (data or {}).get("defaults", {}) if isinstance(data, dict) else {}
    raws = (data or {}).get("sections", []) if isinstance(data, dict) else []
    out = []
    seen_defaults = set()
    for index, section in enumerate(model.sections):
        raw = raws[index] if index < len(raws) and isinstance(raws[index], dict) else {}
        if data is None:
            label = f"section {index + 1} ({section.name})" if section.name else f"section {index + 1}"
        else:
            label = f"sections[{index}]"
        for key in PLAUSIBLE:
            value = getattr(section, key)
            if value is None:
                continue
            if data is None:
                where = f"{label} {key}"
            elif key in defaults and key not in raw:
                where = f"[defaults].{key}"
            else:
                where = f"{label}.{key}"
            slip = _unit_slip(where, key, value)
            if not slip or where in seen_defaults:
                continue
            seen_defaults.add(where)
            out.append(slip)
        if section.radius >= section.length_max:
            out.append(
                f"{label}: radius {section.radius:g} m >= length_max {section.length_max:g} m; "
                "a section is normally much longer than its cable radius"
            )
    return out


def _unit_slip(where: str, key: str, value: float) -> str:
    """The message for ``where = value`` outside its plausible range (:data:`PLAUSIBLE`), or ``""``.

    ``sections[1].length_max = 250 is outside the plausible range 0.005..5 m of a continuum robot: looks
    like mm (0.25 m) or cm (2.5 m); lengths are in metres``.
    """
    low, high = PLAUSIBLE[key]
    if low <= value <= high:
        return ""
    suffix = _SI_UNITS.get(key, "")
    fits = [
        f"{name}{suffix} ({value / factor:g} m{suffix})"
        for factor, name in ((1e3, "mm"), (1e2, "cm"))
        if low <= value / factor <= high
    ]
    hint = f": looks like {' or '.join(fits)}" if fits else ""
    return (
        f"{where} = {value:g} is outside the plausible range {low:g}..{high:g} m{suffix} of a continuum robot"
        f"{hint}; {_QUANTITIES[suffix]}"
    )
