"""The robot's surroundings: obstacles, the mount plane and the safety margin; from dicts, TOML and JSON."""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

from planner.environment._shapes import LARGEST, Box, Capsule, Plane, Sphere, obstacle_from_dict, plane_from_dict
from planner.errors import InvalidInputError, check_number

#: The default mount: the base plane, the trunk above it.
BASE_PLANE = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
#: Default safety margin (m) between the trunk's surface and every obstacle.
DEFAULT_MARGIN = 0.01
#: Most obstacles accepted in one environment.
MAX_OBSTACLES = 256
_KEYS = ("obstacles", "mount", "margin")


@dataclass(frozen=True)
class Environment:
    """What the trunk must keep clear of.

    Parameters
    ----------
    obstacles : sequence of Sphere, Capsule or Box
        Kept at least their margin (else ``margin``) from the trunk's surface.
    mount : Plane or None
        The trunk stays on its positive side (it may touch it, as at its base). Default: the base plane
        ``z = 0`` with the trunk above; ``None``: no mount plane.
    margin : float
        Default safety margin (m) of the obstacles, >= 0. Default 0.01.
    """

    obstacles: tuple = ()
    mount: Plane | None = BASE_PLANE
    margin: float = DEFAULT_MARGIN

    def __post_init__(self):
        try:
            obstacles = tuple(self.obstacles)
        except TypeError:
            raise InvalidInputError(
                f"obstacles: expected a sequence of Sphere, Capsule or Box, got {type(self.obstacles).__name__}"
            ) from None
        for i, obstacle in enumerate(obstacles):
            if not isinstance(obstacle, (Sphere, Capsule, Box)):
                raise InvalidInputError(
                    f"obstacles[{i}]: expected a planner.Sphere, Capsule or Box, got {type(obstacle).__name__}"
                )
        if len(obstacles) > MAX_OBSTACLES:
            raise InvalidInputError(f"obstacles: at most {MAX_OBSTACLES}, got {len(obstacles)}")
        object.__setattr__(self, "obstacles", obstacles)
        if self.mount is not None and not isinstance(self.mount, Plane):
            raise InvalidInputError(f"mount: expected a planner.Plane or None, got {type(self.mount).__name__}")
        if self.mount is not None and self.mount.height([0.0, 0.0, 0.0]) < -1e-9:
            raise InvalidInputError(
                f"mount: the robot's base (the origin) is {-self.mount.height([0.0, 0.0, 0.0]):.4g} m below the "
                "mount plane; the normal points into the free side"
            )
        object.__setattr__(
            self, "margin", check_number(self.margin, "margin", low=0.0, high=LARGEST, strict=False, unit="m")
        )

    @classmethod
    def none(cls) -> Environment:
        """No obstacles and no mount plane: nothing is checked."""
        return cls((), None, DEFAULT_MARGIN)

    @property
    def empty(self) -> bool:
        """Nothing to keep clear of."""
        return not self.obstacles and self.mount is None

    def margin_of(self, obstacle) -> float:
        """The margin (m) kept from ``obstacle``."""
        return self.margin if obstacle.margin is None else obstacle.margin

    def label(self, index: int) -> str:
        """How messages name obstacle ``index``: its name, else its type and index."""
        obstacle = self.obstacles[index]
        return f"{obstacle.kind} {obstacle.name!r}" if obstacle.name else f"{obstacle.kind} #{index}"

    def to_dict(self) -> dict:
        """Plain JSON-ready data (what :meth:`from_dict` reads)."""
        return {
            "obstacles": [o.to_dict() for o in self.obstacles],
            "mount": None if self.mount is None else self.mount.to_dict(),
            "margin": self.margin,
        }

    @classmethod
    def from_dict(cls, data, where: str = "environment") -> Environment:
        """Read ``{"obstacles": [...], "mount": {...} | null | false, "margin": m}``.

        A missing ``mount`` is the base plane; ``null`` or ``false`` is no mount plane. Errors name the
        field (``environment.obstacles[2].radius``).
        """
        if not isinstance(data, dict):
            raise InvalidInputError(f"{where}: expected a table/object, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_KEYS))
        if unknown:
            raise InvalidInputError(f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(_KEYS)}")
        raw = data.get("obstacles", [])
        if not isinstance(raw, list):
            raise InvalidInputError(f"{where}.obstacles: expected a list, got {type(raw).__name__}")
        if len(raw) > MAX_OBSTACLES:
            raise InvalidInputError(f"{where}.obstacles: at most {MAX_OBSTACLES}, got {len(raw)}")
        obstacles = tuple(obstacle_from_dict(o, f"{where}.obstacles[{i}]") for i, o in enumerate(raw))
        mount = BASE_PLANE
        if "mount" in data:
            value = data["mount"]
            mount = None if value is None or value is False else plane_from_dict(value, f"{where}.mount")
        margin = data.get("margin", DEFAULT_MARGIN)
        try:
            return cls(obstacles, mount, margin)
        except InvalidInputError as exc:
            raise InvalidInputError(f"{where}.{exc}") from None


def load_environment(path) -> Environment:
    """An environment file: TOML (``.toml``) or JSON (``.json``), the keys of :meth:`Environment.from_dict`
    at the top level (TOML: ``[[obstacles]]`` tables, ``[mount]`` or ``mount = false``)."""
    path = Path(path)
    if path.suffix not in (".toml", ".json"):
        raise InvalidInputError(f"environment file {path}: expected a .toml or .json file")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InvalidInputError(f"environment file {path}: cannot be read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"environment file {path}: not valid {path.suffix[1:].upper()} ({exc})") from None
    try:
        return Environment.from_dict(data)
    except InvalidInputError as exc:
        raise InvalidInputError(f"environment file {path}: {exc}") from None
