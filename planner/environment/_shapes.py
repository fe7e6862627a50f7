"""Obstacles and the mount plane: validated frozen shapes with their numpy signed distances.

Every shape measures the signed distance of points to its surface (m; negative inside). Obstacles
carry an optional safety margin (``None``: the environment's); the trunk must keep its surface at
least that far from them. The mount plane has no margin: the trunk starts on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_array, check_direction, check_number, check_vector3

#: Largest obstacle dimension accepted (m): anything bigger is a unit slip (mm?) or a wall (use a box).
LARGEST = 100.0


def _vec(value, name: str) -> tuple[float, float, float]:
    arr = check_vector3(value, name)
    if np.max(np.abs(arr)) > LARGEST:
        raise InvalidInputError(f"{name}: {arr.tolist()} is more than {LARGEST:g} m from the base; units are m")
    return tuple(float(v) for v in arr)


def _length(value, name: str) -> float:
    return check_number(value, name, low=0.0, high=LARGEST, unit="m")


def _margin(value, name: str) -> float | None:
    return None if value is None else check_number(value, name, low=0.0, high=LARGEST, strict=False, unit="m")


def _name(value) -> str:
    if not isinstance(value, str):
        raise InvalidInputError(f"name: must be a string, got {value!r}")
    return value


@dataclass(frozen=True)
class Sphere:
    """A ball: ``center`` (3,) and ``radius`` (m), with an optional ``margin`` (m) and ``name``."""

    center: tuple[float, float, float]
    radius: float
    margin: float | None = None
    name: str = ""

    kind = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", _vec(self.center, "sphere.center"))
        object.__setattr__(self, "radius", _length(self.radius, "sphere.radius"))
        object.__setattr__(self, "margin", _margin(self.margin, "sphere.margin"))
        object.__setattr__(self, "name", _name(self.name))

    def distance(self, points) -> np.ndarray:
        """Signed distance (m) of points (..., 3) to the surface, shape (...)."""
        return np.linalg.norm(np.asarray(points) - np.asarray(self.center), axis=-1) - self.radius

    def to_dict(self) -> dict:
        return _dict(self, center=list(self.center), radius=self.radius)


@dataclass(frozen=True)
class Capsule:
    """A cylinder with round ends: the points within ``radius`` (m) of the segment ``a``-``b`` (3,) each."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    margin: float | None = None
    name: str = ""

    kind = "capsule"

    def __post_init__(self):
        object.__setattr__(self, "a", _vec(self.a, "capsule.a"))
        object.__setattr__(self, "b", _vec(self.b, "capsule.b"))
        object.__setattr__(self, "radius", _length(self.radius, "capsule.radius"))
        object.__setattr__(self, "margin", _margin(self.margin, "capsule.margin"))
        object.__setattr__(self, "name", _name(self.name))

    def distance(self, points) -> np.ndarray:
        """Signed distance (m) of points (..., 3) to the surface, shape (...)."""
        p, a, b = np.asarray(points), np.asarray(self.a), np.asarray(self.b)
        ab = b - a
        t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
        return np.linalg.norm(p - a - t[..., None] * ab, axis=-1) - self.radius

    def to_dict(self) -> dict:
        return _dict(self, a=list(self.a), b=list(self.b), radius=self.radius)


@dataclass(frozen=True)
class Box:
    """A box: ``center`` (3,), ``half_extents`` (3,) (m) along its axes, the columns of ``rotation`` (3, 3)
    (a proper rotation; ``None``: aligned with the base frame)."""

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    rotation: tuple | None = None
    margin: float | None = None
    name: str = ""

    kind = "box"

    def __post_init__(self):
        object.__setattr__(self, "center", _vec(self.center, "box.center"))
        half = check_vector3(self.half_extents, "box.half_extents")
        if np.any(half <= 0) or np.any(half > LARGEST):
            raise InvalidInputError(f"box.half_extents: each must be in (0, {LARGEST:g}] m, got {half.tolist()}")
        object.__setattr__(self, "half_extents", tuple(float(v) for v in half))
        if self.rotation is not None:
            rot = check_array(self.rotation, "box.rotation")
            if rot.shape != (3, 3):
                raise InvalidInputError(f"box.rotation: expected a 3x3 matrix, got shape {rot.shape}")
            if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) < 0:
                raise InvalidInputError("box.rotation: must be a proper rotation matrix (orthonormal, det +1)")
            object.__setattr__(self, "rotation", tuple(tuple(float(v) for v in row) for row in rot))
        object.__setattr__(self, "margin", _margin(self.margin, "box.margin"))
        object.__setattr__(self, "name", _name(self.name))

    @property
    def matrix(self) -> np.ndarray:
        """The rotation (3, 3): box axes as columns."""
        return np.eye(3) if self.rotation is None else np.array(self.rotation)

    def distance(self, points) -> np.ndarray:
        """Signed distance (m) of points (..., 3) to the surface, shape (...)."""
        q = np.abs((np.asarray(points) - np.asarray(self.center)) @ self.matrix) - np.asarray(self.half_extents)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return outside + np.minimum(np.max(q, axis=-1), 0.0)

    def to_dict(self) -> dict:
        extra = {} if self.rotation is None else {"rotation": [list(r) for r in self.rotation]}
        return _dict(self, center=list(self.center), half_extents=list(self.half_extents), **extra)


@dataclass(frozen=True)
class Plane:
    """The mount: a plane through ``point`` (3,) with unit ``normal`` (3,); the trunk stays on its positive
    side (``normal`` points into the free half-space)."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    kind = "plane"

    def __post_init__(self):
        object.__setattr__(self, "point", _vec(self.point, "mount.point"))
        object.__setattr__(self, "normal", tuple(float(v) for v in check_direction(self.normal, "mount.normal")))

    def height(self, points) -> np.ndarray:
        """Signed height (m) of points (..., 3) above the plane, shape (...)."""
        return (np.asarray(points) - np.asarray(self.point)) @ np.asarray(self.normal)

    def to_dict(self) -> dict:
        return {"point": list(self.point), "normal": list(self.normal)}


OBSTACLE_TYPES = {"sphere": Sphere, "capsule": Capsule, "box": Box}


def _dict(shape, **fields) -> dict:
    out = {"type": shape.kind, **fields}
    if shape.margin is not None:
        out["margin"] = shape.margin
    if shape.name:
        out["name"] = shape.name
    return out


def obstacle_from_dict(data, where: str):
    """An obstacle from ``{"type": "sphere" | "capsule" | "box", ...fields}``; errors name ``where``."""
    if not isinstance(data, dict):
        raise InvalidInputError(f"{where}: expected a table/object with a 'type', got {type(data).__name__}")
    kind = data.get("type")
    if kind not in OBSTACLE_TYPES:
        raise InvalidInputError(f"{where}.type: must be one of {sorted(OBSTACLE_TYPES)}, got {kind!r}")
    cls = OBSTACLE_TYPES[kind]
    allowed = [f for f in cls.__dataclass_fields__ if not f.startswith("_")]
    unknown = sorted(set(data) - {"type", *allowed})
    if unknown:
        raise InvalidInputError(f"{where}: unknown key {unknown[0]!r} for a {kind}; allowed: {', '.join(allowed)}")
    try:
        return cls(**{k: v for k, v in data.items() if k != "type"})
    except TypeError as exc:
        missing = [f for f in allowed if f not in data and cls.__dataclass_fields__[f].default is not None]
        raise InvalidInputError(f"{where}: a {kind} needs {', '.join(missing) or 'its fields'} ({exc})") from None
    except InvalidInputError as exc:
        raise InvalidInputError(f"{where}: {exc}") from None


def plane_from_dict(data, where: str) -> Plane:
    if not isinstance(data, dict):
        raise InvalidInputError(f"{where}: expected {{point = [x, y, z], normal = [nx, ny, nz]}} or false")
    unknown = sorted(set(data) - {"point", "normal"})
    if unknown or "point" not in data or "normal" not in data:
        raise InvalidInputError(f"{where}: expected exactly 'point' and 'normal', got {sorted(data)}")
    try:
        return Plane(data["point"], data["normal"])
    except InvalidInputError as exc:
        raise InvalidInputError(f"{where}: {exc}") from None
