"""Goals and goals files (ordered tip goals in TOML).

A goals file is TOML in SI units::

    description = "pick up and inspect"   # optional
    model = "air-octor"                    # optional: the model the goals are meant for: a shipped
                                           # model's name, or a model file's path (relative to the
                                           # goals file's directory, or absolute)

    [[goals]]
    position = [0.05, -0.02, 0.80]         # tip position in the base frame (m), required
    direction = [0.0, 0.0, 1.0]            # wanted tip tangent, optional (normalised)
    dwell = 0.5                            # hold still at the goal (s), optional, default 0
    kind = "reach"                         # optional; "reach" is the only kind so far
    name = "approach"                      # optional label

Plan them with :class:`planner.MotionPlanner` (``continuum trajectory`` does).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from planner.errors import InvalidInputError, check_number, is_real
from planner.modelfile import available_models, load_model, read_toml
from planner.reach import TipGoal

#: Goal kinds a goals file can hold. Whole-arm grasps are planned on their own (``continuum grasp``,
#: :class:`planner.GraspPlanner`, the ``"grasp"`` request kind), not as a waypoint of a trajectory.
GOAL_KINDS = ("reach",)
NOT_IN_GOALS_FILES = ("grasp",)

_GOAL_KEYS = ("position", "direction", "dwell", "kind", "name")
_TOP_KEYS = ("goals", "description", "model")


@dataclass(frozen=True)
class Goal:
    """One goal of a motion: what to reach, how long to hold it, and a label.

    Parameters
    ----------
    target : TipGoal
        Where the tip should go.
    dwell : float
        Time to hold still at the goal (s), >= 0.
    name : str
        Label; ``""`` means ``"goal <i>"`` (1-based) in messages.
    """

    target: TipGoal
    dwell: float = 0.0
    name: str = ""

    def __post_init__(self):
        if not isinstance(self.target, TipGoal):
            raise InvalidInputError(f"target: expected a planner.TipGoal, got {type(self.target).__name__}")
        object.__setattr__(self, "dwell", check_number(self.dwell, "dwell", low=0.0, strict=False, unit="s"))
        if not isinstance(self.name, str):
            raise InvalidInputError(f"name: must be a string, got {type(self.name).__name__}")

    @property
    def kind(self) -> str:
        """The goal kind: ``"reach"``."""
        return "reach"

    def label(self, index: int) -> str:
        """The name, or ``"goal <index + 1>"``."""
        return self.name or f"goal {index + 1}"


@dataclass(frozen=True)
class GoalsFile:
    """A parsed goals file.

    Attributes
    ----------
    goals : tuple of Goal
        In order.
    description : str
    model : str or None
        The ``model`` the file names, as written: a shipped model's name or a model file's path;
        None when the file names none.
    source : str
        File name.
    model_file : Path or None
        The model file ``model`` names, found relative to the goals file's directory (or absolute);
        None for a shipped model's name or no model.
    """

    goals: tuple[Goal, ...]
    description: str = ""
    model: str | None = None
    source: str = ""
    model_file: Path | None = None

    @property
    def model_ref(self) -> str | None:
        """The model the file names, as :func:`planner.load_model` takes it: the shipped model's name or
        the model file's path (None: the file names no model)."""
        return str(self.model_file) if self.model_file is not None else self.model

    def goals_for(self, robot) -> tuple[Goal, ...]:
        """The goals, after checking that the file is meant for ``robot`` (a Robot or RobotModel).

        A file naming a shipped model is meant for the robot of that name; one naming a model file is
        meant for the robot loaded from that file, or for one of the name the file gives.
        """
        if self.model is None:
            return self.goals
        model = getattr(robot, "model", robot)
        where = self.source or "goals"
        if self.model_file is None:
            if self.model != model.name:
                raise InvalidInputError(f"{where}: model: the goals are for model {self.model!r}, not {model.name!r}")
            return self.goals
        if model.source and Path(model.source).resolve() == self.model_file.resolve():
            return self.goals
        wanted = load_model(self.model_file, allow_implausible=True).name
        if wanted != model.name:
            raise InvalidInputError(
                f"{where}: model: the goals are for model {wanted!r} (the model file {self.model_file}), "
                f"not {model.name!r}"
            )
        return self.goals


def load_goals(path) -> GoalsFile:
    """Read and validate a goals file.

    A ``model`` that is not a shipped model's name is a model file's path, relative to the goals
    file's directory (or absolute).

    Raises
    ------
    InvalidInputError
        Missing file, invalid TOML, a missing, unknown or invalid field, or a ``model`` that is neither a
        shipped model nor an existing file; the message names the file and the field (e.g.
        ``goals[2].position``).
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such goals file")
    data = read_toml(path, "goals file")
    try:
        return goals_from_dict(data, source=str(path), base_dir=path.parent)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None


def goals_from_dict(data: dict, source: str = "", base_dir=None) -> GoalsFile:
    """Build a :class:`GoalsFile` from parsed TOML data (see :func:`load_goals`).

    ``base_dir`` is where a relative model file path is found (None: the working directory).
    """
    if not isinstance(data, dict):
        raise InvalidInputError("goals file: expected a table")
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise InvalidInputError(f"{unknown[0]}: unknown key; allowed top-level keys: {', '.join(_TOP_KEYS)}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InvalidInputError(f"description: must be a string, got {type(description).__name__}")
    model = data.get("model")
    if model is not None and not isinstance(model, str):
        raise InvalidInputError(f"model: must be a string, got {type(model).__name__}")
    model_file = None if model is None else _model_file(model, Path(base_dir) if base_dir is not None else None)
    if "goals" not in data:
        raise InvalidInputError("goals: missing; give at least one [[goals]] table")
    raw = data["goals"]
    if not isinstance(raw, list) or not raw:
        raise InvalidInputError("goals: must be a non-empty array of tables ([[goals]])")
    goals = []
    for i, entry in enumerate(raw):
        try:
            goals.append(goal_from_dict(entry))
        except InvalidInputError as exc:
            raise InvalidInputError(f"goals[{i}].{exc}") from None
    return GoalsFile(goals=tuple(goals), description=description, model=model, source=source, model_file=model_file)


def _model_file(model: str, base_dir: Path | None) -> Path | None:
    """The model file a goals file's ``model`` names (None: a shipped model's name, as in
    :func:`planner.modelfile.resolve_model_path`); InvalidInputError when it is neither."""
    shipped = available_models()
    if model in shipped and os.sep not in model and not model.endswith(".toml"):
        return None
    candidate = Path(model)
    if not candidate.is_absolute() and base_dir is not None:
        candidate = base_dir / candidate
    if candidate.is_file():
        return candidate
    hint = ""
    if candidate.name and not model.endswith(".toml") and candidate.with_name(candidate.name + ".toml").is_file():
        hint = f" (did you mean {model + '.toml'!r}?)"
    where = "the goals file's directory" if base_dir is not None else "the working directory"
    raise InvalidInputError(
        f"model: {model!r} is neither a shipped model ({', '.join(shipped)}) nor a model file "
        f"(no file {candidate}){hint}; name a shipped model, or a model file by its path "
        f"(relative to {where}, or absolute)"
    )


def goal_from_dict(entry) -> Goal:
    """One ``[[goals]]`` table (see the module docstring)."""
    if not isinstance(entry, dict):
        raise InvalidInputError("table: each goal must be a table")
    unknown = sorted(set(entry) - set(_GOAL_KEYS))
    if unknown:
        raise InvalidInputError(f"{unknown[0]}: unknown key; allowed: {', '.join(_GOAL_KEYS)}")
    kind = entry.get("kind", "reach")
    if not isinstance(kind, str):
        raise InvalidInputError(f"kind: must be a string, got {type(kind).__name__}")
    if kind in NOT_IN_GOALS_FILES:
        raise InvalidInputError(
            f"kind: {kind!r} goals are not waypoints: plan a grasp with `continuum grasp` (or planner.GraspPlanner, "
            f"or a 'grasp' request to the service); a goals file holds {GOAL_KINDS}"
        )
    if kind not in GOAL_KINDS:
        raise InvalidInputError(f"kind: must be one of {GOAL_KINDS}, got {kind!r}")
    if "position" not in entry:
        raise InvalidInputError("position: missing required key (tip position [x, y, z] in m)")
    position = _vector(entry["position"], "position")
    direction = _vector(entry["direction"], "direction") if "direction" in entry else None
    target = TipGoal(position, direction=direction)
    dwell = entry.get("dwell", 0.0)
    if not is_real(dwell) or not math.isfinite(dwell) or dwell < 0:
        raise InvalidInputError(f"dwell: must be a finite number of seconds >= 0, got {dwell!r}")
    name = entry.get("name", "")
    if not isinstance(name, str):
        raise InvalidInputError(f"name: must be a string, got {type(name).__name__}")
    return Goal(target=target, dwell=float(dwell), name=name)


def _vector(value, key: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3 or not all(is_real(v) for v in value):
        raise InvalidInputError(f"{key}: must be an array of 3 numbers, got {value!r}")
    if not all(math.isfinite(v) for v in value):
        raise InvalidInputError(f"{key}: every component must be finite, got {value!r}")
    return tuple(float(v) for v in value)
