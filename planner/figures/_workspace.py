"""The multi-section workspace view: a uniform cloud of tips and its envelope (voxel slices, shadow)."""

from __future__ import annotations

import math

import numpy as np

from planner.errors import check_int, check_number
from planner.figures._common import Figure, figure_result, robot_of
from planner.plots import pyplot, save_figure, set_equal_3d
from planner.workspace import occupancy_grid, sample_workspace

#: Tips drawn in the 3-D scatter (a random subset of the sample).
SCATTER = 20000


def workspace_view(robot, path, *, samples: int = 200_000, seed: int = 0, voxel: float | None = None) -> Figure:
    """The workspace of a (multi-section) robot: sampled tips in 3-D, and the voxel envelope across two planes.

    Parameters
    ----------
    robot : Robot
    path : str or Path
        PNG to write.
    samples : int
        Shapes sampled uniformly (in length space) with :func:`planner.workspace.sample_workspace`, >= 1.
    seed : int
        Seed of the sample, >= 0.
    voxel : float, optional
        Voxel edge of the envelope (m), > 0. Default: 1/60 of the reach.

    Series: ``points`` (samples, 3) (m), the sampled tips; ``scatter`` (k, 3), those drawn;
    ``envelope_rz`` (nr, nz), the voxel counts of every tip turned about z into the x-z half-plane
    (``r = hypot(x, y)``): the envelope over all azimuths; ``shadow_xy`` (nx, ny), the counts summed over
    z; ``extent_rz``, ``extent_xy`` (4,) (m); ``voxel`` () (m); ``reach`` () (m).
    """
    robot = robot_of(robot)
    samples = check_int(samples, "samples", low=1)
    seed = check_int(seed, "seed", low=0)
    voxel = robot.reach / 60.0 if voxel is None else check_number(voxel, "voxel", low=0.0, unit="m")
    rng = np.random.default_rng(seed)
    cloud = sample_workspace(robot, samples, rng)
    pick = rng.choice(samples, size=min(SCATTER, samples), replace=False)
    scatter = cloud.points[pick]
    reach = robot.reach
    bounds = (np.array([-reach, -reach, -reach]) - voxel, np.array([reach, reach, reach]) + voxel)
    shadow = occupancy_grid(cloud.points, voxel, bounds=bounds)
    turned = np.stack([np.hypot(cloud.points[:, 0], cloud.points[:, 1]), np.zeros(samples), cloud.points[:, 2]], 1)
    half = (np.array([0.0, -0.5 * voxel, -reach - voxel]), np.array([reach + voxel, 0.5 * voxel, reach + voxel]))
    envelope = occupancy_grid(turned, voxel, bounds=half)
    envelope_rz, shadow_xy = envelope.slice(1, 0.0), shadow.projection(2)
    title = f"{robot.name}: workspace from {samples} uniformly sampled shapes"

    plt = pyplot()
    fig = plt.figure(figsize=(15.0, 5.5), layout="constrained")
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    ax.scatter(*scatter.T, c=scatter[:, 2], cmap="viridis", s=0.5, alpha=0.5, label=f"{len(scatter)} sampled tips")
    ax.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=20, label="base")
    set_equal_3d(ax, np.concatenate([scatter, [[0.0, 0.0, 0.0]]]))
    ax.set_title("sampled tips (colour: z)", fontsize="medium")
    ax.legend(loc="upper left", fontsize="x-small")
    circles = (np.linspace(-0.5 * math.pi, 0.5 * math.pi, 100), np.linspace(0.0, 2.0 * math.pi, 200))
    for k, (image, extent, labels, name) in enumerate(
        (
            (envelope_rz, envelope.extent(1), ("r = hypot(x, y) [m]", "z [m]"), "envelope over all azimuths"),
            (shadow_xy, shadow.extent(2), ("x [m]", "y [m]"), "shadow on the x-y plane (tips summed over z)"),
        )
    ):
        axis = fig.add_subplot(1, 3, k + 2)
        shown = np.where(image > 0, image, np.nan).T  # rows: the second axis
        mesh = axis.imshow(shown, origin="lower", extent=extent, cmap="magma_r", interpolation="nearest")
        fig.colorbar(mesh, ax=axis, shrink=0.8, label=f"sampled tips per {voxel * 1e3:.0f} mm voxel")
        circle = circles[k]
        axis.plot(reach * np.cos(circle), reach * np.sin(circle), "--", color="0.5", lw=0.8, label="reach")
        axis.set_xlabel(labels[0])
        axis.set_ylabel(labels[1])
        axis.set_aspect("equal")
        axis.set_title(name, fontsize="medium")
        axis.legend(loc="upper right", fontsize="x-small")
    fig.suptitle(title)
    series = {
        "points": cloud.points,
        "scatter": scatter,
        "envelope_rz": envelope_rz,
        "shadow_xy": shadow_xy,
        "extent_rz": envelope.extent(1),
        "extent_xy": shadow.extent(2),
        "voxel": voxel,
        "reach": reach,
    }
    return figure_result(save_figure(fig, path), "workspace", title, series)
