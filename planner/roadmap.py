"""Routes around obstacles: a lazy probabilistic roadmap in section-length space.

A rest-to-rest leg of :func:`planner.plan_trajectory` is time-synchronised, so every actuator moves in the
same proportion and the leg is a straight segment in (tangled, hence also untangled) length space. A route
is a chain of such segments between collision-free shapes. :func:`clear_route` samples collision-free
shapes uniformly (:func:`planner.workspace.sample_workspace`, :func:`planner.environment.least_clearances`),
links each to its nearest neighbours in length space (lengths scaled by their ranges) and searches the
graph shortest first, checking a segment only when the search would use it (lazy PRM): shapes along it
every :data:`STEP` of the largest length change. The route is then planned as a trajectory by the caller
and checked again at every sample, which is the proof.
"""

from __future__ import annotations

import heapq
import itertools
import logging

import numpy as np

from planner.environment import Environment, least_clearances
from planner.kinematics import configs_from_section_lengths, section_lengths_from_configs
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


def clear_route(robot, environment: Environment, start: np.ndarray, goal: np.ndarray) -> list[np.ndarray] | None:
    """Interior shapes (section lengths, each (n_sections, N), m) of a collision-free chain of straight
    length-space segments from ``start`` to ``goal`` (an empty list: the direct segment is clear), or
    ``None`` when the roadmap finds none.

    Parameters
    ----------
    robot : Robot or RobotModel
    environment : Environment
    start, goal : ndarray, shape (n_sections, N)
        Section lengths of two collision-free shapes.
    """
    robot = as_robot(robot)
    sample = sample_workspace(robot, NODES, np.random.default_rng(SEED), progress=False)
    clear = least_clearances(robot, environment, sample.configs) >= 0.0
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
        path = _shortest(adjacency, distance, known, count)
        if path is None:
            log.info("roadmap of %d clear shapes: no route", count - 2)
            return None
        for a, b in itertools.pairwise(path):
            key = (min(a, b), max(a, b))
            if key not in known:
                known[key] = segment_clear(robot, environment, nodes[a], nodes[b])
            if not known[key]:
                break
        else:
            log.info("roadmap of %d clear shapes: a route through %d of them", count - 2, len(path) - 2)
            return [nodes[k] for k in path[1:-1]]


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
