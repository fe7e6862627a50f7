"""Is a tip position in the workspace? A certified "no", a witnessed "yes", and "probably" in between.

Certified outside (never wrong)
    Every tip is ``o_1 + R_1 v``: the end ``o_1`` of the first section's arc plus the rest of
    the robot, ``v``, seen from there. ``|v| <= c_1 + sum_{k>1} (chord_k + c_k)``, and a
    section's chord is at most the mean of its cable lengths (for tendon sections the chord of
    the backbone is shorter than the polygon through the guides, whose length is that mean),
    so ``|v| <= b = c_1 + sum_{k>1} (length_max_k + c_k)`` (the reach without section 1). Hence
    for any point p::

        distance(p, workspace) >= distance(p, arc ends of section 1) - b,

    and :class:`planner.workspace.ArcEndCover` bounds the first distance from below by
    construction (section 1's own limits only: a superset of its shapes in any feasible
    shape). The bound is at least ``|p| - reach`` (the reach sphere). A point is certified
    outside when the bound exceeds the goal tolerance: a goal that close could be solved.
Witnessed inside
    A sampled feasible shape (a fixed-seed :func:`planner.workspace.sample_workspace`) has its
    tip within the tolerance.
Probably inside
    Neither. The distance to the workspace lies between the two bounds; the nearest sampled
    shape is a good first guess for the reach NLP either way.

Measured against the reach planner (``bench/workspace.py``: 1000 points per multi-section model,
uniform in the ball of 1.2 times the reach, fixed seed; the planner with all its seeds is the truth):
"outside" was never wrong; it is given for 96-97 % of the points the planner cannot reach (90-92 %
of those within the reach sphere; the rest lie within a few centimetres of the workspace: the
certified bound lags the distance the planner finds by 12-35 mm at the median); 6-9 % of the points
called "probably inside" are unreachable. :data:`STATED_RATES` holds the claims the tests check.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass

import numpy as np

from planner.errors import InvalidInputError, check_int, check_number, check_vector3, readonly_array
from planner.robot import Robot, RobotModel, as_robot
from planner.workspace._cover import ArcEndCover
from planner.workspace._sampling import WorkspaceSample, sample_workspace

log = logging.getLogger(__name__)

#: Sampled shapes of a map (their tips are the "inside" witnesses and the nearest first guesses).
SAMPLES = 20000
#: Seed of the map's sample (reproducible answers).
SEED = 20061013
#: Default goal tolerance (m), as :class:`planner.TipGoal`'s ``position_tolerance``.
TOLERANCE = 1e-4
#: The claims against the reach planner, on points uniform in the ball of 1.2 times the reach of a shipped
#: multi-section model: no "outside" for a point it reaches (a proof, not a rate); at least ``coverage`` of the
#: points it cannot reach called "outside"; at most ``probably_inside_error`` of the "probably inside" points
#: unreachable. Measured: 0, 96-97 % and 6-9 % (the module notes).
STATED_RATES = {"false_outside": 0.0, "coverage": 0.9, "probably_inside_error": 0.1}


class Verdict(enum.StrEnum):
    """Answer of :meth:`ReachabilityMap.check` (compares equal to its string value).

    Attributes
    ----------
    OUTSIDE : "outside"
        Proved: no feasible shape puts the tip within the tolerance of the point.
    INSIDE : "inside"
        Witnessed: a sampled feasible shape puts the tip within the tolerance.
    PROBABLY_INSIDE : "probably_inside"
        Neither proof nor witness (see the module notes for how often such points are reachable).
    """

    OUTSIDE = "outside"
    INSIDE = "inside"
    PROBABLY_INSIDE = "probably_inside"


@dataclass(frozen=True, eq=False)
class Reachability:
    """Answer for one point. Arrays are read-only.

    Attributes
    ----------
    point : ndarray, shape (3,)
        The point (m, base frame).
    verdict : Verdict
    lower_bound : float
        Certified: ``distance(point, workspace) >= lower_bound`` (m); <= 0 proves nothing.
    upper_bound : float
        ``distance(point, workspace) <= upper_bound`` (m): the distance to the nearest sampled tip.
    nearest_config : ndarray, shape (n_sections, 3)
        The sampled feasible shape ``(s, kappa, phi)`` whose tip is nearest the point: a first guess for
        the reach NLP (for a point outside, for the closest feasible shape).
    nearest_tip : ndarray, shape (3,)
        Its tip (m).
    tolerance : float
        The tolerance the verdict used (m).
    """

    point: np.ndarray
    verdict: Verdict
    lower_bound: float
    upper_bound: float
    nearest_config: np.ndarray
    nearest_tip: np.ndarray
    tolerance: float

    @property
    def outside(self) -> bool:
        """True when the point is certified outside (never for a reachable point)."""
        return self.verdict == Verdict.OUTSIDE


@dataclass(frozen=True, eq=False)
class ReachabilityMap:
    """What the reachability test of one robot needs, built once (about 20 ms): :meth:`build`.

    Attributes
    ----------
    robot : Robot
    cover : ArcEndCover
        The certified cover of the first section's arc ends.
    distal_reach : float
        ``b``: the farthest the tip can be from the end of the first section's arc (m).
    sample : WorkspaceSample
        The sampled shapes (witnesses and first guesses).
    tip_columns : ndarray, shape (3, samples)
        The sampled tips, coordinate by coordinate (m): the nearest-tip search runs along contiguous rows.
    """

    robot: Robot
    cover: ArcEndCover
    distal_reach: float
    sample: WorkspaceSample
    tip_columns: np.ndarray

    @classmethod
    def build(cls, robot, *, samples: int = SAMPLES, seed: int = SEED) -> ReachabilityMap:
        """The map of ``robot`` (Robot or RobotModel) with ``samples`` sampled shapes (>= 1) drawn with ``seed``."""
        robot = as_robot(robot)
        samples = check_int(samples, "samples", low=1)
        seed = check_int(seed, "seed", low=0)
        first = robot.sections[0]
        distal = first.connector + sum(s.length_max + s.connector for s in robot.sections[1:])
        sample = sample_workspace(robot, samples, np.random.default_rng(seed), progress=False)
        columns = np.ascontiguousarray(sample.points.T)
        columns.setflags(write=False)
        return cls(robot, ArcEndCover.build(first), float(distal), sample, columns)

    def lower_bound(self, point) -> float:
        """Certified lower bound (m) of the distance from ``point`` (3,) to the workspace (<= 0: no proof)."""
        point = check_vector3(point, "point")
        return self.cover.distance_lower_bound(point) - self.distal_reach

    def check(self, point, *, tolerance: float = TOLERANCE) -> Reachability:
        """Is ``point`` (3,) (m, base frame) within ``tolerance`` (m, > 0) of a feasible tip?

        About 0.3 ms. ``OUTSIDE`` is a proof (the certified distance exceeds the tolerance),
        ``INSIDE`` a witness; see :class:`Verdict`.
        """
        point = check_vector3(point, "point")
        tolerance = check_number(tolerance, "tolerance", low=0.0, unit="m")
        if math.hypot(*point) > 1e3 * self.robot.reach:
            raise InvalidInputError(
                f"point: {math.hypot(*point):.4g} m from the base, over 1000 times the reach of {self.robot.name} "
                f"({self.robot.reach:.4g} m); give the point in metres in the base frame"
            )
        lower = self.cover.distance_lower_bound(point) - self.distal_reach
        x, y, z = self.tip_columns
        d2 = (x - point[0]) ** 2 + (y - point[1]) ** 2 + (z - point[2]) ** 2
        index = int(np.argmin(d2))
        upper = math.sqrt(float(d2[index]))
        if lower > tolerance:
            verdict = Verdict.OUTSIDE
        elif upper <= tolerance:
            verdict = Verdict.INSIDE
        else:
            verdict = Verdict.PROBABLY_INSIDE
        return Reachability(
            point=readonly_array(point),
            verdict=verdict,
            lower_bound=float(lower),
            upper_bound=upper,
            nearest_config=readonly_array(self.sample.configs[index]),
            nearest_tip=readonly_array(self.sample.points[index]),
            tolerance=tolerance,
        )


def reachability(robot, point, *, tolerance: float = TOLERANCE) -> Reachability:
    """Quick test whether ``point`` (3,) (m) is within ``tolerance`` of the workspace: see :class:`Verdict`.

    Parameters
    ----------
    robot : ReachabilityMap, Robot or RobotModel
        A map built once with :meth:`ReachabilityMap.build` (about 0.3 ms per call), or a robot
        (the map is built on every call, about 20 ms).
    point : array_like, shape (3,)
        Tip position (m), base frame.
    tolerance : float
        Goal tolerance (m), > 0: a point closer than this to a feasible tip counts as reachable.

    Returns
    -------
    Reachability
    """
    if isinstance(robot, ReachabilityMap):
        return robot.check(point, tolerance=tolerance)
    if not isinstance(robot, (Robot, RobotModel)):
        raise InvalidInputError(
            f"robot: expected a ReachabilityMap, planner.Robot or planner.RobotModel, got {type(robot).__name__}"
        )
    log.debug("building a reachability map for one call; build one with ReachabilityMap.build for many")
    return ReachabilityMap.build(robot).check(point, tolerance=tolerance)
