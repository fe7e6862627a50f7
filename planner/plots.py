"""Pictures of trajectories and of recorded runs (matplotlib, non-interactive Agg backend).

Every figure uses the same conventions: one colour per cable (the same colour for
its setpoint, its measured length and its velocity), dashed lines for limits with
the limit named in the legend, goals numbered as in the tables and marked on the
time axes where the move to each arrives (said in the legend), backbones coloured
by time with a colour bar, and an equal 3-D aspect
so that a circle looks like a circle. Files are written to a temporary name and
renamed, so an interrupted plot never leaves a partial file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from planner.kinematics import backbone, configs_from_section_lengths, tip_position


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def cable_colors(n_sections: int, n_cables: int) -> list[list]:
    """A distinct colour per cable: ``colors[j][i]`` for cable i of section j (RGBA)."""
    plt = pyplot()
    cmap = plt.get_cmap("tab10" if n_sections * n_cables <= 10 else "tab20")
    count = cmap.N
    return [[cmap((j * n_cables + i) % count) for i in range(n_cables)] for j in range(n_sections)]


def set_equal_3d(ax, points: np.ndarray) -> None:
    """Equal scale on the three axes of ``ax`` around ``points`` (..., 3), so circles look round."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    half = 0.55 * float(np.max(hi - lo)) or 0.1
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")


#: The legend entry of the goal marks: every plot marks a goal where the move to it arrives.
GOAL_MARK_LABEL = "goal reached (the move to it arrives; numbered as in the table)"


def mark_goals(axes, times, labels) -> None:
    """A dotted vertical line and a number at each goal's time on every time axis: the time the move to the
    goal arrives there (one legend entry, :data:`GOAL_MARK_LABEL`, per axis; draw the legends after)."""
    for ax in axes:
        for k, (t, label) in enumerate(zip(times, labels)):
            ax.axvline(t, color="0.4", lw=0.7, ls=":", label=GOAL_MARK_LABEL if k == 0 else None)
            ax.annotate(
                str(label),
                (t, 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(2, -10),
                textcoords="offset points",
                fontsize="small",
                color="0.3",
            )


def draw_backbones(fig, ax, robot, configs, times, goals=None, goal_labels=None) -> None:
    """Backbones of ``configs`` (K, n, 3) coloured by ``times`` (K,) with a colour bar, goals numbered."""
    plt = pyplot()
    shapes = backbone(robot, configs)
    norm = plt.Normalize(float(np.min(times)), float(max(np.max(times), np.min(times) + 1e-9)))
    cmap = plt.get_cmap("viridis")
    for pts, t in zip(shapes, times):
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=cmap(norm(t)), lw=1.2)
    everything = [shapes.reshape(-1, 3)]
    if goals is not None and len(goals):
        g = np.asarray(goals, dtype=float).reshape(-1, 3)
        ax.scatter(g[:, 0], g[:, 1], g[:, 2], color="red", marker="x", s=50, label="goals")
        for label, p in zip(goal_labels or range(1, len(g) + 1), g):
            ax.text(p[0], p[1], p[2], f" {label}", color="red", fontsize="small")
        everything.append(g)
    ax.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=20, label="base")
    set_equal_3d(ax, np.concatenate(everything))
    bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, shrink=0.6, pad=0.1)
    bar.set_label("t [s]")
    ax.legend(loc="upper left", fontsize="small")


def draw_environment(ax, environment, extent: float) -> None:
    """Draw an environment's obstacles (grey wireframes, their margins not drawn) and its mount plane (a
    translucent square of half-width ``extent`` m about its point) on a 3-D axis."""
    if environment is None:
        return
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    for i, obstacle in enumerate(environment.obstacles):
        label = environment.label(i)
        if obstacle.kind == "sphere":
            pts = np.asarray(obstacle.center) + obstacle.radius * sphere
        elif obstacle.kind == "capsule":
            a, b = np.asarray(obstacle.a), np.asarray(obstacle.b)
            axis = b - a
            length = float(np.linalg.norm(axis))
            w = axis / length if length > 0 else np.array([0.0, 0.0, 1.0])
            e1 = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(w, e1)
            t = np.linspace(0.0, 1.0, 12)[:, None]
            ring = np.cos(u[0])[None, :, None] * e1 + np.sin(u[0])[None, :, None] * e2
            pts = a + t[:, :, None] * axis + obstacle.radius * ring
            for end in (a, b):
                ax.plot_wireframe(*(end + obstacle.radius * sphere).transpose(2, 0, 1), color="0.6", lw=0.3)
        else:
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
            corners = corners * np.asarray(obstacle.half_extents) @ obstacle.matrix.T + np.asarray(obstacle.center)
            edges = [(i, k) for i in range(8) for k in range(i + 1, 8) if bin(i ^ k).count("1") == 1]
            for i, k in edges:
                ax.plot(*np.stack([corners[i], corners[k]]).T, color="0.45", lw=0.8)
            ax.text(*corners[-1], label, fontsize="x-small", color="0.3")
            continue
        ax.plot_wireframe(*pts.transpose(2, 0, 1), color="0.6", lw=0.3)
        ax.text(*pts.reshape(-1, 3).max(axis=0), label, fontsize="x-small", color="0.3")
    mount = environment.mount
    if mount is not None:
        n = np.asarray(mount.normal)
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        g = np.linspace(-extent, extent, 2)
        a, b = np.meshgrid(g, g)
        plane = np.asarray(mount.point) + a[..., None] * e1 + b[..., None] * e2
        ax.plot_surface(*plane.transpose(2, 0, 1), color="tan", alpha=0.15, linewidth=0)


def save_figure(fig, path) -> Path:
    """Write ``fig`` as PNG to ``path`` through a temporary file, then close it."""
    plt = pyplot()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        fig.savefig(tmp, dpi=100, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path


def goal_arrivals(robot, traj, goals=None) -> tuple[list[float], list[int]]:
    """When the trajectory arrives at each goal, and the goal's number (1..): every waypoint without
    ``goals``. With them, the waypoints whose tip is at the next goal, in order (within 1 mm or ten times
    its tolerance): the shapes a route around obstacles added between goals are waypoints too, not goals."""
    arrivals = [float(t) for t in traj.waypoint_times]
    if goals is None or len(goals) == len(arrivals):
        return arrivals, list(range(1, len(arrivals) + 1))
    times, numbers = [], []
    for t in arrivals:
        if len(numbers) == len(goals):
            break
        goal = goals[len(numbers)].target
        lengths = np.asarray(traj.state_at(t).section_lengths)
        tip = tip_position(robot, configs_from_section_lengths(robot, lengths))
        if np.linalg.norm(tip - np.asarray(goal.position)) <= max(1e-3, 10.0 * goal.position_tolerance):
            times.append(t)
            numbers.append(len(numbers) + 1)
    return times, numbers


def plot_trajectory(path, robot, traj, *, goals=None, snapshots: int = 10, environment=None) -> Path:
    """A PNG overview of a trajectory: setpoints, section lengths and velocities with their limits, backbones.

    Parameters
    ----------
    path : str or Path
    robot : Robot
    traj : Trajectory
    goals : sequence of Goal, optional
        The goals of the plan, numbered 1.. as in the command's table and marked at their arrival
        (:func:`goal_arrivals`; without them every waypoint is marked).
    snapshots : int
        Backbones drawn in 3-D.
    environment : Environment, optional
        Obstacles and mount plane to draw with the backbones.
    """
    plt = pyplot()
    n, N = robot.n_sections, robot.n_cables
    colors = cable_colors(n, N)
    fig = plt.figure(figsize=(15, 10), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(1.3, 1.0))
    ax_c = fig.add_subplot(grid[0, 0])
    ax_l = fig.add_subplot(grid[1, 0], sharex=ax_c)
    ax_v = fig.add_subplot(grid[2, 0], sharex=ax_c)
    ax_3d = fig.add_subplot(grid[:, 1], projection="3d")
    t = traj.t
    for j, section in enumerate(robot.sections):
        for i in range(N):
            label = f"{section.name} cable {i + 1}"
            ax_c.plot(t, traj.cable_lengths[:, j, i], color=colors[j][i], lw=1, label=label)
            ax_l.plot(t, traj.section_lengths[:, j, i], color=colors[j][i], lw=1, label=label)
            ax_v.plot(t, traj.cable_velocity[:, j, i], color=colors[j][i], lw=1, label=label)
        first = colors[j][0]
        for k, bound in enumerate((section.actuator_min, section.actuator_max)):
            if bound is not None:
                ax_c.axhline(
                    bound,
                    color=first,
                    ls="--",
                    lw=0.8,
                    label=f"{section.name} actuator travel limits" if k == 0 else None,
                )
        for k, bound in enumerate((section.length_min, section.length_max)):
            ax_l.axhline(
                bound, color=first, ls="--", lw=0.8, label=f"{section.name} section length limits" if k == 0 else None
            )
        vmax = float(np.max(traj.limits.velocity[j]))
        for k, bound in enumerate((-vmax, vmax)):
            ax_v.axhline(
                bound, color=first, ls="--", lw=0.8, label=f"{section.name} velocity limits" if k == 0 else None
            )
    ax_c.set_ylabel("cable setpoint at the actuator [m]")
    ax_c.set_title(f"{robot.name}: tangled cable setpoints")
    ax_l.set_ylabel("section length [m]")
    ax_l.set_title("untangled per-section lengths")
    ax_v.set_ylabel("setpoint velocity [m/s]")
    ax_v.set_xlabel("t [s]")
    ax_v.set_title("setpoint velocities")
    times, labels = goal_arrivals(robot, traj, goals)
    mark_goals((ax_c, ax_l, ax_v), times, labels)
    for ax in (ax_c, ax_l, ax_v):
        ax.grid(True, lw=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize="x-small")
    count = max(2, min(int(snapshots), traj.n_samples))
    index = np.unique(np.linspace(0, traj.n_samples - 1, count).round().astype(int))
    goal_points = None if goals is None else [g.target.position for g in goals]
    draw_backbones(fig, ax_3d, robot, traj.config[index], t[index], goal_points, None)
    ax_3d.plot(*traj.tip_position.T, color="k", lw=0.6, ls=":")
    draw_environment(ax_3d, environment, 0.5 * robot.reach)
    ax_3d.set_title("backbones (colour: time) and tip path (dotted)")
    return save_figure(fig, path)
