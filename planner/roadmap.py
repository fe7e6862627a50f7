"""Routes around obstacles: a lazy probabilistic roadmap in section-length space.

A rest-to-rest leg of :func:`planner.plan_trajectory` is time-synchronised, so every actuator moves in the
same proportion and the leg is a straight segment in (tangled, hence also untangled) length space. A route
is a chain of such segments between collision-free shapes. :func:`clear_route` samples collision-free
shapes uniformly (:func:`planner.workspace.sample_workspace`, :func:`planner.clearance.least_clearances`),
links each to its nearest neighbours in length space (lengths scaled by their ranges) and searches the
graph shortest first, checking a segment only when the search would use it (lazy PRM): shapes along it
every :data:`STEP` of the largest length change. The route is then planned as a trajectory by the caller
and checked again at every sample, which is the proof. With a deadline the search is abandoned between its
steps (blocks of :data:`CHUNK` roadmap shapes checked, segment checks, graph searches).
"""

from __future__ import annotations

import heapq
import itertools
import logging
from dataclasses import dataclass

import numpy as np

from planner.clearance import least_clearances
from planner.deadlines import check_deadline, passed
from planner.environment import Environment
from planner.kinematics import configs_from_section_lengths, section_lengths_from_configs
from planner.reach import ReachStatus
from planner.robot import Robot, as_robot
from planner.workspace import sample_workspace

log = logging.getLogger(__name__)

#: Roadmap nodes sampled (before those that collide are dropped), and neighbours linked per node.
NODES = 600
NEIGHBOURS = 10
#: Largest change of any section length (m) between the shapes checked along a segment.
STEP = 0.002
#: Seed of the roadmap's sample (reproducible routes).
SEED = 20061212
#: Roadmap shapes checked against the environment between two looks at the deadline.
CHUNK = 8


@dataclass(frozen=True, eq=False)
class Route:
    """Outcome of :func:`clear_route`.

    Attributes
    ----------
    status : ReachStatus
        ``"solved"``: ``shapes`` is a route; ``"failed"``: the roadmap has none; ``"timeout"``: abandoned,
        the deadline passed before the search ended.
    shapes : tuple of ndarray, each shape (n_sections, N)
        Section lengths (m) of the route's interior shapes, in order; empty when the direct segment is
        clear (and unless solved).
    """

    status: ReachStatus
    shapes: tuple = ()


def _scaled(robot: Robot, lengths: np.ndarray) -> np.ndarray:
    ranges = (robot.length_max - robot.length_min)[:, None]
    return (np.asarray(lengths) / ranges).reshape(len(lengths), -1)


def segment_clear(robot: Robot, environment: Environment, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the straight segment between section lengths ``a`` and ``b`` (n_sections, N) keeps clear,
    checked every :data:`STEP` of the largest length change."""
    steps = max(2, int(np.ceil(np.max(np.abs(b - a)) / STEP)) + 1)
    u = np.linspace(0.0, 1.0, steps)[:, None, None]
    configs = configs_from_section_lengths(robot, a + u * (b - a))
    return bool(np.all(least_clearances(robot, environment, configs) >= 0.0))


def clear_route(
    robot, environment: Environment, start: np.ndarray, goal: np.ndarray, *, deadline: float | None = None
) -> Route:
    """A collision-free chain of straight length-space segments from ``start`` to ``goal``.

    Parameters
    ----------
    robot : Robot or RobotModel
    environment : Environment
    start, goal : ndarray, shape (n_sections, N)
        Section lengths (m) of two collision-free shapes.
    deadline : float, optional
        An instant on :func:`time.monotonic` (s) at which the search is abandoned (``"timeout"``).

    Returns
    -------
    Route
        ``"solved"`` with the route's interior shapes (none: the direct segment is clear), ``"failed"`` when
        the roadmap finds none, ``"timeout"``.
    """
    robot = as_robot(robot)
    deadline = check_deadline(deadline)
    abandoned = Route(ReachStatus.TIMEOUT)
    if passed(deadline):
        return abandoned
    sample = sample_workspace(robot, NODES, np.random.default_rng(SEED), progress=False)
    clear = np.zeros(len(sample.configs), dtype=bool)
    for first in range(0, len(clear), CHUNK):
        if passed(deadline):
            return abandoned
        clear[first : first + CHUNK] = least_clearances(robot, environment, sample.configs[first : first + CHUNK]) >= 0
    nodes = [np.asarray(start, dtype=float), np.asarray(goal, dtype=float)]
    nodes += list(section_lengths_from_configs(robot, sample.configs[clear]))
    scaled = _scaled(robot, np.stack(nodes))
    count = len(nodes)
    distance = np.linalg.norm(scaled[:, None, :] - scaled[None, :, :], axis=-1)
    np.fill_diagonal(distance, np.inf)
    neighbours = np.argsort(distance, axis=1)[:, :NEIGHBOURS]
    adjacency = [set(row) for row in neighbours.tolist()]
    for i, row in enumerate(neighbours.tolist()):
        for j in row:
            adjacency[j].add(i)
    adjacency[0].add(1)  # try the direct segment too
    adjacency[1].add(0)
    known: dict[tuple[int, int], bool] = {}
    while True:
        if passed(deadline):
            return abandoned
        path = _shortest(adjacency, distance, known, count)
        if path is None:
            log.info("roadmap of %d clear shapes: no route", count - 2)
            return Route(ReachStatus.FAILED)
        for a, b in itertools.pairwise(path):
            key = (min(a, b), max(a, b))
            if key not in known:
                if passed(deadline):
                    return abandoned
                known[key] = segment_clear(robot, environment, nodes[a], nodes[b])
            if not known[key]:
                break
        else:
            log.info("roadmap of %d clear shapes: a route through %d of them", count - 2, len(path) - 2)
            return Route(ReachStatus.SOLVED, tuple(nodes[k] for k in path[1:-1]))


def _shortest(adjacency, distance, known, count):
    """Dijkstra from node 0 to node 1 over edges not known to collide."""
    best = np.full(count, np.inf)
    best[0] = 0.0
    previous = np.full(count, -1)
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if i == 1:
            path = [1]
            while path[-1] != 0:
                path.append(int(previous[path[-1]]))
            return path[::-1]
        if d > best[i]:
            continue
        for j in adjacency[i]:
            if known.get((min(i, j), max(i, j))) is False:
                continue
            nd = d + distance[i, j] if np.isfinite(distance[i, j]) else d
            if nd < best[j]:
                best[j], previous[j] = nd, i
                heapq.heappush(heap, (nd, j))
    return None
