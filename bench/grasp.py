"""Benchmark: whole-arm grasp planning on random graspable cylinders, against a single-start baseline.

Run from the repository root::

    python bench/grasp.py [--cylinders 30] [--models octarm air-octor tendon-3s tendon-4c] [--seed 0]

Each cylinder is built from a known wrapping shape: a random feasible configuration whose wrapping
sections (all but the first) are given one curvature (50-95 % of the smallest kappa_max) and one bending
direction, each with a trunk length inside its ``s_range``; the cylinder's axis runs across the bending
plane through the centre of curvature of the first wrapping section or up to half a bend radius beyond it
(a tapered trunk's thicker junction would otherwise keep its thinner sections off the surface), with the
largest radius the shape clears by 2 mm; of these the one with the largest known wrap
(:func:`planner.grasp.wrap_angle_of`) is kept, if it wraps at least 20 deg and the trunk can lie on it.
Three planners solve each
cylinder from the straight mid-length pose:

* ``ours`` -- :class:`planner.GraspPlanner` with its defaults (every run of wrapping sections, several
  seeds, the trunk kept clear of itself, the approach planned);
* ``ours, 300 iterations (before)`` -- the same with IPOPT allowed 300 iterations per solve (``max_iter=300``),
  as it was before the default became 100;
* ``one-start`` -- the same NLP from the start pose alone (``max_seeds=1``), what a first formulation
  would do.

Reported per model: how many cylinders were grasped / partial / infeasible / failed, how often the wrap is at
least the known shape's (within 1 deg), the median wrap, how often an approach trajectory was found, and
the wall-clock time per solve (median and p99; the approach included). Timings depend on the machine and
its load: quote the command and the load average with the numbers.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from machine import machine_footer, start_run
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner.grasp import GraspGoal, GraspPlanner, clearance_of, wrap_angle_of
from planner.sampling import random_feasible_configs

MODELS = ("octarm", "air-octor", "tendon-3s", "tendon-4c")
CLEARANCE = 0.002


def known_wrap(robot, rng):
    """(cylinder, its known wrap angle) from a random in-plane wrapping shape, or None."""
    wrapping = tuple(range(1, robot.n_sections))
    config = random_feasible_configs(robot, 1, rng)[0]
    kappa = rng.uniform(0.5, 0.95) * min(planner.kappa_max(robot.sections[j]) for j in wrapping)
    phi = rng.uniform(-np.pi, np.pi)
    for j in wrapping:
        lo, hi = planner.s_range(robot.sections[j], kappa, phi)
        if lo > hi:
            return None
        config[j] = [rng.uniform(lo, hi), kappa, phi]
    if not planner.configs_feasible(robot, config[None])[0]:
        return None
    base = planner.section_frames(robot, config)[wrapping[0]]
    inward = base[:3, :3] @ -np.array([np.cos(phi), np.sin(phi), 0.0])
    axis = base[:3, :3] @ [np.sin(phi), -np.cos(phi), 0.0]
    best = None
    for offset in np.linspace(0.0, 0.5 / kappa, 11):  # off the centre for a tapered trunk's thinner tip
        centre = base[:3, 3] + (1.0 / kappa + offset) * inward
        radius = 1e-3 + clearance_of(robot, config, GraspGoal(centre, axis, 1e-3)) - CLEARANCE
        if radius < 0.005:
            continue
        goal = GraspGoal(centre, axis, radius)
        if 1.0 / (radius + min(robot.sections[j].outer_radius for j in wrapping) + CLEARANCE) > min(
            planner.kappa_max(robot.sections[j]) for j in wrapping
        ):
            continue  # too thin to lie on
        wrap = wrap_angle_of(robot, config, goal)
        if best is None or wrap > best[1]:
            best = (goal, wrap)
    return best if best is not None and best[1] >= math.radians(20) else None


def percentile(values, q):
    return float(np.percentile(values, q)) if len(values) else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cylinders", type=int, default=30, help="cylinders per model (default: 30)")
    parser.add_argument("--models", nargs="+", default=list(MODELS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    started = start_run(argv)
    print(f"command: python bench/grasp.py --cylinders {args.cylinders} --seed {args.seed}\n")
    print(
        "| model | planner | grasped / partial / infeasible / failed | wrap >= known | median wrap (deg) "
        "| approach found "
        "| median time (s) | p99 time (s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in args.models:
        robot = planner.load_robot(name)
        rng = np.random.default_rng(args.seed)
        cases, tries = [], 0
        while len(cases) < args.cylinders:
            tries += 1
            if tries > 1000 * args.cylinders:
                raise SystemExit(f"{name}: found only {len(cases)} graspable cylinders in {tries} tries")
            case = known_wrap(robot, rng)
            if case is not None:
                cases.append(case)
        planners = (
            ("ours", GraspPlanner(robot)),
            ("ours, 300 iterations (before)", GraspPlanner(robot, max_iter=300)),
            ("one-start", GraspPlanner(robot, max_seeds=1)),
        )
        for label, grasp in planners:
            times, wraps, better, approaches = [], [], 0, 0
            counts = dict.fromkeys(("grasped", "partial", "infeasible", "failed"), 0)
            for goal, known in tqdm(cases, desc=f"{name} {label}", file=sys.stderr, disable=None):
                t0 = time.perf_counter()
                result = grasp.solve(goal)
                times.append(time.perf_counter() - t0)
                counts[str(result.status)] += 1
                wraps.append(math.degrees(result.wrap_angle))
                better += result.wrap_angle >= known - math.radians(1.0)
                approaches += result.approach is not None
            print(
                f"| {name} | {label} | {counts['grasped']} / {counts['partial']} / {counts['infeasible']} "
                f"/ {counts['failed']} "
                f"| {better}/{len(cases)} | {np.median(wraps):.0f} | {approaches}/{len(cases)} "
                f"| {np.median(times):.2f} | {percentile(times, 99):.2f} |"
            )
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
