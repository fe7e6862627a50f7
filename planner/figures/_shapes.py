"""Figures of shapes: Fig. 8 (rotated maximal-curvature trunks), Fig. 10 (single-section workspace), backbones.

Positions are in the base frame with z along the unbent trunk (the paper draws its trunks hanging
down from the base); a trunk bent in direction phi moves its tip towards ``-(cos phi, sin phi)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planner.errors import InvalidInputError, check_number
from planner.feasibility import config_violations
from planner.figures._common import (
    Figure,
    check_points,
    check_section,
    figure_result,
    reference_directions,
    robot_of,
    single_section_model,
)
from planner.kinematics import backbone, check_config, section_frames
from planner.limits import kappa_max_at, kappa_max_at_s, s_at_kappa_max, theta_max_at
from planner.model import Section
from planner.plots import cable_colors, pyplot, save_figure, set_equal_3d
from planner.workspace import workspace_boundary

#: The paper's second trunk radius in Fig. 10, relative to the first (2.25 cm against 1 cm).
FIG10_RADIUS_RATIO = 2.25


def _sweep(section: Section, phi: np.ndarray, s: np.ndarray, kappa: np.ndarray, points: int) -> np.ndarray:
    """Backbones (n_phi, points, 3) of the arcs (s, kappa, phi) (m)."""
    config = np.stack(np.broadcast_arrays(s, kappa, phi), axis=-1)[:, None, :]
    return backbone(single_section_model(section), config, points_per_section=points)


def fig8_trunks(section: Section, path, *, n_phi: int = 61, points: int = 60) -> Figure:
    """Fig. 8: the surfaces swept by the most bent trunk over one third of the directions.

    (a) s and kappa from eqs. (10) and (11) at every phi: the tightest wrap in every direction;
    (b) s fixed at the length that reaches kappa_max (eq. 3), kappa from eq. (13); (c) s fixed at the
    length that reaches kappa_2max (eq. 4); (d) the three together. The trunk is drawn at a quarter of
    the sweep (the paper's phi = 60 deg in 30 .. 150 deg).

    Series: ``phi`` (n_phi,) (rad); for each of ``a``, ``b``, ``c``: ``<x>_s``, ``<x>_kappa`` (n_phi,)
    (m, 1/m) and ``<x>_backbone`` (n_phi, points, 3) (m); ``phi_drawn`` () (rad).
    """
    section = check_section(section)
    first, second, last = reference_directions(section)
    phi = np.linspace(first, last, check_points(n_phi, "n_phi"))
    points = check_points(points, "points")
    s_1, s_2 = float(s_at_kappa_max(section, first)), float(s_at_kappa_max(section, second))

    def fixed(s):
        return lambda p: (np.full_like(p, s), np.maximum(kappa_max_at_s(section, s, p), 0.0))

    cases = {
        "a": (lambda p: (s_at_kappa_max(section, p), kappa_max_at(section, p)), "s = s_kappa_max(phi), kappa_max(phi)"),
        "b": (fixed(s_1), f"s = {s_1:.4f} m (reaches kappa_max)"),
        "c": (fixed(s_2), f"s = {s_2:.4f} m (reaches kappa_2max)"),
    }
    colors = {"a": "tab:red", "b": "tab:blue", "c": "tab:green"}
    drawn = first + 0.25 * (last - first)
    sweep = f"phi = {math.degrees(first):.0f}..{math.degrees(last):.0f} deg"
    title = f"Fig. 8: {section.name or 'the section'} most bent over {sweep}"

    plt = pyplot()
    fig = plt.figure(figsize=(12.0, 10.0), layout="constrained")
    series = {"phi": phi, "phi_drawn": drawn}
    shapes = {}
    for key, (shape_at, _) in cases.items():
        s, kappa = shape_at(phi)
        shapes[key] = _sweep(section, phi, s, kappa, points)
        series.update({f"{key}_s": s, f"{key}_kappa": kappa, f"{key}_backbone": shapes[key]})
    everything = np.concatenate([x.reshape(-1, 3) for x in shapes.values()])
    panels = [("a", ["a"]), ("b", ["b"]), ("c", ["c"]), ("d", ["a", "b", "c"])]
    for number, (name, keys) in enumerate(panels):
        ax = fig.add_subplot(2, 2, number + 1, projection="3d")
        for key in keys:
            pts = shapes[key]
            ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color=colors[key], alpha=0.25, lw=0)
            at = np.array([drawn])
            one = _sweep(section, at, *cases[key][0](at), points)[0]
            ax.plot(*one.T, color=colors[key], lw=2.5, label=f"({key}) {cases[key][1]}")
        ax.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=20)
        set_equal_3d(ax, everything)
        ax.set_title(f"({name})", fontsize="medium")
        ax.legend(loc="upper left", fontsize="x-small")
    fig.suptitle(title)
    return figure_result(save_figure(fig, path), "fig8", title, series)


def fig10_workspace(section: Section, path, *, radii=None, n_phi: int = 61, n_s: int = 81) -> Figure:
    """Fig. 10: the workspace of one section for two trunk radii, over one third of the directions.

    Each surface is :func:`planner.workspace.workspace_boundary` (eq. 13 through eq. 15); the reachable
    tips lie between it and the segment of the z axis from ``length_min`` to ``length_max``. By default
    the section's own radius and 2.25 times it (the paper: d = 1 cm and 2.25 cm).

    Series: ``radii`` (2,) (m); for panel i in 0, 1: ``phi`` (n_phi,) (rad), ``s_<i>`` (n_s,) (m),
    ``kappa_<i>`` (n_phi, n_s) (1/m), ``points_<i>`` (n_phi, n_s, 3) (m), ``theta_max_<i>`` () (rad) at
    the first direction.
    """
    section = check_section(section)
    if radii is None:
        radii = (section.radius, FIG10_RADIUS_RATIO * section.radius)
    if not isinstance(radii, (tuple, list)) or len(radii) != 2:
        raise InvalidInputError(f"radii: expected two trunk radii in m, got {radii!r}")
    radii = tuple(check_number(r, f"radii[{i}]", low=0.0, unit="m") for i, r in enumerate(radii))
    first, _, last = reference_directions(section)
    title = f"Fig. 10: workspace of {section.name or 'the section'} for two radii"

    plt = pyplot()
    fig = plt.figure(figsize=(12.0, 6.0), layout="constrained")
    series = {"radii": radii}
    for i, radius in enumerate(radii):
        sec = dataclasses.replace(section, radius=radius)
        boundary = workspace_boundary(
            sec, check_points(n_phi, "n_phi"), check_points(n_s, "n_s"), phi_range=(first, last)
        )
        theta = float(theta_max_at(sec, first))
        series.update(
            {
                "phi": boundary.phi,
                f"s_{i}": boundary.s,
                f"kappa_{i}": boundary.kappa,
                f"points_{i}": boundary.points,
                f"theta_max_{i}": theta,
            }
        )
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        ax.plot_surface(boundary.x, boundary.y, boundary.z, color="tab:green", alpha=0.6, lw=0)
        ax.plot([0, 0], [0, 0], [section.length_min, section.length_max], color="k", lw=3, label="straight trunks")
        ax.plot([], [], color="tab:green", lw=6, alpha=0.6, label="boundary: kappa_max(s, phi) (eq. 13 -> 15)")
        finite = boundary.points[np.isfinite(boundary.points[..., 0])]
        set_equal_3d(ax, np.concatenate([finite, [[0.0, 0.0, 0.0]]]))
        ax.set_title(
            f"({'ab'[i]}) d = {radius:.4g} m: theta_max({math.degrees(first):.0f} deg) = {math.degrees(theta):.0f} deg",
            fontsize="medium",
        )
        ax.legend(loc="upper left", fontsize="x-small")
    fig.suptitle(title)
    return figure_result(save_figure(fig, path), "fig10", title, series)


def backbone_view(robot, config, path, *, points: int = 40) -> Figure:
    """A backbone view of one configuration: every section in its colour, the frames after each section.

    Series: ``config`` (n_sections, 3); ``backbone`` (P, 3) (m), from :func:`planner.backbone`;
    ``frames`` (n_sections + 1, 4, 4), from :func:`planner.section_frames`; ``tip`` (3,) (m).
    """
    robot = robot_of(robot)
    config = check_config(config, robot.n_sections)
    if config.ndim != 2:
        raise InvalidInputError(f"config: expected one configuration ({robot.n_sections}, 3), got {config.shape}")
    points = check_points(points, "points")
    pts = backbone(robot, config, points_per_section=points)
    frames = section_frames(robot, config)
    problems = config_violations(robot, config)
    state = "inside every limit" if not problems else f"OUTSIDE THE LIMITS: {problems[0]}"
    title = f"{robot.name}: backbone, {state}"

    plt = pyplot()
    fig = plt.figure(figsize=(8.0, 8.0), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    colors = [row[0] for row in cable_colors(robot.n_sections, 1)]
    start = 0
    for j, section in enumerate(robot.sections):
        piece = pts[start : start + points]
        s, kappa, phi = config[j]
        label = f"{section.name or j + 1}: s {s:.4f} m, kappa {kappa:.3f} 1/m, phi {math.degrees(phi):.1f} deg"
        ax.plot(*piece.T, color=colors[j], lw=3, label=label)
        start += points
        if section.connector:
            ax.plot(*np.stack([piece[-1], pts[start]]).T, color="0.3", lw=5, label=None)
            start += 1
    arrow = 0.1 * robot.reach
    origins, tangents = frames[:, :3, 3], frames[:, :3, 2]
    ax.quiver(*origins.T, *(arrow * tangents).T, color="k", lw=1, label="tangent at the base and after each section")
    ax.scatter([0.0], [0.0], [0.0], color="k", marker="s", s=30, label="base")
    set_equal_3d(ax, np.concatenate([pts, origins + arrow * tangents]))
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="upper left", fontsize="x-small")
    series = {"config": config, "backbone": pts, "frames": frames, "tip": frames[-1, :3, 3]}
    return figure_result(save_figure(fig, path), "backbone", title, series)
