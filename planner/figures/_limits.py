"""The paper's configuration-space figures: Figs. 5 (length cube), 6 (kappa_max(phi)), 7 (kappa_max(s, phi)), 9 (s).

Every number drawn comes from :mod:`planner.limits` (and :func:`planner.config_from_lengths`);
the axes show degrees for directions, every returned series is in SI units.
"""

from __future__ import annotations

import math

import numpy as np

from planner.figures._common import (
    SIZE,
    Figure,
    check_points,
    check_section,
    check_three_cables,
    degrees,
    figure_result,
    reference_directions,
)
from planner.kinematics import config_from_lengths
from planner.limits import kappa_2max, kappa_max, kappa_max_at, kappa_max_at_s, s_at_kappa_max, s_range
from planner.model import Section
from planner.plots import pyplot, save_figure
from planner.workspace import workspace_boundary


def _cube_corners(section: Section) -> np.ndarray:
    """The 8 corners (8, 3) of the length cube (m), corner i having actuator j at l_max when bit j of i is set."""
    lo, hi = section.length_min, section.length_max
    return np.array([[hi if (i >> j) & 1 else lo for j in range(3)] for i in range(8)])


def fig5_length_cube(section: Section, path, *, n_t: int = 24, n_psi: int = 72) -> Figure:
    """Fig. 5: the length cube, the line l1 = l2 = l3, the kappa_max isosurface and the extreme corners.

    The isosurface of kappa through the three corners with one actuator at ``length_max`` (eq. 3) is a
    funnel: kappa is unchanged by scaling all lengths (``l' = c l``) and by turning them about the line
    ``l1 = l2 = l3`` (the paper's Appendix A), so it is the cone about that line, apex at the origin,
    through those corners. Inside the funnel (the rest of the cube) kappa is smaller.

    Series: ``corners`` (8, 3); ``kappa_max_corners``, ``kappa_2max_corners`` (3, 3) (m);
    ``kappa_corners`` (8,) (1/m, from :func:`planner.config_from_lengths`); ``edge_walk`` (7, 3), the six
    cube edges through the six extreme corners along which eq. (11) is reached; ``axis`` (2, 3), the
    line l1 = l2 = l3 across the cube; ``isosurface`` (n_t, n_psi, 3), points of the funnel (m);
    ``kappa_max`` (), eq. (3) (1/m).
    """
    section = check_three_cables(check_section(section), "fig5")
    n_t, n_psi = check_points(n_t, "n_t"), check_points(n_psi, "n_psi", low=3)
    corners = _cube_corners(section)
    ones = corners.sum(axis=1) - 3 * section.length_min  # (number at l_max) * span
    span = section.length_max - section.length_min
    count = np.rint(ones / span).astype(int)
    kappa_corners = config_from_lengths(section, corners)[:, 1]
    extreme1, extreme2 = corners[count == 1], corners[count == 2]
    # The edge walk: alternate one and two actuators at l_max, neighbours differing in one actuator.
    walk = [extreme1[0]]
    pool = [*extreme1[1:], *extreme2]
    while pool:
        j = next(i for i, c in enumerate(pool) if np.count_nonzero(c != walk[-1]) == 1)
        walk.append(pool.pop(j))
    walk.append(walk[0])
    # The funnel: the cone about (1, 1, 1) through the kappa_max corners.
    a = np.ones(3) / math.sqrt(3.0)
    e1 = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    e2 = np.cross(a, e1)
    c = extreme1[0]
    along = c @ a
    slope = np.linalg.norm(c - along * a) / along  # tan of the half angle
    t = along * np.linspace(0.85, 1.2, n_t)  # a band of the funnel about the corners it touches
    psi = np.linspace(0.0, 2.0 * math.pi, n_psi)
    ring = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2  # (n_psi, 3)
    funnel = t[:, None, None] * (a + slope * ring[None, :, :])
    axis_line = np.array([[section.length_min] * 3, [section.length_max] * 3])
    title = f"Fig. 5: length cube of {section.name or 'the section'} and the kappa_max isosurface"

    plt = pyplot()
    fig = plt.figure(figsize=SIZE, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    for i in range(8):  # cube edges
        for j in range(3):
            if not (i >> j) & 1:
                k = i | (1 << j)
                ax.plot(*np.stack([corners[i], corners[k]]).T, color="0.6", lw=0.8)
    ax.plot_surface(*funnel.transpose(2, 0, 1), color="tab:blue", alpha=0.15, lw=0)
    ax.plot_wireframe(
        *funnel.transpose(2, 0, 1), color="tab:blue", lw=0.3, alpha=0.5, rstride=4, cstride=6, axlim_clip=True
    )
    ax.plot(*axis_line.T, color="k", lw=3, label="l1 = l2 = l3 (kappa = 0)")
    ax.plot(*np.array(walk).T, color="tab:red", lw=1.5, label="edge walk of eq. (11)")
    ax.scatter(
        *extreme1.T, s=80, color="tab:red", marker="o", label=f"kappa_max = {kappa_max(section):.4g} 1/m (eq. 3)"
    )
    ax.scatter(
        *extreme2.T, s=80, color="tab:orange", marker="^", label=f"kappa_2max = {kappa_2max(section):.4g} 1/m (eq. 4)"
    )
    ax.plot([], [], color="tab:blue", alpha=0.4, lw=6, label="isosurface kappa = kappa_max")
    lo, hi = float(funnel.min()), float(funnel.max())
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(lo, hi)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.view_init(elev=18, azim=-35)
    ax.set_xlabel("l1 [m]")
    ax.set_ylabel("l2 [m]")
    ax.set_zlabel("l3 [m]")
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="upper left", fontsize="small")
    series = {
        "corners": corners,
        "kappa_corners": kappa_corners,
        "kappa_max_corners": extreme1,
        "kappa_2max_corners": extreme2,
        "edge_walk": np.array(walk),
        "axis": axis_line,
        "isosurface": funnel,
        "kappa_max": kappa_max(section),
    }
    return figure_result(save_figure(fig, path), "fig5", title, series)


def fig6_kappa_max(section: Section, path, *, n_phi: int = 721) -> Figure:
    """Fig. 6: kappa_max(phi) (eq. 11, dotted) and the curvature left when s is fixed (eq. 13).

    The fixed trunk lengths are those that reach kappa_max (eq. 10 at its direction, dashed) and
    kappa_2max (solid); away from their direction the reachable curvature drops sharply.

    Series: ``phi`` (n_phi,) (rad); ``kappa_max`` (n_phi,) (1/m); ``s_1``, ``s_2`` () (m);
    ``kappa_at_s_1``, ``kappa_at_s_2`` (n_phi,) (1/m), clipped at 0.
    """
    section = check_section(section)
    n_phi = check_points(n_phi, "n_phi")
    phi = np.linspace(0.0, 2.0 * math.pi, n_phi)
    first, second, _ = reference_directions(section)
    s_1, s_2 = float(s_at_kappa_max(section, first)), float(s_at_kappa_max(section, second))
    k_max = kappa_max_at(section, phi)
    k_1 = np.maximum(kappa_max_at_s(section, s_1, phi), 0.0)
    k_2 = np.maximum(kappa_max_at_s(section, s_2, phi), 0.0)
    title = f"Fig. 6: maximum curvature of {section.name or 'the section'} over the bending direction"

    plt = pyplot()
    fig, ax = plt.subplots(figsize=SIZE, layout="constrained")
    ax.plot(degrees(phi), k_max, ":", color="tab:red", lw=2, label="kappa_max(phi), s free (eq. 11)")
    ax.plot(degrees(phi), k_1, "--", color="tab:blue", label=f"s fixed at {s_1:.4f} m (kappa_max, eq. 13)")
    ax.plot(degrees(phi), k_2, "-", color="tab:green", label=f"s fixed at {s_2:.4f} m (kappa_2max, eq. 13)")
    ax.set_xlabel("bending direction phi [deg]")
    ax.set_ylabel("curvature kappa [1/m]")
    ax.set_xlim(0.0, 360.0)
    ax.set_xticks(np.arange(0, 361, 30))
    ax.set_ylim(bottom=0.0)
    ax.grid(True, lw=0.3)
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="lower right", fontsize="small")
    series = {"phi": phi, "kappa_max": k_max, "s_1": s_1, "s_2": s_2, "kappa_at_s_1": k_1, "kappa_at_s_2": k_2}
    return figure_result(save_figure(fig, path), "fig6", title, series)


def fig7_kappa_surface(section: Section, path, *, n_phi: int = 181, n_s: int = 121) -> Figure:
    """Fig. 7: the largest curvature kappa_max(s, phi) (eq. 13) as a surface over trunk length and direction.

    Series: ``phi`` (n_phi,) (rad); ``s`` (n_s,) (m); ``kappa`` (n_phi, n_s) (1/m;
    :func:`planner.workspace.workspace_boundary`'s ``kappa``).
    """
    section = check_section(section)
    boundary = workspace_boundary(
        section, check_points(n_phi, "n_phi"), check_points(n_s, "n_s"), phi_range=(0.0, 2.0 * math.pi)
    )
    title = f"Fig. 7: kappa_max(s, phi) of {section.name or 'the section'} (eq. 13)"
    P, S = np.meshgrid(degrees(boundary.phi), boundary.s, indexing="ij")

    plt = pyplot()
    fig = plt.figure(figsize=SIZE, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    surface = ax.plot_surface(P, S, boundary.kappa, cmap="viridis", lw=0, antialiased=True)
    fig.colorbar(surface, ax=ax, shrink=0.6, pad=0.1, label="kappa_max [1/m]")
    ax.set_xlabel("phi [deg]")
    ax.set_ylabel("s [m]")
    ax.set_zlabel("kappa [1/m]")
    ax.set_xticks(np.arange(0, 361, 60))
    ax.view_init(elev=25, azim=-60)
    ax.set_title(title, fontsize="medium")
    series = {"phi": boundary.phi, "s": boundary.s, "kappa": boundary.kappa}
    return figure_result(save_figure(fig, path), "fig7", title, series)


def fig9_s_range(section: Section, path, *, n_phi: int = 121, n_kappa: int = 61) -> Figure:
    """Fig. 9: the trunk lengths s_min and s_max of eq. (14) (corrected) over direction and curvature.

    Between the two surfaces every trunk length reaches the curvature in that direction; they meet at
    kappa_max(phi) (eq. 11), where only s_kappa_max(phi) (eq. 10) does; past it the range is empty. The
    curvature axis runs up to kappa_max(phi) in every direction, so that the surfaces end where they meet.

    Series: ``phi`` (n_phi,) (rad); ``kappa`` (n_phi, n_kappa) (1/m), ``kappa_max_at(phi)`` times
    0 .. 1; ``s_min``, ``s_max`` (n_phi, n_kappa) (m).
    """
    section = check_section(section)
    phi = np.linspace(0.0, 2.0 * math.pi, check_points(n_phi, "n_phi"))
    fraction = np.linspace(0.0, 1.0, check_points(n_kappa, "n_kappa"))
    kappa = kappa_max_at(section, phi)[:, None] * fraction[None, :]
    s_min, s_max = s_range(section, kappa, phi[:, None])
    title = f"Fig. 9: trunk lengths of {section.name or 'the section'} that reach kappa at phi (eq. 14)"
    P = np.broadcast_to(degrees(phi)[:, None], kappa.shape)

    plt = pyplot()
    fig = plt.figure(figsize=SIZE, layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(P, kappa, s_min, color="tab:blue", alpha=0.7, lw=0)
    ax.plot_surface(P, kappa, s_max, color="tab:orange", alpha=0.7, lw=0)
    ax.plot([], [], color="tab:blue", lw=6, label="s_min = l_min / (1 + kappa d f_min)")
    ax.plot([], [], color="tab:orange", lw=6, label="s_max = l_max / (1 + kappa d f_max)")
    ax.set_xlabel("phi [deg]")
    ax.set_ylabel("kappa [1/m]")
    ax.set_zlabel("s [m]")
    ax.set_xticks(np.arange(0, 361, 60))
    ax.view_init(elev=20, azim=-50)
    ax.set_title(title, fontsize="medium")
    ax.legend(loc="upper left", fontsize="small")
    series = {"phi": phi, "kappa": kappa, "s_min": s_min, "s_max": s_max}
    return figure_result(save_figure(fig, path), "fig9", title, series)
