"""Goals files (ordered tip goals) and offline planning of a goal sequence.

A goals file is TOML in SI units::

    description = "pick up and inspect"   # optional
    model = "air-octor"                    # optional: the model the goals are meant for

    [[goals]]
    position = [0.05, -0.02, 0.80]         # tip position in the base frame (m), required
    direction = [0.0, 0.0, 1.0]            # wanted tip tangent, optional (normalised)
    dwell = 0.5                            # hold still at the goal (s), optional, default 0
    kind = "reach"                         # optional; "reach" is the only kind so far
    name = "approach"                      # optional label

Every goal becomes a reach plan (:mod:`planner.reach`) from the previous
solution (the first from the start shape), and the whole sequence one
rest-to-rest (or pass-through) trajectory (:func:`planner.trajectory.plan_trajectory`).
"""

from __future__ import annotations

import logging
import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InvalidInputError
from planner.kinematics import check_config, section_lengths_from_configs
from planner.model import RobotModel
from planner.trajectory import MotionLimits, Trajectory, plan_trajectory

log = logging.getLogger(__name__)

GOAL_KINDS = ("reach",)
"""Goal kinds that can be planned. ``"grasp"`` is reserved for later."""

_RESERVED_KINDS = ("grasp",)
_GOAL_KEYS = ("position", "direction", "dwell", "kind", "name")
_TOP_KEYS = ("goals", "description", "model")


@dataclass(frozen=True)
class Goal:
    """One entry of a goals file.

    Parameters
    ----------
    position : tuple of 3 float
        Tip position in the base frame (m).
    direction : tuple of 3 float or None
        Wanted unit tip tangent, or ``None`` for position only.
    dwell : float
        Time to hold still at the goal (s), >= 0.
    kind : str
        ``"reach"``.
    name : str
        Label (default ``"goal <i>"``, 1-based).
    """

    position: tuple[float, float, float]
    direction: tuple[float, float, float] | None = None
    dwell: float = 0.0
    kind: str = "reach"
    name: str = ""


@dataclass(frozen=True)
class GoalsFile:
    """A parsed goals file.

    Attributes
    ----------
    goals : tuple of Goal
        In order.
    description : str
    model : str or None
        Model name the goals are meant for, if the file says.
    source : str
        File name.
    """

    goals: tuple[Goal, ...]
    description: str = ""
    model: str | None = None
    source: str = ""


def load_goals(path) -> GoalsFile:
    """Read and validate a goals file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    GoalsFile

    Raises
    ------
    InvalidInputError
        Missing file, invalid TOML, or a missing, unknown or invalid field; the
        message names the file and the field (e.g. ``goals[2].position``).
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"{path}: no such goals file")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"{path}: not valid TOML: {exc}") from exc
    try:
        return goals_from_dict(data, source=str(path))
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None


def goals_from_dict(data: dict, source: str = "") -> GoalsFile:
    """Build a :class:`GoalsFile` from parsed TOML data (see :func:`load_goals`)."""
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
    if "goals" not in data:
        raise InvalidInputError("goals: missing; give at least one [[goals]] table")
    raw = data["goals"]
    if not isinstance(raw, list) or not raw:
        raise InvalidInputError("goals: must be a non-empty array of tables ([[goals]])")
    goals = []
    for i, entry in enumerate(raw):
        try:
            goals.append(_goal(entry, i))
        except InvalidInputError as exc:
            raise InvalidInputError(f"goals[{i}].{exc}") from None
    return GoalsFile(goals=tuple(goals), description=description, model=model, source=source)


def _goal(entry, index: int) -> Goal:
    if not isinstance(entry, dict):
        raise InvalidInputError("table: each goal must be a table")
    unknown = sorted(set(entry) - set(_GOAL_KEYS))
    if unknown:
        raise InvalidInputError(f"{unknown[0]}: unknown key; allowed: {', '.join(_GOAL_KEYS)}")
    if "position" not in entry:
        raise InvalidInputError("position: missing required key (tip position [x, y, z] in m)")
    position = _vector(entry["position"], "position")
    direction = None
    if "direction" in entry:
        vec = np.array(_vector(entry["direction"], "direction"))
        norm = float(np.linalg.norm(vec))
        if not norm > 1e-12:
            raise InvalidInputError(f"direction: must be a non-zero vector, got {vec.tolist()}")
        direction = tuple(float(v) for v in vec / norm)
    dwell = entry.get("dwell", 0.0)
    if not _is_number(dwell) or not math.isfinite(dwell) or dwell < 0:
        raise InvalidInputError(f"dwell: must be a finite number of seconds >= 0, got {dwell!r}")
    kind = entry.get("kind", "reach")
    if not isinstance(kind, str):
        raise InvalidInputError(f"kind: must be a string, got {type(kind).__name__}")
    if kind in _RESERVED_KINDS:
        raise InvalidInputError(f"kind: {kind!r} is reserved and not supported yet; use one of {GOAL_KINDS}")
    if kind not in GOAL_KINDS:
        raise InvalidInputError(f"kind: must be one of {GOAL_KINDS}, got {kind!r}")
    name = entry.get("name", f"goal {index + 1}")
    if not isinstance(name, str):
        raise InvalidInputError(f"name: must be a string, got {type(name).__name__}")
    return Goal(position=position, direction=direction, dwell=float(dwell), kind=kind, name=name)


def _vector(value, key: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3 or not all(_is_number(v) for v in value):
        raise InvalidInputError(f"{key}: must be an array of 3 numbers, got {value!r}")
    if not all(math.isfinite(v) for v in value):
        raise InvalidInputError(f"{key}: every component must be finite, got {value!r}")
    return tuple(float(v) for v in value)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# ---------------------------------------------------------------------------
# Planning a goal sequence
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GoalPlan:
    """Outcome of :func:`plan_goals`.

    Attributes
    ----------
    status : str
        ``"solved"``: every goal reached and the trajectory planned;
        otherwise the reach status of the first goal that was not solved
        (``"unreachable"`` or ``"failed"``).
    trajectory : Trajectory or None
        Through every solved goal; when a goal was not solved, through the
        goals before it if ``allow_partial`` was given (and there are any),
        else ``None``.
    reaches : tuple of ReachResult
        One per goal attempted, in order (planning stops at the first goal
        that is not solved).
    reached : int
        Number of goals covered by ``trajectory`` (0 when it is ``None``).
    message : str
        Human-readable summary naming any goal that was not reached.
    """

    status: str
    trajectory: Trajectory | None
    reaches: tuple
    reached: int
    message: str


def plan_goals(
    model: RobotModel,
    goals: Sequence[Goal] | GoalsFile,
    *,
    start=None,
    rate_hz: float = 500.0,
    limits: MotionLimits | None = None,
    pass_through: bool = False,
    allow_partial: bool = False,
    on_goal: Callable[[int, object], None] | None = None,
) -> GoalPlan:
    """Reach plan every goal in turn, then one trajectory through all of them.

    Parameters
    ----------
    model : RobotModel
    goals : sequence of Goal, or GoalsFile
    start : array_like, shape (n_sections, 3), optional
        Start configuration (s, kappa, phi); default the straight mid-length pose.
    rate_hz, limits, pass_through
        See :func:`planner.trajectory.plan_trajectory`.
    allow_partial : bool
        When a goal is not solved, still return a trajectory through the goals
        before it.
    on_goal : callable, optional
        Called as ``on_goal(index, reach_result)`` after every reach solve
        (progress reporting).

    Returns
    -------
    GoalPlan

    Raises
    ------
    InvalidInputError
        Bad input.
    planner.trajectory.TrajectoryError
        The trajectory itself could not be generated (see its ``status``).
    """
    from planner.reach import ReachPlanner, TipGoal  # CasADi is only loaded when goals are planned

    if isinstance(goals, GoalsFile):
        if goals.model is not None and goals.model != model.name:
            raise InvalidInputError(
                f"{goals.source or 'goals'}: model: the goals are for model {goals.model!r}, not {model.name!r}"
            )
        goals = goals.goals
    goals = tuple(goals)
    if not goals:
        raise InvalidInputError("goals: need at least one goal")
    if not all(isinstance(g, Goal) for g in goals):
        raise InvalidInputError("goals: every entry must be a Goal")
    start_config = model.straight_config() if start is None else check_config(start, model.n_sections, "start")
    start_lengths = section_lengths_from_configs(model, start_config)

    # Compiling the NLP to C (1-2.5 s) pays off only over many solves.
    reacher = ReachPlanner(model, jit=None if len(goals) >= 200 else False)
    previous = start_config
    reaches = []
    solved_lengths = []
    failure = None
    for i, goal in enumerate(goals):
        result = reacher.solve(TipGoal(goal.position, direction=goal.direction), start=previous)
        reaches.append(result)
        if on_goal is not None:
            on_goal(i, result)
        if result.status != "solved":
            failure = (i, goal, result)
            break
        log.info("%s solved: tip error %.3g m", goal.name, result.position_error)
        solved_lengths.append(np.asarray(result.section_lengths))
        previous = np.asarray(result.config)

    reached = len(solved_lengths)
    if failure is not None:
        i, goal, result = failure
        status = str(result.status)
        message = (
            f"{goal.name} (goals[{i}], position {list(goal.position)} m) is {status}: {result.message}; "
            f"{reached} of {len(goals)} goals reached"
        )
        if not allow_partial or reached == 0:
            return GoalPlan(status=status, trajectory=None, reaches=tuple(reaches), reached=0, message=message)
    else:
        status = "solved"
        message = f"all {len(goals)} goals reached"
    waypoints = np.stack([start_lengths, *solved_lengths])
    dwell = np.array([0.0] + [g.dwell for g in goals[:reached]])
    traj = plan_trajectory(
        model,
        waypoints,
        kind="lengths",
        rate_hz=rate_hz,
        limits=limits,
        pass_through=pass_through,
        dwell=dwell,
    )
    return GoalPlan(status=status, trajectory=traj, reaches=tuple(reaches), reached=reached, message=message)
