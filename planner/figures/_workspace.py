"""The multi-section workspace view: a uniform cloud of tips and its envelope (voxel slices, shadow)."""

from __future__ import annotations

import math

import numpy as np

from planner.clearance import clear_shapes
from planner.environment import Environment
from planner.errors import InvalidInputError, check_int, check_number
from planner.figures._common import Figure, figure_result, robot_of
from planner.plots import draw_environment, pyplot, save_figure, set_equal_3d
from planner.workspace import occupancy_grid, sample_workspace

#: Tips drawn in the 3-D scatter (a random subset of the sample).
SCATTER = 20000


def describe_environment(environment: Environment) -> str:
    """``"the mount plane and 2 obstacles"``, ``"the mount plane"``, ``"nothing"``: what a trunk keeps clear of."""
    parts = [] if environment.mount is None else ["the mount plane"]
    count = len(environment.obstacles)
    if count:
        parts.append(f"{count} obstacle{'s' * (count > 1)}")
    return " and ".join(parts) or "nothing"


def workspace_view(
    robot,
    path,
    *,
    samples: int = 200_000,
    seed: int = 0,
    voxel: float | None = None,
    environment: Environment | None = None,
) -> Figure:
    """The workspace of a (multi-section) robot in an environment: sampled tips in 3-D, and the voxel envelope
    of those the environment allows across two planes.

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
    environment : Environment, optional
        What the trunk keeps clear of (the planner's check, :func:`planner.clearance.clear_shapes`). Default:
        the one every planner of the robot uses (its model's, else the base plane as mount);
        ``Environment.none()``: nothing. The envelope and the shadow count the clear shapes' tips only; the
        3-D view shows the others too, in grey: tips no plan goes to (their trunk crosses the mount or an
        obstacle).

    Series: ``points`` (samples, 3) (m), the sampled tips; ``clear`` (samples,), 1 where the shape is clear
    of the environment, else 0; ``scatter`` (k, 3), the tips drawn; ``envelope_rz`` (nr, nz), the voxel
    counts of every clear tip turned about z into the x-z half-plane (``r = hypot(x, y)``): the envelope
    over all azimuths; ``shadow_xy`` (nx, ny), the clear tips' counts summed over z; ``extent_rz``,
    ``extent_xy`` (4,) (m); ``voxel`` () (m); ``reach`` () (m), :attr:`planner.Robot.straight_reach`.
    """
    from planner.reach import default_environment

    robot = robot_of(robot)
    samples = check_int(samples, "samples", low=1)
    seed = check_int(seed, "seed", low=0)
    voxel = robot.reach / 60.0 if voxel is None else check_number(voxel, "voxel", low=0.0, unit="m")
    if environment is None:
        environment = default_environment(robot)
    elif not isinstance(environment, Environment):
        raise InvalidInputError(f"environment: expected a planner.Environment, got {type(environment).__name__}")
    rng = np.random.default_rng(seed)
    cloud = sample_workspace(robot, samples, rng)
    clear = clear_shapes(robot, environment, cloud.configs)
    kept = cloud.points[clear]
    pick = rng.choice(samples, size=min(SCATTER, samples), replace=False)
    scatter = cloud.points[pick]
    reach = robot.straight_reach
    envelope, shadow = _tip_grids(kept, voxel, reach)
    envelope_rz, shadow_xy = envelope.slice(1, 0.0), shadow.projection(2)
    what = describe_environment(environment)
    title = f"{robot.name}: workspace from {samples} uniformly sampled shapes"
    if what != "nothing":
        title += f", {len(kept)} clear of {what}"

    plt = pyplot()
    fig = plt.figure(figsize=(15.0, 5.5), layout="constrained")
    _draw_tips(fig.add_subplot(1, 3, 1, projection="3d"), scatter, clear[pick], environment, what, reach)
    _draw_envelopes(fig, envelope, shadow, (envelope_rz, shadow_xy), voxel, reach, environment, what)
    fig.suptitle(title)
    series = {
        "points": cloud.points,
        "clear": clear,
        "scatter": scatter,
        "envelope_rz": envelope_rz,
        "shadow_xy": shadow_xy,
        "extent_rz": envelope.extent(1),
        "extent_xy": shadow.extent(2),
        "voxel": voxel,
        "reach": reach,
    }
    return figure_result(save_figure(fig, path), "workspace", title, series)


def _tip_grids(kept: np.ndarray, voxel: float, reach: float):
    """Voxel counts of the tips ``kept`` (k, 3) (m): turned about z into the x-z half-plane (``r = hypot(x,
    y)``: the envelope over all azimuths), and in the cube of side twice the ``reach`` (the shadow).

    Returns
    -------
    envelope, shadow : planner.workspace.OccupancyGrid
    """
    bounds = (np.array([-reach, -reach, -reach]) - voxel, np.array([reach, reach, reach]) + voxel)
    shadow = occupancy_grid(kept, voxel, bounds=bounds)
    turned = np.stack([np.hypot(kept[:, 0], kept[:, 1]), np.zeros(len(kept)), kept[:, 2]], 1)
    half = (np.array([0.0, -0.5 * voxel, -reach - voxel]), np.array([reach + voxel, 0.5 * voxel, reach + voxel]))
    return occupancy_grid(turned, voxel, bounds=half), shadow


def _draw_tips(ax, scatter: np.ndarray, shown: np.ndarray, environment: Environment, what: str, reach: float) -> None:
    """The 3-D panel on ``ax``: the tips ``scatter`` (k, 3) (m) of clear shapes (``shown``) coloured by z, the
    others in grey, the base and the ``environment`` (``what``: :func:`describe_environment` of it)."""
    ax.scatter(
        *scatter[shown].T,
        c=scatter[shown, 2],
        cmap="viridis",
        s=0.5,
        alpha=0.5,
        label=f"{int(shown.sum())} sampled tips" + ("" if what == "nothing" else f" clear of {what}"),
    )
    if not shown.all():
        ax.scatter(
            *scatter[~shown].T,
            color="0.6",
            s=0.3,
            alpha=0.25,
            label=f"{int((~shown).sum())} whose trunk crosses {what}: unreachable",
        )
    ax.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=20, label="base")
    draw_environment(ax, environment, reach)
    set_equal_3d(ax, np.concatenate([scatter, [[0.0, 0.0, 0.0]]]))
    ax.set_title("sampled tips (colour: z)", fontsize="medium")
    legend = ax.legend(loc="upper left", fontsize="x-small")
    for handle in legend.legend_handles[: 2 - shown.all()]:  # the tips' dots, big enough to tell apart
        handle.set_sizes([12.0])
        handle.set_alpha(1.0)


def _draw_envelopes(fig, envelope, shadow, images, voxel: float, reach: float, environment: Environment, what: str):
    """The two 2-D panels of ``fig``: the envelope over all azimuths and the shadow on the x-y plane
    (``images``: their voxel counts, of the grids ``envelope`` and ``shadow``), with the reach circle and a
    level mount's plane."""
    of = "" if what == "nothing" else "\nof the clear shapes' tips"
    circles = (np.linspace(-0.5 * math.pi, 0.5 * math.pi, 100), np.linspace(0.0, 2.0 * math.pi, 200))
    envelope_rz, shadow_xy = images
    for k, (image, extent, labels, name) in enumerate(
        (
            (envelope_rz, envelope.extent(1), ("r = hypot(x, y) [m]", "z [m]"), f"envelope over all azimuths{of}"),
            (shadow_xy, shadow.extent(2), ("x [m]", "y [m]"), f"shadow on the x-y plane (tips summed over z){of}"),
        )
    ):
        axis = fig.add_subplot(1, 3, k + 2)
        shown = np.where(image > 0, image, np.nan).T  # rows: the second axis
        mesh = axis.imshow(shown, origin="lower", extent=extent, cmap="magma_r", interpolation="nearest")
        fig.colorbar(mesh, ax=axis, shrink=0.8, label=f"sampled tips per {voxel * 1e3:.0f} mm voxel")
        circle = circles[k]
        axis.plot(reach * np.cos(circle), reach * np.sin(circle), "--", color="0.5", lw=0.8, label="reach")
        mount = environment.mount
        if k == 0 and mount is not None and abs(abs(mount.normal[2]) - 1.0) < 1e-12:  # a level mount: a line
            axis.axhline(mount.point[2], color="tan", lw=1.2, label="mount plane")
        axis.set_xlabel(labels[0])
        axis.set_ylabel(labels[1])
        axis.set_aspect("equal")
        axis.set_title(name, fontsize="medium")
        axis.legend(loc="upper right", fontsize="x-small")
