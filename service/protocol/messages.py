"""Wire format of the planner service: JSON messages, parsed and checked.

This module only translates bytes <-> plain Python values. Every parser raises
:class:`planner.InvalidInputError` with a message saying what was wrong and what
is allowed; the server turns that into a ``"rejected"`` reply (for requests) or a
counted, logged drop (for state messages). See docs/protocol.md for every key
and field.
"""

from __future__ import annotations

import enum
import json
import math
from dataclasses import dataclass

import numpy as np

from planner import Environment, GraspGoal, InvalidInputError, Robot, TipGoal
from planner.teleop import TeleopCommand

#: Largest payload accepted on any key (bytes).
MAX_PAYLOAD = 64 * 1024
#: Longest request id accepted (characters).
MAX_ID_LENGTH = 128
#: Request kinds the service knows: ``"reach"`` plans (and executes) a tip goal, ``"grasp"`` a whole-arm
#: wrap around a cylinder, ``"stop"`` brakes the running motion to rest.
KNOWN_KINDS = ("reach", "grasp", "stop")


class ReplyStatus(enum.StrEnum):
    """``status`` of a plan reply: the planner's outcome, or why the request was not planned.

    For a grasp: ``solved`` (grasped), ``partial`` (wraps less than a grasp) or ``unreachable``
    (infeasible: the reply's message says why). ``timeout``: the planning budget ran out before an
    answer was found; the work was abandoned (the best shape seen is returned, nothing is executed).
    ``stopped``: the answer to a stop, or an execute request whose plan a stop (or the loss of the
    controller) overtook before it could execute.
    """

    SOLVED = "solved"
    UNREACHABLE = "unreachable"
    PARTIAL = "partial"
    FAILED = "failed"
    REJECTED = "rejected"
    UNAVAILABLE = "unavailable"
    STOPPED = "stopped"
    TIMEOUT = "timeout"


#: Longest deadline a request may ask for (s).
MAX_TIMEOUT = 600.0

_PLAN_KEYS = {"id", "kind", "goal", "object", "execute", "timeout", "environment"}
_GOAL_KEYS = {"position", "direction"}
_OBJECT_KEYS = {"center", "axis", "radius", "height", "clearance", "max_wrap", "min_wrap"}
_STATE_KEYS = {"controller", "t", "cable_lengths"}
_TELEOP_KEYS = {"mode", "section", "x", "y", "z", "s", "scale"}


@dataclass(frozen=True)
class PlanRequest:
    """A parsed ``<prefix>/plan`` request.

    Attributes
    ----------
    id : str
        Caller's request id, echoed in the reply and used as the trajectory id.
    kind : str
        ``"reach"``, ``"grasp"`` or ``"stop"``.
    goal : TipGoal or None
        Tip position (m, base frame) and optional tangent (reach only).
    grasp : GraspGoal or None
        The cylinder to wrap (grasp only).
    environment : Environment or None
        What to keep clear of for this request only, instead of the map in force (None).
    execute : bool
        Stream the trajectory to the controller when the plan succeeds (a stop always executes).
    timeout : float or None
        How long (s) the caller waits for the reply; a request still queued after that is
        dropped unsolved. None: the service's default (zenoh's query timeout).
    """

    id: str
    kind: str
    goal: TipGoal | None
    execute: bool
    timeout: float | None = None
    grasp: GraspGoal | None = None
    environment: Environment | None = None


@dataclass(frozen=True)
class StateMessage:
    """A parsed ``<prefix>/state`` message: measured tangled cable lengths.

    Attributes
    ----------
    controller : str
        The id of the controller that measured it (the last chunk of its liveliness token
        ``<prefix>/controller/alive/<id>``).
    t : float
        The controller's own clock (s); strictly increasing from one message to the next.
    cable_lengths : ndarray, shape (n_sections, N)
        Measured tangled cable lengths (m).
    """

    controller: str
    t: float
    cable_lengths: np.ndarray


def _load_json(payload: bytes, what: str):
    if len(payload) > MAX_PAYLOAD:
        raise InvalidInputError(f"{what}: payload of {len(payload)} bytes exceeds the limit of {MAX_PAYLOAD} bytes")
    if not payload:
        raise InvalidInputError(f"{what}: empty payload; expected a JSON object")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"{what}: payload is not UTF-8 text: {exc.reason}") from None
    try:
        value = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{what}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{what}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise InvalidInputError(f"{what}: JSON nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise InvalidInputError(f"{what}: a number in the JSON cannot be read ({exc})") from None
    if not isinstance(value, dict):
        raise InvalidInputError(f"{what}: expected a JSON object, got {type(value).__name__}")
    return value


def check_id(value) -> str:
    """A request id: 1 to MAX_ID_LENGTH printable characters (no control characters, no lone surrogates)."""
    if not isinstance(value, str) or not value or len(value) > MAX_ID_LENGTH:
        raise InvalidInputError(f"id: expected a non-empty string of at most {MAX_ID_LENGTH} characters")
    if not value.isprintable() or any("\ud800" <= c <= "\udfff" for c in value):
        raise InvalidInputError("id: only printable characters are allowed (no control characters or lone surrogates)")
    return value


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    """A JSON object from its pairs, refusing a key given twice (which value was meant cannot be told)."""
    value = {}
    for key, item in pairs:
        if key in value:
            raise InvalidInputError(f"the key {key!r} is given twice in one object; give every key once")
        value[key] = item
    return value


def _reject_constant(name: str):
    raise InvalidInputError(f"{name} is not allowed: every number must be finite")


def _vector3(value, field: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise InvalidInputError(f"{field}: expected a list of 3 numbers, got {_describe(value)}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InvalidInputError(f"{field}: expected numbers, got {_describe(v)}")
        if not math.isfinite(v):
            raise InvalidInputError(f"{field}: every number must be finite")
    return np.array(value, dtype=float)


def _describe(value) -> str:
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    text = repr(value)
    return f"{type(value).__name__} {text[:40]}"


def parse_plan_request(payload: bytes) -> PlanRequest:
    """Parse and check a ``<prefix>/plan`` request payload.

    Parameters
    ----------
    payload : bytes
        UTF-8 JSON: ``{"id": str, "kind": "reach", "goal": {"position": [x, y, z],
        "direction": [dx, dy, dz] (optional)}, "execute": bool (optional, false)}``,
        ``{"id": str, "kind": "grasp", "object": {"center": [x, y, z], "axis": [ax, ay, az],
        "radius": r, "height", "clearance", "max_wrap", "min_wrap" (optional)}, "execute": bool}``, or
        ``{"id": str, "kind": "stop"}``.

    Returns
    -------
    request : PlanRequest

    Raises
    ------
    InvalidInputError
        Saying which field is wrong and what is allowed.
    """
    data = _load_json(payload, "request")
    unknown = sorted(set(data) - _PLAN_KEYS)
    if unknown:
        raise InvalidInputError(f"request: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(_PLAN_KEYS))}")
    rid = check_id(data.get("id"))
    timeout = data.get("timeout")
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout <= MAX_TIMEOUT
    ):
        raise InvalidInputError(
            f"timeout: expected a number of seconds in (0, {MAX_TIMEOUT:g}], got {_describe(timeout)}"
        )
    timeout = None if timeout is None else float(timeout)
    kind = data.get("kind", "reach")
    if not isinstance(kind, str) or kind not in KNOWN_KINDS:
        raise InvalidInputError(f"kind: unknown kind {_describe(kind)}; allowed: {', '.join(KNOWN_KINDS)}")
    environment = None
    if kind != "stop" and data.get("environment") is not None:
        environment = Environment.from_dict(data["environment"], "environment")
    if kind == "stop":
        extra = sorted(set(data) - {"id", "kind", "timeout"})
        if extra:
            raise InvalidInputError(f"request: a stop takes only 'id', 'kind' and 'timeout', got {extra[0]!r}")
        return PlanRequest(id=rid, kind=kind, goal=None, execute=True, timeout=timeout)
    execute = data.get("execute", False)
    if not isinstance(execute, bool):
        raise InvalidInputError(f"execute: expected true or false, got {_describe(execute)}")
    if kind == "grasp":
        if "goal" in data:
            raise InvalidInputError("goal: a grasp takes an 'object' (the cylinder to wrap), not a tip 'goal'")
        grasp = _grasp_object(data.get("object"))
        return PlanRequest(
            id=rid, kind=kind, goal=None, execute=execute, timeout=timeout, grasp=grasp, environment=environment
        )
    if "object" in data:
        raise InvalidInputError("object: only a grasp takes an 'object'; a reach takes a tip 'goal'")
    goal = data.get("goal")
    if not isinstance(goal, dict):
        raise InvalidInputError(
            f"goal: expected an object with 'position' (and optional 'direction'), got {_describe(goal)}"
        )
    unknown = sorted(set(goal) - _GOAL_KEYS)
    if unknown:
        raise InvalidInputError(f"goal: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(_GOAL_KEYS))}")
    if "position" not in goal:
        raise InvalidInputError("goal.position: missing; expected [x, y, z] in m")
    position = _vector3(goal["position"], "goal.position")
    direction = None if goal.get("direction") is None else _vector3(goal["direction"], "goal.direction")
    try:
        target = TipGoal(position, direction=direction)
    except InvalidInputError as exc:
        raise InvalidInputError(f"goal.{exc}") from None
    return PlanRequest(id=rid, kind=kind, goal=target, execute=execute, timeout=timeout, environment=environment)


def _number(value, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InvalidInputError(f"{field}: expected a finite number, got {_describe(value)}")
    return float(value)


def _grasp_object(obj) -> GraspGoal:
    """The cylinder of a grasp request: center, axis, radius (m) and the optional height, clearance (m),
    max_wrap and min_wrap (rad)."""
    if not isinstance(obj, dict):
        raise InvalidInputError(
            f"object: expected an object with 'center', 'axis' and 'radius' (m), got {_describe(obj)}"
        )
    unknown = sorted(set(obj) - _OBJECT_KEYS)
    if unknown:
        raise InvalidInputError(f"object: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(_OBJECT_KEYS))}")
    for key, what in (("center", "[x, y, z] in m"), ("axis", "[ax, ay, az]"), ("radius", "a number in m")):
        if key not in obj:
            raise InvalidInputError(f"object.{key}: missing; expected {what}")
    options = {
        key: _number(obj[key], f"object.{key}")
        for key in ("height", "clearance", "max_wrap", "min_wrap")
        if obj.get(key) is not None
    }
    try:
        return GraspGoal(
            _vector3(obj["center"], "object.center"),
            _vector3(obj["axis"], "object.axis"),
            _number(obj["radius"], "object.radius"),
            **options,
        )
    except InvalidInputError as exc:
        raise InvalidInputError(f"object.{exc}") from None


def parse_environment(payload: bytes) -> Environment:
    """Parse and check a ``<prefix>/environment`` payload: ``{"obstacles": [{"type": "sphere", "center": [x, y,
    z], "radius": r, "margin": m (optional), "name": str (optional)}, {"type": "capsule", "a": [...], "b": [...],
    "radius": r}, {"type": "box", "center": [...], "half_extents": [...], "rotation": 3x3 (optional)}],
    "mount": {"point": [...], "normal": [...]} | null (optional: the base plane), "margin": m (optional)}``.

    Raises
    ------
    InvalidInputError
        Naming the field (``environment.obstacles[2].radius``) and what is allowed.
    """
    return Environment.from_dict(_load_json(payload, "environment"), "environment")


def parse_teleop(payload: bytes, n_sections: int) -> TeleopCommand:
    """Parse and check a ``<prefix>/teleop`` payload: ``{"mode": "position" | "velocity" | "grasp", "section":
    1..n_sections (base first), "x": .., "y": .. (the deflection, in the unit disc), "s": m (optional,
    position mode), "scale": "per_direction" | "uniform" (optional, default per_direction)}``, or
    ``{"mode": "tip", "x": .., "y": .., "z": ..}`` (the tip's velocity in the base frame, in the unit ball;
    no section).

    Raises
    ------
    InvalidInputError
        Naming the field and what is allowed.
    """
    data = _load_json(payload, "teleop")
    unknown = sorted(set(data) - _TELEOP_KEYS)
    if unknown:
        raise InvalidInputError(f"teleop: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(_TELEOP_KEYS))}")
    tip = data.get("mode") == "tip"
    required = ("mode", "x", "y", "z") if tip else ("mode", "section", "x", "y")
    for key in required:
        if key not in data:
            what = "tip commands give mode, x, y and z" if tip else "every command gives mode, section, x and y"
            raise InvalidInputError(f"teleop.{key}: missing ({what})")
    section = data.get("section")
    if tip:
        if section is not None:
            raise InvalidInputError("teleop.section: tip mode moves the tip with the whole trunk; give no section")
    elif isinstance(section, bool) or not isinstance(section, int) or not 1 <= section <= n_sections:
        raise InvalidInputError(f"teleop.section: expected 1..{n_sections} (base first), got {_describe(section)}")
    values = {key: _number(data[key], f"teleop.{key}") for key in ("x", "y")}
    for key in ("s", "z"):
        if data.get(key) is not None:
            values[key] = _number(data[key], f"teleop.{key}")
    try:
        return TeleopCommand(
            mode=data["mode"] if isinstance(data["mode"], str) else _describe(data["mode"]),
            section=None if tip else section - 1,
            scale=data.get("scale", "per_direction"),
            **values,
        )
    except InvalidInputError as exc:
        raise InvalidInputError(f"teleop.{exc}") from None


def request_id_of(payload: bytes) -> str | None:
    """Best-effort request id of a payload that failed to parse (for the rejected reply)."""
    if len(payload) > MAX_PAYLOAD:
        return None
    try:
        data = json.loads(payload.decode("utf-8"))
        return check_id(data.get("id")) if isinstance(data, dict) else None
    except (UnicodeDecodeError, ValueError, RecursionError):  # InvalidInputError is a ValueError
        return None


def parse_state(payload: bytes, model: Robot) -> StateMessage:
    """Parse and check a ``<prefix>/state`` message for ``model`` (a Robot or RobotModel).

    Parameters
    ----------
    payload : bytes
        ``{"controller": str, "t": float, "cable_lengths": [[...N...] * n_sections]}`` (the id of the
        controller's liveliness token, s, m).

    Raises
    ------
    InvalidInputError
        Wrong JSON, fields, shape, or non-finite/non-positive lengths.
    """
    data = _load_json(payload, "state")
    unknown = sorted(set(data) - _STATE_KEYS)
    if unknown:
        raise InvalidInputError(f"state: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(_STATE_KEYS))}")
    if "controller" not in data:
        raise InvalidInputError(
            "state.controller: missing; a state names its controller (the id in its token "
            "<prefix>/controller/alive/<id>)"
        )
    try:
        controller = check_id(data["controller"])
    except InvalidInputError as exc:
        raise InvalidInputError(f"state.controller: {str(exc).removeprefix('id: ')}") from None
    t = data.get("t")
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
        raise InvalidInputError(f"state.t: expected a finite number (s), got {_describe(t)}")
    rows = data.get("cable_lengths")
    want = (model.n_sections, model.n_cables)
    if (
        not isinstance(rows, list)
        or len(rows) != want[0]
        or not all(isinstance(r, list) and len(r) == want[1] for r in rows)
    ):
        raise InvalidInputError(f"state.cable_lengths: expected {want[0]} lists of {want[1]} numbers")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for r in rows for v in r):
        raise InvalidInputError("state.cable_lengths: expected numbers")
    arr = np.array(rows, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidInputError("state.cable_lengths: every length must be finite and > 0 m")
    return StateMessage(controller=controller, t=float(t), cable_lengths=arr)


def encode(message: dict) -> bytes:
    """Encode a message as compact UTF-8 JSON (numpy arrays become lists)."""
    return json.dumps(message, separators=(",", ":"), default=_to_json, allow_nan=False).encode("utf-8")


def decode(payload: bytes) -> dict:
    """Decode a JSON message produced by :func:`encode` (no checking)."""
    return json.loads(bytes(payload).decode("utf-8"))


def _to_json(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot encode {type(value).__name__}")


def setpoint_message(
    trajectory_id: str,
    seq: int,
    t: float,
    cable_lengths: np.ndarray,
    final: bool,
    *,
    session: str = "",
    controller: str | None = None,
) -> bytes:
    """Encode one ``<prefix>/setpoints`` message (``controller``: the id of the controller it is for)."""
    return encode(
        {
            "session": session,
            "controller": controller,
            "trajectory": trajectory_id,
            "seq": int(seq),
            "t": float(t),
            "cable_lengths": cable_lengths,
            "final": final,
        }
    )


def state_message(controller: str, t: float, cable_lengths: np.ndarray) -> bytes:
    """Encode one ``<prefix>/state`` message of the controller ``controller`` (its token's id)."""
    return encode({"controller": controller, "t": float(t), "cable_lengths": cable_lengths})
