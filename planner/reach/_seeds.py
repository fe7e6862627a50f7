"""Initial guesses of the reach planner: the start, then a seed table and a whole-trunk arc.

The first solve starts from the start configuration. If it does not reach the
goal, up to ``max_seeds`` more are tried: poses of a table of feasible
configurations sampled once per planner (lengths uniform in each section's box,
fixed seed) whose tips (and tangents) lie nearest the goal, and, second, a
"whole trunk" arc bent towards the goal's azimuth (the tip moves towards
``-(cos phi, sin phi)`` when a section bends in direction ``phi``). Seeds within
``spread`` of a seed already tried, or of a point a solve ended at, are skipped:
they lead back into a basin already explored.

A planner builds its :class:`SeedBank` once: the seed table and, when asked for, the reachability map
(:class:`planner.workspace.ReachabilityMap`), whose nearest sample seeds the one solve for the closest
shape of a goal it proves out of reach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.kinematics import tip_transform
from planner.nlp import ShapeVariables
from planner.reach._types import ReachOptions, TipGoal
from planner.sampling import random_feasible_configs
from planner.workspace import ReachabilityMap

TABLE_SEED = 20060101
POOL_SIZE = 64


@dataclass(frozen=True, eq=False)
class SeedTable:
    """Feasible poses in solver coordinates with their tip positions and tangents.

    Attributes
    ----------
    z : ndarray, shape (M, 3 n)
    tip, tangent : ndarray, shape (M, 3)
    tip_squared : ndarray, shape (M,)
        ``|tip|^2`` (m^2), for the nearest-pose search.
    """

    z: np.ndarray
    tip: np.ndarray
    tangent: np.ndarray
    tip_squared: np.ndarray

    @classmethod
    def sample(cls, v: ShapeVariables, size: int) -> SeedTable:
        """``size`` feasible poses drawn with a fixed seed (reproducible plans)."""
        n = v.robot.n_sections
        if size == 0:
            return cls(np.empty((0, 3 * n)), np.empty((0, 3)), np.empty((0, 3)), np.empty(0))
        config = random_feasible_configs(v.robot, size, np.random.default_rng(TABLE_SEED), max_rounds=50)
        T = tip_transform(v.robot, config)
        z = v.to_z(config)
        tip = T[:, :3, 3]
        return cls(z, tip, T[:, :3, 2], np.sum(tip * tip, axis=1))

    def nearest(self, goal: TipGoal, count: int, reach: float) -> list[np.ndarray]:
        """The ``count`` poses whose tip pose is nearest the goal, nearest first."""
        if not len(self.z) or count == 0:
            return []
        # |tip - p|^2 / L^2 + w |t - d|^2 up to terms equal for every pose (|p|^2; |t|^2 = |d|^2 = 1): one
        # matrix-vector product instead of a (M, 3) difference (a fifth of the time on 20000 poses)
        d = (self.tip_squared - 2.0 * (self.tip @ np.asarray(goal.position))) / reach**2
        if goal.direction is not None:
            d = d - 2.0 * goal.direction_weight * (self.tangent @ np.asarray(goal.direction))
        count = min(count, len(d))
        idx = np.argpartition(d, count - 1)[:count]
        idx = idx[np.argsort(d[idx])]
        return [self.z[i] for i in idx]


def arc_seed(v: ShapeVariables, goal: TipGoal) -> np.ndarray | None:
    """Every section on one circle through the base, tangent to z, through the goal (None on the axis)."""
    x, y, zg = goal.position
    r = math.hypot(x, y)
    if r < 1e-9 * v.robot.reach:
        return None
    kappa = 2.0 * r / (r * r + zg * zg)
    theta = math.atan2(2.0 * r * zg, zg * zg - r * r) % (2 * math.pi)
    phi = math.atan2(-y, -x)
    connectors = sum(sec.connector for sec in v.robot.sections)
    total = max(theta / kappa - connectors, 1e-9)
    mids = v.s_low + 0.5 * v.s_range
    s = np.clip(mids * total / mids.sum(), v.s_low, v.s_low + v.s_range)
    k = np.minimum(kappa, 0.9 * v.k_scale)
    config = np.stack([s, k, np.full_like(s, phi)], axis=-1)
    return v.to_z(config)


class Seeds:
    """The start (unless ``from_start`` is false: it was solved from already), then fallbacks that explore
    new ground (see the module docstring).

    Fallbacks come from a pool -- the seed-table poses nearest the goal, with the
    whole-trunk arc second -- taken in that order, skipping any within ``spread``
    (solver coordinates) of a seed already tried or of a point a solve ended at.
    When the pool runs dry the spread is halved.
    """

    def __init__(
        self,
        v: ShapeVariables,
        table: SeedTable,
        goal: TipGoal,
        start_z: np.ndarray,
        max_seeds: int,
        spread: float,
        *,
        from_start: bool = True,
    ):
        self._v = v
        self._table = table
        self._goal = goal
        self._first: np.ndarray | None = start_z if from_start else None
        self._left = max_seeds
        self._spread = spread
        self._visited: list[np.ndarray] = [] if from_start else [start_z]
        self._pool: list[np.ndarray] | None = None  # built on first use: most solves need no fallback

    def _fill_pool(self) -> list[np.ndarray]:
        pool = self._table.nearest(self._goal, POOL_SIZE, self._v.robot.reach)
        arc = arc_seed(self._v, self._goal)
        if arc is not None:
            pool.insert(min(1, len(pool)), arc)
        return pool

    def visit(self, z: np.ndarray) -> None:
        """Record a point a solve ended at."""
        self._visited.append(np.asarray(z, dtype=float))

    def next(self) -> np.ndarray | None:
        """The next initial guess, or ``None`` when the seeds are used up."""
        if self._first is not None:
            z, self._first = self._first, None
            self._visited.append(z)
            return z
        if self._left <= 0:
            return None
        if self._pool is None:
            self._pool = self._fill_pool()
        spread = self._spread
        if not self._pool:
            return None
        pool, visited = np.array(self._pool), np.array(self._visited)
        # distance of every pool seed to everything tried or reached so far, once per call
        if len(visited):
            nearest = np.sqrt(np.min(np.sum((pool[:, None, :] - visited[None, :, :]) ** 2, axis=-1), axis=1))
        else:
            nearest = np.full(len(pool), np.inf)
        while spread > 1e-3:
            far = np.flatnonzero(nearest >= spread)
            if far.size:
                z = self._pool.pop(int(far[0]))
                self._visited.append(z)
                self._left -= 1
                return z
            spread *= 0.5
        return None


@dataclass(frozen=True, eq=False)
class SeedBank:
    """What the solves of one planner seed from: its seed table and, optionally, its reachability map.

    Attributes
    ----------
    variables : ShapeVariables
    table : SeedTable
    reach_map : ReachabilityMap or None
        ``None`` unless the planner's ``reachability`` option is on.
    max_seeds : int
        Fallback seeds per search (the ``max_seeds`` option).
    spread : float
        The ``seed_spread`` option (solver coordinates).
    """

    variables: ShapeVariables
    table: SeedTable
    reach_map: ReachabilityMap | None
    max_seeds: int
    spread: float

    @classmethod
    def build(cls, robot, variables: ShapeVariables, options: ReachOptions) -> SeedBank:
        """The seed table of ``options.table_size`` poses, and the reachability map if ``options.reachability``."""
        table = SeedTable.sample(variables, options.table_size)
        reach_map = ReachabilityMap.build(robot) if options.reachability else None
        return cls(variables, table, reach_map, options.max_seeds, options.seed_spread)

    def seeds(self, goal: TipGoal, start_z: np.ndarray, *, from_start: bool = True) -> Seeds:
        """The initial guesses of one search for ``goal`` from ``start_z`` (see :class:`Seeds`)."""
        return Seeds(self.variables, self.table, goal, start_z, self.max_seeds, self.spread, from_start=from_start)

    def could_reach(self, point: np.ndarray) -> bool:
        """Whether the tip could reach ``point`` (m): within the reach, and not proved outside by the map."""
        if math.hypot(*point) > self.variables.robot.reach:
            return False
        return self.reach_map is None or not self.reach_map.check(point).outside

    def beyond_map(self, goal: TipGoal):
        """The map's verdict on ``goal`` when it proves the goal out of reach, else ``None`` (also without a
        map)."""
        if self.reach_map is None:
            return None
        verdict = self.reach_map.check(goal.position, tolerance=goal.position_tolerance)
        return verdict if verdict.outside else None
