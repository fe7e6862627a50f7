"""Numpy verification of solver answers: the solver's word is never taken."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.arcs import lengths_through
from planner.clearance.single import pieces_from_rows, tip_from_pieces
from planner.feasibility import limit_report
from planner.kinematics import tip_transform
from planner.reach._types import TipGoal
from planner.robot import Robot
from planner.tangle import through_lengths

# A converged answer between these many tolerances from the goal is polished.
POLISH_WITHIN = 20.0
POLISH_ABOVE = 0.1


@dataclass(frozen=True, eq=False)
class Candidate:
    """A configuration checked with the numpy kinematics against every limit, and its goal errors.

    Attributes
    ----------
    config : ndarray, shape (n, 3)
    section_lengths, cable_lengths : ndarray, shape (n, N)
    tip_position, tip_direction : ndarray, shape (3,)
    position_error : float
        m.
    direction_error : float or None
        rad.
    cost : float
        The scaled tip-pose error (the NLP's objective without the least-motion term).
    reached : bool
        Within the goal's tolerances.
    converged : bool
        The solve that produced it converged.
    clearance : float
        Least clearance from the environment it was checked against (m).
    solver : str
        ``"fast"``, ``"ipopt"`` or ``"start"``: what produced it.
    """

    config: np.ndarray
    section_lengths: np.ndarray
    cable_lengths: np.ndarray
    tip_position: np.ndarray
    tip_direction: np.ndarray
    position_error: float
    direction_error: float | None
    cost: float
    reached: bool
    converged: bool
    clearance: float = float("inf")
    solver: str = "start"

    @property
    def clear(self) -> bool:
        """Clear of the environment it was checked against (``clearance`` >= 0)."""
        return self.clearance >= 0.0

    @property
    def done(self) -> bool:
        """Reaches the goal and keeps clear: nothing better is needed."""
        return self.reached and self.clear

    @classmethod
    def evaluate(cls, robot: Robot, config, goal: TipGoal, converged: bool) -> Candidate | None:
        """Check ``config`` (n, 3), a solver's answer in canonical form, with the numpy kinematics (the tip in
        plain ``math``); ``None`` if it is not finite or breaks any limit.

        Strict (no slack): the solver's margin keeps its answers strictly inside, so
        anything on or beyond a limit goes to the repair.
        """
        rows = config.tolist()
        if not all(math.isfinite(value) for row in rows for value in row):
            return None  # (the limit report's comparisons would pass NaN)
        found = lengths_and_cables(robot, config)
        if found is None or not limit_report(robot, *found, tolerance=0.0).ok:
            return None
        point, tangent = tip_from_pieces(pieces_from_rows(robot, rows))
        return cls.checked(robot, config, *found, goal, converged, (point, tangent))

    @classmethod
    def checked(cls, robot: Robot, config, lengths, cables, goal: TipGoal, converged: bool, tip=None) -> Candidate:
        """Candidate from a configuration whose limits have been checked already (``tip``: its tip position
        and tangent, when known)."""
        if tip is None:
            T = tip_transform(robot, config)
            tip = (T[:3, 3], T[:3, 2])
        tip, tangent = np.asarray(tip[0], dtype=float), np.asarray(tip[1], dtype=float)
        p, u = tip.tolist(), tangent.tolist()  # (plain math on three numbers)
        position_error = math.dist(p, goal.position)
        cost = (position_error / robot.reach) ** 2
        direction_error = None
        reached = position_error <= goal.position_tolerance
        if goal.direction is not None:
            d = goal.direction
            cross = (u[1] * d[2] - u[2] * d[1], u[2] * d[0] - u[0] * d[2], u[0] * d[1] - u[1] * d[0])
            direction_error = math.atan2(math.hypot(*cross), u[0] * d[0] + u[1] * d[1] + u[2] * d[2])
            cost += goal.direction_weight * ((u[0] - d[0]) ** 2 + (u[1] - d[1]) ** 2 + (u[2] - d[2]) ** 2)
            reached = reached and direction_error <= goal.direction_tolerance
        return cls(config, lengths, cables, tip, tangent, position_error, direction_error, cost, reached, converged)

    def worth_polishing(self, goal: TipGoal) -> bool:
        """Within 20 tolerances of the goal but not within a tenth of one (typically: near a limit)."""
        errors = [(self.position_error, goal.position_tolerance)]
        if goal.direction is not None:
            errors.append((self.direction_error, goal.direction_tolerance))
        near = all(e <= POLISH_WITHIN * tol for e, tol in errors)
        coarse = any(e > POLISH_ABOVE * tol for e, tol in errors)
        return near and coarse

    def better_than(self, other: Candidate | None) -> bool:
        """Clear beats colliding; then reaching the goal beats not reaching it; then lower cost; then convergence."""
        if other is None:
            return True
        mine = (not self.clear, not self.reached, self.cost, not self.converged)
        return mine < (not other.clear, not other.reached, other.cost, not other.converged)


def lengths_and_cables(robot: Robot, config: np.ndarray):
    """Section lengths and tangled cable lengths (n, N) of one finite configuration (n, 3), straight from the
    numpy cores of the length formula (the public functions' validation is for outside input; one pass
    instead of lengths, then arcs again from the lengths for the tangle). ``None`` where the formula's
    domain ends: a tendon section bent more than 90 deg between guides."""
    own = np.empty((robot.n_sections, robot.n_cables))
    for j, sec in enumerate(robot.sections):
        s, kappa, phi = config[j, 0], config[j, 1], config[j, 2]
        if sec.is_tendon and kappa * s > np.pi * sec.guides:
            return None
        own[j] = lengths_through(sec, s, kappa, phi, sec.cos_psi, sec.sin_psi)
    cables = own.copy()
    for table in robot.through:
        s, kappa, phi = config[table.index]
        cables[table.index + 1 :] += through_lengths(table, s, kappa, phi)
    return own, cables
