"""The paper's figures (Jones & Walker 2006, Figs. 5-10) and views of any robot, drawn from the planner's functions.

Every function writes a PNG and returns a :class:`Figure`: its path, title and ``series``,
the arrays it drew in SI units (axes show directions in degrees), so that what is drawn can be
checked against what it claims to plot.

============  ====================================================================
``fig5``      :func:`fig5_length_cube`: the length cube, kappa isosurface, extreme corners
``fig6``      :func:`fig6_kappa_max`: kappa_max(phi) (eq. 11) and fixed-s curves (eq. 13)
``fig7``      :func:`fig7_kappa_surface`: kappa_max(s, phi) (eq. 13)
``fig8``      :func:`fig8_trunks`: the most bent trunks swept over one third of the directions
``fig9``      :func:`fig9_s_range`: s_min and s_max over phi and kappa (eq. 14, corrected)
``fig10``     :func:`fig10_workspace`: single-section workspace for two radii (eq. 13 -> 15)
``workspace`` :func:`workspace_view`: sampled tips of a multi-section robot and their envelope
``backbone``  :func:`backbone_view`: the backbone of one configuration
============  ====================================================================
"""

from planner.figures._common import Figure, reference_directions
from planner.figures._limits import fig5_length_cube, fig6_kappa_max, fig7_kappa_surface, fig9_s_range
from planner.figures._shapes import FIG10_RADIUS_RATIO, backbone_view, fig8_trunks, fig10_workspace
from planner.figures._workspace import workspace_view

#: The paper's figures, by name; each takes ``(section, path)``.
PAPER_FIGURES = {
    "fig5": fig5_length_cube,
    "fig6": fig6_kappa_max,
    "fig7": fig7_kappa_surface,
    "fig8": fig8_trunks,
    "fig9": fig9_s_range,
    "fig10": fig10_workspace,
}

__all__ = [
    "FIG10_RADIUS_RATIO",
    "PAPER_FIGURES",
    "Figure",
    "backbone_view",
    "fig5_length_cube",
    "fig6_kappa_max",
    "fig7_kappa_surface",
    "fig8_trunks",
    "fig9_s_range",
    "fig10_workspace",
    "reference_directions",
    "workspace_view",
]
