"""Picture of a grasp: the object, the wrap and the approach in 3-D; the gap along the trunk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.grasp._geometry import gap_profile
from planner.grasp._types import CONTACT_BAND, GraspGoal, GraspResult
from planner.kinematics import backbone
from planner.plots import pyplot, save_figure, set_equal_3d


def _cylinder_mesh(goal: GraspGoal, half_height: float, count: int = 40):
    a = np.asarray(goal.axis)
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(a, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    theta = np.linspace(0.0, 2 * np.pi, count)
    h = np.linspace(-half_height, half_height, 2)
    th, hh = np.meshgrid(theta, h)
    pts = (
        np.asarray(goal.center)
        + hh[..., None] * a
        + goal.radius * (np.cos(th)[..., None] * e1 + np.sin(th)[..., None] * e2)
    )
    return pts[..., 0], pts[..., 1], pts[..., 2]


def plot_grasp(path, robot, goal: GraspGoal, result: GraspResult, *, snapshots: int = 8) -> Path:
    """A PNG of a grasp plan: the cylinder, the approach (grey) and the wrap (contact in red) in 3-D, and the
    gap between trunk and object along the trunk with the contact band.

    Parameters
    ----------
    path : str or Path
    robot : Robot
    goal : GraspGoal
    result : GraspResult
    snapshots : int
        Approach shapes drawn.
    """
    plt = pyplot()
    fig = plt.figure(figsize=(14, 7), layout="constrained")
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax_gap = fig.add_subplot(1, 2, 2)
    arcs, gap, points = gap_profile(robot, result.config, goal)
    everything = [points, np.zeros((1, 3))]
    if result.approach is not None:
        traj = result.approach
        index = np.unique(np.linspace(0, traj.n_samples - 1, max(2, snapshots)).round().astype(int))
        for k, shape in enumerate(backbone(robot, traj.config[index])):
            ax3.plot(*shape.T, color="0.6", lw=0.8, label="approach" if k == 0 else None)
            everything.append(shape)
    contact = gap <= CONTACT_BAND
    ax3.plot(*points.T, color="tab:blue", lw=2.5, label="trunk (backbone)")
    ax3.scatter(*points[contact].T, color="tab:red", s=6, label="in contact")
    reach = float(np.max(np.linalg.norm(np.concatenate(everything), axis=-1)))
    half = 0.5 * goal.height if goal.height is not None else 0.6 * reach
    ax3.plot_surface(*_cylinder_mesh(goal, half), color="tab:orange", alpha=0.35, linewidth=0)
    ax3.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=20, label="base")
    set_equal_3d(ax3, np.concatenate(everything))
    ax3.legend(loc="upper left", fontsize="small")
    ax3.set_title(
        f"{robot.name}: {result.status}, wrap {np.degrees(result.wrap_angle):.1f} deg, "
        f"clearance {result.clearance * 1e3:.2f} mm"
    )
    ax_gap.plot(arcs, gap * 1e3, color="tab:blue", lw=1.2, label="gap trunk surface - object surface")
    ax_gap.axhline(0.0, color="k", lw=0.8, label="touching")
    ax_gap.axhline(CONTACT_BAND * 1e3, color="tab:red", ls="--", lw=0.8, label="contact band")
    ax_gap.axhline(goal.clearance * 1e3, color="tab:green", ls=":", lw=0.8, label="requested clearance")
    bounds = np.cumsum([0.0, *[s + sec.connector for (s, _, _), sec in zip(result.config, robot.sections)]])
    for b in bounds[1:-1]:
        ax_gap.axvline(b, color="0.5", lw=0.6, ls=":")
    ax_gap.set_ylim(-1.0, max(5 * CONTACT_BAND * 1e3, 1.0))
    ax_gap.set_xlabel("arc length from the base [m] (dotted: section ends)")
    ax_gap.set_ylabel("gap [mm]")
    ax_gap.set_title("gap along the trunk")
    ax_gap.grid(True, lw=0.3)
    ax_gap.legend(loc="upper right", fontsize="small")
    return save_figure(fig, path)
