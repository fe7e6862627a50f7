"""The workspace: the single-section boundary, uniform sampling, envelopes and a reachability test.

* :func:`workspace_boundary` -- the single-section boundary surface of the paper's eq. (13)
  mapped through eq. (15) (Fig. 10), as arrays ready to plot.
* :func:`sample_workspace` -- uniform sampling of the feasible configurations (in length
  space), vectorised, with the tips they reach (:class:`WorkspaceSample`).
* :func:`occupancy_grid` -- the envelope of a cloud of tips as a voxel occupancy grid, with
  slices and projections (:class:`OccupancyGrid`).
* :func:`reachability` / :class:`ReachabilityMap` -- is a tip position in the workspace? A
  certified "outside" (never wrong), a witnessed "inside", or "probably inside"
  (:class:`Reachability`, :class:`Verdict`).
"""

from planner.workspace._boundary import WorkspaceBoundary, boundary_from_grid, longest_trunk, workspace_boundary
from planner.workspace._cover import ArcEndCover
from planner.workspace._envelope import OccupancyGrid, occupancy_grid
from planner.workspace._reachability import (
    SAMPLES,
    STATED_RATES,
    TOLERANCE,
    Reachability,
    ReachabilityMap,
    Verdict,
    reachability,
)
from planner.workspace._sampling import PROGRESS_FROM, WorkspaceSample, sample_workspace

__all__ = [
    "PROGRESS_FROM",
    "SAMPLES",
    "STATED_RATES",
    "TOLERANCE",
    "ArcEndCover",
    "OccupancyGrid",
    "Reachability",
    "ReachabilityMap",
    "Verdict",
    "WorkspaceBoundary",
    "WorkspaceSample",
    "boundary_from_grid",
    "longest_trunk",
    "occupancy_grid",
    "reachability",
    "sample_workspace",
    "workspace_boundary",
]
