"""The one exception type for bad input, and helpers that raise it."""

from __future__ import annotations

import numpy as np


class InvalidInputError(ValueError):
    """Raised for any input the planner cannot accept.

    The message always says what was wrong and what is allowed. Solver outcomes
    (a goal that cannot be reached, an NLP that does not converge) are *not*
    errors: they are reported through ``status`` fields of result objects.
    """


def as_finite_array(value, name: str, *, last_dims: tuple[int | None, ...] = ()) -> np.ndarray:
    """Convert ``value`` to a float array, check it is finite and check its trailing shape.

    Parameters
    ----------
    value : array_like
        Input.
    name : str
        Name used in error messages.
    last_dims : tuple of int or None
        Required trailing dimensions; ``None`` accepts any size.

    Returns
    -------
    arr : ndarray of float64
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name}: expected an array of numbers, got {type(value).__name__}") from exc
    if arr.ndim < len(last_dims):
        raise InvalidInputError(
            f"{name}: expected at least {len(last_dims)} dimensions with trailing shape "
            f"{_shape_text(last_dims)}, got shape {arr.shape}"
        )
    if last_dims:
        tail = arr.shape[arr.ndim - len(last_dims) :]
        for got, want in zip(tail, last_dims):
            if want is not None and got != want:
                raise InvalidInputError(
                    f"{name}: expected trailing shape {_shape_text(last_dims)}, got shape {arr.shape}"
                )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name}: all values must be finite (no NaN or inf)")
    return arr


def _shape_text(dims: tuple[int | None, ...]) -> str:
    return "(..., " + ", ".join("*" if d is None else str(d) for d in dims) + ")"
