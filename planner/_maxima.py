"""Local maxima of an even periodic function by a scan and grid zooming (the extremes over phi of
:mod:`planner.limits`)."""

from __future__ import annotations

import numpy as np

# Intervals of the scan over one half-cell [psi_0, psi_0 + pi/N] (even, so the centre is a node).
_SCAN_INTERVALS = 2048
# Zoom refinement of a local extremum: points per level and levels (bracket shrinks 16x per level).
_ZOOM_POINTS = 33
_ZOOM_LEVELS = 10


def _zoom(func, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maximise a scalar function of x on each interval [a_k, b_k] by repeated grid zooming (robust to kinks).

    Every interval's grid is evaluated in one call of ``func`` per level (the grids of ``np.linspace``).
    Returns the best values and their x, each (K,).
    """
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    best_x, best_v = a.copy(), np.full(a.shape, -np.inf)
    steps, rows = np.arange(_ZOOM_POINTS), np.arange(len(a))
    for _ in range(_ZOOM_LEVELS):
        step = (b - a) / (_ZOOM_POINTS - 1)
        x = a[:, None] + steps[None, :] * step[:, None]
        x[:, -1] = b
        v = func(x.ravel()).reshape(x.shape)
        j = np.argmax(v, axis=1)
        top = v[rows, j]
        better = top > best_v
        best_x = np.where(better, x[rows, j], best_x)
        best_v = np.where(better, top, best_v)
        a, b = np.maximum(a, best_x - step), np.minimum(b, best_x + step)
    return best_v, best_x


def halfcell_maxima(func, half: float) -> list[tuple[float, float]]:
    """Local maxima of an even, 2*half-periodic function of x over [0, half], refined, largest first.

    Returns a list of (value, x). The ends x = 0 and x = half are symmetry points,
    so they are local maxima when their one neighbour is not larger.
    """
    x = np.linspace(0.0, half, _SCAN_INTERVALS + 1)
    v = func(x)
    ext = np.concatenate([v[1:2], v, v[-2:-1]])  # mirror at both ends
    idx = np.nonzero((ext[1:-1] >= ext[:-2]) & (ext[1:-1] > ext[2:]))[0]
    if idx.size == 0:  # constant function
        idx = np.array([0])
    last = len(x) - 1
    # the true maximum next to an end may sit between the end and its neighbour
    lows = np.array([x[0] if j == 0 else x[-2] if j == last else x[j - 1] for j in idx])
    highs = np.array([x[1] if j == 0 else x[-1] if j == last else x[j + 1] for j in idx])
    zoomed_v, zoomed_x = _zoom(func, lows, highs)
    found: list[tuple[float, float]] = []
    for j, zv, zx in zip(idx, zoomed_v.tolist(), zoomed_x.tolist()):
        value, xj = zv, zx
        if (j == 0 or j == last) and not zv > float(v[j]):
            value, xj = float(v[j]), float(x[j])
        if all(abs(xj - other) > 1e-9 for _, other in found):
            found.append((value, xj))
    found.sort(key=lambda item: -item[0])
    return found
