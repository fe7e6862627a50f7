"""The envelope of a cloud of tips: a voxel occupancy grid, its slices and projections.

A multi-section workspace is, in the paper's words, "essentially the 3-D convolution of the
individual workspaces"; :func:`planner.workspace.sample_workspace` gives a uniform cloud of
its tips and :func:`occupancy_grid` counts them per voxel. An occupied voxel contains a
reachable tip (a witness); an empty one only means that no sample fell there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_array, check_int, check_number

#: Largest number of voxels a grid may have (about 0.8 GB of counts).
MAX_VOXELS = 100_000_000
_AXES = "xyz"


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Counts of points per voxel of a regular grid. Arrays are read-only.

    Attributes
    ----------
    origin : ndarray, shape (3,)
        Lower corner of voxel (0, 0, 0) (m).
    voxel : float
        Edge length of a voxel (m).
    counts : ndarray of int, shape (nx, ny, nz)
        Points in each voxel.
    """

    origin: np.ndarray
    voxel: float
    counts: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxels along x, y and z."""
        return self.counts.shape

    @property
    def occupied(self) -> np.ndarray:
        """Voxels that hold at least one point, shape (nx, ny, nz)."""
        return self.counts > 0

    @property
    def volume(self) -> float:
        """Volume of the occupied voxels (m^3)."""
        return float(np.count_nonzero(self.counts)) * self.voxel**3

    def centers(self, axis: int) -> np.ndarray:
        """Voxel centres along ``axis`` (0, 1 or 2) (m), shape (n_axis,)."""
        axis = _axis(axis)
        return self.origin[axis] + self.voxel * (np.arange(self.shape[axis]) + 0.5)

    def index_of(self, points) -> np.ndarray:
        """Voxel indices (M, 3) of points (M, 3) (m); -1 in every column of a point outside the grid."""
        points = check_array(points, "points", last_dims=(3,)).reshape(-1, 3)
        index = np.floor((points - self.origin) / self.voxel).astype(np.int64)
        inside = np.all((index >= 0) & (index < np.array(self.shape)), axis=1)
        return np.where(inside[:, None], index, -1)

    def contains(self, points) -> np.ndarray:
        """Mask (M,) of points (M, 3) that fall in an occupied voxel."""
        index = self.index_of(points)
        inside = index[:, 0] >= 0
        out = np.zeros(len(index), dtype=bool)
        out[inside] = self.counts[tuple(index[inside].T)] > 0
        return out

    def slice(self, axis: int, value: float) -> np.ndarray:
        """Counts of the layer of voxels across ``axis`` that contains the coordinate ``value`` (m).

        Shape: the grid's shape without ``axis`` (for axis 1: (nx, nz)). Raises when ``value`` lies
        outside the grid.
        """
        axis = _axis(axis)
        value = check_number(value, "value", unit="m")
        k = int(np.floor((value - self.origin[axis]) / self.voxel))
        if not 0 <= k < self.shape[axis]:
            lo = self.origin[axis]
            hi = lo + self.voxel * self.shape[axis]
            raise InvalidInputError(f"value: {_AXES[axis]} = {value:g} m is outside the grid ({lo:g} .. {hi:g} m)")
        return np.take(self.counts, k, axis=axis)

    def projection(self, axis: int) -> np.ndarray:
        """Points summed along ``axis``: the shadow of the cloud, shape the grid's without ``axis``."""
        return self.counts.sum(axis=_axis(axis))

    def extent(self, axis: int) -> tuple[float, float, float, float]:
        """``(lo, hi, lo, hi)`` (m) of the two other axes, in order, for ``imshow(..., extent=...)`` of a slice."""
        axis = _axis(axis)
        a, b = (i for i in range(3) if i != axis)
        top = self.origin + self.voxel * np.array(self.shape)
        return (float(self.origin[a]), float(top[a]), float(self.origin[b]), float(top[b]))


def occupancy_grid(points, voxel: float, *, bounds=None) -> OccupancyGrid:
    """Voxel occupancy of a cloud of points.

    Parameters
    ----------
    points : array_like, shape (M, 3)
        Points (m), e.g. ``sample_workspace(...).points``.
    voxel : float
        Voxel edge (m), > 0.
    bounds : (array_like (3,), array_like (3,)), optional
        Lower and upper corner of the grid (m); points outside are not counted. Default: the
        points' bounding box grown by one voxel on every side.

    Returns
    -------
    OccupancyGrid

    Raises
    ------
    InvalidInputError
        Bad points or voxel, empty or inverted bounds, or more than :data:`MAX_VOXELS` voxels.
    """
    points = check_array(points, "points", last_dims=(3,)).reshape(-1, 3)
    voxel = check_number(voxel, "voxel", low=0.0, unit="m")
    if bounds is None:
        if not len(points):
            raise InvalidInputError("points: an empty cloud needs explicit bounds")
        lo, hi = points.min(axis=0) - voxel, points.max(axis=0) + voxel
    else:
        if not isinstance(bounds, (tuple, list)) or len(bounds) != 2:
            raise InvalidInputError(f"bounds: expected (lower corner, upper corner) in m, got {bounds!r}")
        lo = check_array(bounds[0], "bounds[0]", last_dims=(3,))
        hi = check_array(bounds[1], "bounds[1]", last_dims=(3,))
        if lo.shape != (3,) or hi.shape != (3,) or np.any(hi <= lo):
            raise InvalidInputError(f"bounds: need two corners of shape (3,) with upper > lower, got {lo} and {hi}")
    shape = tuple(int(v) for v in np.maximum(np.ceil((hi - lo) / voxel), 1))
    total = int(np.prod(shape, dtype=np.int64))
    if total > MAX_VOXELS:
        raise InvalidInputError(
            f"voxel: {voxel:g} m gives {total} voxels over {np.round(hi - lo, 4).tolist()} m, "
            f"more than {MAX_VOXELS}; give a larger voxel (in m)"
        )
    index = np.floor((points - lo) / voxel).astype(np.int64)
    inside = np.all((index >= 0) & (index < np.array(shape)), axis=1)
    flat = np.ravel_multi_index(tuple(index[inside].T), shape)
    counts = np.bincount(flat, minlength=total).reshape(shape)
    return OccupancyGrid(_readonly(np.array(lo, dtype=float)), voxel, _readonly(counts))


def _axis(axis) -> int:
    axis = check_int(axis, "axis", low=0)
    if axis > 2:
        raise InvalidInputError(f"axis: must be 0 (x), 1 (y) or 2 (z), got {axis}")
    return axis
