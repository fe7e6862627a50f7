"""Goals no shape clear of the environment can reach: the proof a reach answers at once, without a solve.

Every shape the planner returns clear of an environment passes the numpy check
(:func:`planner.clearance.clearances`), and the tip -- the centre of the trunk's end, the last point of
the last section (or of its connector) -- is one of the check's sample points. There:

* the mount plane: the lowest point of the trunk's cross-section (the disc of the trunk radius across the
  tangent) stays above the plane, and the disc's centre is at least as high as its lowest point; a tip
  pointing along the normal (straight down onto the plane) has its centre as low as its surface. So a clear
  tip's centre is never below the plane, and nothing more: the trunk radius is *not* kept there. (Where the
  base stands on the mount only the first trunk radius of arc is exempt, and no trunk is that short.)
* an obstacle: the signed distance of the tip from its surface is at least the trunk radius at the tip plus
  the obstacle's margin (its own, else the environment's).

Both signed distances are 1-Lipschitz, so a tip within the goal's position tolerance ``tol`` of the goal
keeps those bounds minus ``tol`` at the goal. A goal below the plane by more than ``tol``, or closer to an
obstacle's surface than the trunk radius plus the margin minus ``tol``, is reached by no clear shape: no
solve is needed to say so. The check's own allowance for the dip between its samples only tightens what a
clear shape must keep, and is not counted: the proof holds for the exact clearance too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.environment import Environment
from planner.nlp import shortest_trunk_length
from planner.robot import Robot

#: A goal is proved out of reach only when it is this much (m) beyond the bound, above rounding.
PROOF_SLACK = 1e-9


def _mm(value: float) -> str:
    return f"{value * 1e3:.1f} mm" if abs(value) >= 0.01 else f"{value * 1e3:.3g} mm"


@dataclass(frozen=True)
class TipExclusion:
    """Proof that no tip clear of an environment comes within a goal's position tolerance of it.

    Attributes
    ----------
    what : str
        ``"the mount plane"`` or the obstacle's label (:meth:`planner.Environment.label`).
    distance : float
        The goal's signed height above the mount plane, or its signed distance from the obstacle's surface
        (m; negative: below it, inside it).
    keep : float
        What every clear tip keeps (m): a height of 0 above the mount plane; from an obstacle's surface, the
        trunk radius at the tip plus the obstacle's margin.
    depth : float
        How far every clear tip is from the goal, at least (m): ``keep - distance``, more than ``tolerance``.
    tolerance : float
        The goal's position tolerance (m).
    trunk_radius, margin : float
        The trunk radius at the tip and the obstacle's margin (m); 0 for the mount plane.
    """

    what: str
    distance: float
    keep: float
    depth: float
    tolerance: float
    trunk_radius: float = 0.0
    margin: float = 0.0

    @property
    def message(self) -> str:
        """The proof, with its numbers."""
        tolerance = _mm(self.tolerance)
        if self.what == "the mount plane":
            return (
                f"proved: the goal is {_mm(-self.distance)} below the mount plane and the tip cannot go below it, "
                f"so no clear shape comes within the goal's tolerance of {tolerance}"
            )
        where = f"{_mm(-self.distance)} inside" if self.distance < 0 else f"{_mm(self.distance)} from the surface of"
        return (
            f"proved: the goal is {where} {self.what} and the tip must stay {_mm(self.keep)} from its surface "
            f"(the trunk radius at the tip, {_mm(self.trunk_radius)}, plus the margin, {_mm(self.margin)}), so "
            f"every clear tip is at least {_mm(self.depth)} from the goal (tolerance {tolerance})"
        )


def unreachable_tip(robot: Robot, environment: Environment, position, tolerance: float) -> TipExclusion | None:
    """Prove, without a solve, that no shape clear of ``environment`` puts its tip within ``tolerance`` of
    ``position``: the goal is under the mount plane, or inside an obstacle grown by the trunk radius at the
    tip and the obstacle's margin, by more than ``tolerance`` (see the module notes). Mount first, then the
    obstacles in order; the first proof found is returned.

    Parameters
    ----------
    robot : Robot
    environment : Environment
        What the shapes keep clear of.
    position : array_like, shape (3,)
        The goal's tip position (m, base frame).
    tolerance : float
        The goal's position tolerance (m), >= 0.

    Returns
    -------
    TipExclusion or None
        The proof, or ``None`` when none is found (the goal may still be out of reach for other reasons).
        Never a proof for a goal some clear shape reaches.
    """
    point = np.asarray(position, dtype=float)
    mount = environment.mount
    if mount is not None:
        height = float(mount.height(point))
        if -height > tolerance + PROOF_SLACK and _tip_is_checked(robot, environment):
            return TipExclusion("the mount plane", height, 0.0, -height, tolerance)
    radius = robot.sections[-1].outer_radius
    for i, obstacle in enumerate(environment.obstacles):
        distance = float(obstacle.distance(point))
        margin = environment.margin_of(obstacle)
        depth = radius + margin - distance
        if depth > tolerance + PROOF_SLACK:
            return TipExclusion(environment.label(i), distance, radius + margin, depth, tolerance, radius, margin)
    return None


def _tip_is_checked(robot: Robot, environment: Environment) -> bool:
    """The check keeps the tip above the mount: unless the base stands on the mount and some trunk could be
    shorter than the first section's trunk radius (the arc the check exempts there), which none is."""
    if abs(float(environment.mount.height(np.zeros(3)))) >= 1e-9:
        return True
    shortest = math.fsum(shortest_trunk_length(s) + s.connector for s in robot.sections)
    return shortest >= robot.sections[0].outer_radius
