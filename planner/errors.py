"""The one exception type for bad input, and the ``check_*`` validators that raise it.

Every public function validates its arguments with these helpers, so the same
mistake gets the same message everywhere: what was wrong and what is allowed.
Solver outcomes (a goal that cannot be reached, an NLP that does not converge)
are *not* errors: they are status values on result objects.
"""

from __future__ import annotations

import math

import numpy as np

#: Shortest vector accepted as a direction (it is normalised afterwards).
DIRECTION_MIN_NORM = 1e-9
#: Largest magnitude (rad) of an angle given in radians: a full turn, plus slack for angles that come out
#: of arithmetic (a direction in (-pi, pi] plus pi). More than a full turn is almost always degrees.
ANGLE_MAX = 2 * math.pi + 1e-9


class InvalidInputError(ValueError):
    """Raised for any input the planner cannot accept.

    The message always says what was wrong and what is allowed.
    """


def is_real(value) -> bool:
    """True for a Python or numpy int/float that is not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def check_array(value, name: str, *, last_dims: tuple[int | None, ...] = ()) -> np.ndarray:
    """A finite float array whose trailing dimensions are ``last_dims``.

    Parameters
    ----------
    value : array_like
    name : str
        Name used in error messages.
    last_dims : tuple of int or None
        Required trailing dimensions; ``None`` accepts any size.

    Returns
    -------
    arr : ndarray of float64
        ``value`` itself when it already is a finite float64 array of the right shape
        (the common case on hot paths costs one ``isfinite``).
    """
    if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim >= len(last_dims):
        tail = value.shape[value.ndim - len(last_dims) :]
        fits = tail == last_dims or (None in last_dims and all(w is None or g == w for g, w in zip(tail, last_dims)))
        if fits and np.isfinite(value).all():
            return value
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidInputError(f"{name}: expected an array of numbers, got {type(value).__name__}") from exc
    if arr.ndim < len(last_dims):
        raise InvalidInputError(
            f"{name}: expected at least {len(last_dims)} dimensions with trailing shape "
            f"{_shape_text(last_dims)}, got shape {arr.shape}"
        )
    tail = arr.shape[arr.ndim - len(last_dims) :]
    if any(want is not None and got != want for got, want in zip(tail, last_dims)):
        raise InvalidInputError(f"{name}: expected trailing shape {_shape_text(last_dims)}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name}: all values must be finite (no NaN or inf)")
    return arr


def check_shape(value, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A finite float array of exactly ``shape``."""
    arr = check_array(value, name)
    if arr.shape != shape:
        raise InvalidInputError(f"{name}: expected shape {shape}, got shape {arr.shape}")
    return arr


def check_vector3(value, name: str) -> np.ndarray:
    """Three finite numbers as a float array of shape (3,)."""
    arr = check_array(value, name)
    if arr.shape != (3,):
        raise InvalidInputError(f"{name}: expected 3 numbers (shape (3,)), got shape {arr.shape}")
    return arr


def check_direction(value, name: str) -> np.ndarray:
    """A non-zero 3-vector, normalised to unit length."""
    arr = check_vector3(value, name)
    norm = float(np.linalg.norm(arr))
    if not norm >= DIRECTION_MIN_NORM or not math.isfinite(norm):
        raise InvalidInputError(
            f"{name}: must be a non-zero vector (norm >= {DIRECTION_MIN_NORM:g}), got {arr.tolist()}"
        )
    return arr / norm


def check_number(
    value, name: str, *, low: float | None = None, high: float | None = None, strict: bool = True, unit: str = ""
) -> float:
    """A finite real number (not a bool) within ``(low, high)`` (``[low, high]`` when ``strict`` is False)."""
    unit_text = f" {unit}" if unit else ""
    if not is_real(value) or not math.isfinite(value):
        raise InvalidInputError(f"{name}: must be a finite number{unit_text}, got {value!r}")
    value = float(value)
    if low is not None and (value <= low if strict else value < low):
        raise InvalidInputError(f"{name}: must be {'>' if strict else '>='} {low:g}{unit_text}, got {value!r}")
    if high is not None and (value >= high if strict else value > high):
        raise InvalidInputError(f"{name}: must be {'<' if strict else '<='} {high:g}{unit_text}, got {value!r}")
    return value


def check_int(value, name: str, *, low: int | None = None) -> int:
    """An integer (not a bool) >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(f"{name}: must be an integer{'' if low is None else f' >= {low}'}, got {value!r}")
    if low is not None and value < low:
        raise InvalidInputError(f"{name}: must be an integer >= {low}, got {value!r}")
    return int(value)


def check_bool(value, name: str) -> bool:
    """True or False, nothing else."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidInputError(f"{name}: must be True or False, got {value!r}")
    return bool(value)


def check_radians(values, name: str, *, label=None) -> np.ndarray:
    """Angles in radians: refuse any of magnitude above :data:`ANGLE_MAX` (a full turn), almost always degrees.

    The one rule for every angle the API takes in radians (a bending direction phi, ...), and the
    command line's (which offers ``--deg`` instead).

    Parameters
    ----------
    values : ndarray
        Finite angles (rad), already checked (e.g. by :func:`check_array`); any shape.
    name : str
        Name used in error messages; an entry of an array is named ``name[i, j]``.
    label : callable, optional
        ``label(index) -> str``: the name of the entry at ``index`` (a tuple), instead of ``name[i, j]``.

    Returns
    -------
    values : ndarray
        ``values`` itself.

    Raises
    ------
    InvalidInputError
        Naming the first angle of magnitude above :data:`ANGLE_MAX`, its value, and what it is in
        radians if it was meant in degrees.
    """
    arr = np.asarray(values)
    over = np.abs(arr) > ANGLE_MAX
    if np.count_nonzero(over):
        index = tuple(int(i) for i in np.unravel_index(int(np.argmax(over)), arr.shape))
        value = float(arr[index])
        if label is not None:
            where = label(index)
        else:
            where = f"{name}[{', '.join(map(str, index))}]" if index else name
        raise InvalidInputError(
            f"{where}: {value:g} rad is more than a full turn (angles are in rad, at most 2 pi in magnitude); "
            f"looks like degrees? convert with math.radians: {value:g} deg = {math.radians(value):.6g} rad"
        )
    return values


def _shape_text(dims: tuple[int | None, ...]) -> str:
    return "(..., " + ", ".join("*" if d is None else str(d) for d in dims) + ")"


def readonly_array(values) -> np.ndarray:
    """A read-only float copy of ``values`` (what frozen results hold)."""
    arr = np.array(values, dtype=float)
    arr.setflags(write=False)
    return arr
