"""Initial guesses of the grasp NLP, from the paper's analysis of a section's bend.

A table of feasible shapes is sampled once per planner with the frame at the base of every section. For a
goal the table shapes whose first wrapping section starts nearest a wrap start (on the wrap circle, tangent
to it) are taken; their wrapping sections are then replaced by the wrap itself: curvature ``1 / R`` about the
axis (the bend radius of the wrap), bending towards the axis (the centre of curvature of a section that
bends in direction phi lies at ``-(cos phi, sin phi) / kappa`` in its base frame), and the longest trunk
length the section's limits allow at that curvature and direction (``s_range``, eq. 14 corrected).

The grasp-mode seeds (:meth:`GraspSeeds.mode_seeds`) keep a given shape's proximal sections (the straight
pose, the start) and bend every wrapping section the same way, in the one direction towards the axis (a
planar wrap: snapping each section to its own maximal-curvature direction, as :func:`planner.grasp.grasp_mode`
does, turns the later sections out of the wrap's plane and into the object): at the wrap's curvature with
the longest trunk length allowed there, or, where that direction cannot reach the wrap's curvature, at the
tightest bend it allows (eq. 11, ``kappa_max(phi)``, at eq. 10's ``s_kappa_max(phi)``; the table seeds
instead take 0.95 of the wrap's curvature at any length). From these the NLP reaches the full wrap of the
tendon-3s test cylinder in one seed; from the table seeds it mostly settles on a partial one (~207 deg).

(Placing the wrap start exactly with the reach planner on the proximal sections, and fitting the wrap
circle before rewarding contact, were both tried: neither wrapped further on the test cylinders, and both
cost time.)
"""

from __future__ import annotations

import numpy as np

from planner.grasp._types import GraspGoal
from planner.kinematics import section_frames
from planner.limits import kappa_max_at, s_at_kappa_max, s_range
from planner.robot import Robot
from planner.sampling import random_feasible_configs

TABLE_SEED = 20060201


class GraspSeeds:
    """Feasible shapes with the base frame of every section, for grasp seeds."""

    def __init__(self, robot: Robot, size: int):
        self.robot = robot
        self.configs = random_feasible_configs(robot, size, np.random.default_rng(TABLE_SEED), max_rounds=50)
        self.frames = section_frames(robot, self.configs)  # (M, n + 1, 4, 4)

    def seeds(self, goal: GraspGoal, wrapping: tuple[int, ...], count: int) -> list[np.ndarray]:
        """Up to ``count`` configurations (n, 3) that start a wrap of ``goal`` with the sections ``wrapping``."""
        if count <= 0:
            return []
        return self._from_table(goal, wrapping, count)

    def mode_seeds(self, goal: GraspGoal, wrapping: tuple[int, ...], bases) -> list[np.ndarray]:
        """The configurations ``bases`` (each (n, 3)) with their wrapping sections in the grasp mode towards
        ``goal``'s axis (see the module docstring)."""
        return [self._wrapped(np.array(base, dtype=float), goal, wrapping, mode=True) for base in bases]

    # -- the table -----------------------------------------------------------

    def _from_table(self, goal: GraspGoal, wrapping, count: int) -> list[np.ndarray]:
        first = wrapping[0]
        base = self.frames[:, first]
        pos, tangent = base[:, :3, 3], base[:, :3, 2]
        a, c = np.asarray(goal.axis), np.asarray(goal.center)
        w = pos - c
        along = w @ a
        radial = w - along[:, None] * a
        dist = np.linalg.norm(radial, axis=1)
        r_wrap = goal.radius + self.robot.sections[first].outer_radius + goal.clearance
        unit = radial / np.maximum(dist, 1e-12)[:, None]
        score = ((dist - r_wrap) / r_wrap) ** 2 + (tangent @ a) ** 2 + np.sum(tangent * unit, axis=1) ** 2
        if goal.height is not None:
            score += (np.maximum(np.abs(along) - 0.5 * goal.height, 0.0) / goal.height) ** 2
        order = np.argsort(score)[:count]
        return [self._wrapped(np.array(self.configs[i]), goal, wrapping) for i in order]

    def _wrapped(self, config: np.ndarray, goal: GraspGoal, wrapping, mode: bool = False) -> np.ndarray:
        """``config`` with its wrapping sections bent round the axis from where the first one starts; with
        ``mode``, each in the maximal-curvature direction nearest that (the grasp mode)."""
        frame = section_frames(self.robot, config)[wrapping[0]]
        a = np.asarray(goal.axis)
        w = frame[:3, 3] - np.asarray(goal.center)
        outward = w - (w @ a) * a
        outward /= max(float(np.linalg.norm(outward)), 1e-12)
        inward = frame[:3, :3].T @ (-outward)  # towards the axis, in the first wrapping section's base frame
        phi = float(np.arctan2(-inward[1], -inward[0]))
        for j in wrapping:  # the no-twist frame carries the same direction along a planar wrap
            section = self.robot.sections[j]
            kappa = 1.0 / (goal.radius + section.outer_radius + goal.clearance)
            if mode:  # eq. (11) and (10) in this direction: the tightest bend, where the wrap's is out of reach
                lo, hi = s_range(section, kappa, phi)
                if not lo <= hi:
                    config[j] = [float(s_at_kappa_max(section, phi)), float(kappa_max_at(section, phi)), phi]
                    continue
            lo, hi = s_range(section, kappa, phi)
            if not lo <= hi:  # tighter than this section can bend in this direction: bend as far as it can
                kappa, lo, hi = 0.95 * kappa, section.length_min, section.length_max
            config[j] = [float(np.clip(hi, section.length_min, section.length_max * 1.5)), kappa, phi]
        return config
