"""Benchmark: the environment check in closed form against the sampled check it replaced.

Run from the repository root::

    python bench/clearance.py [--models octarm air-octor] [--repeats 300] [--seed 0] [--goals 20]

For every model, in one run and on the same seeded random feasible shapes: one shape against the mount
only (:func:`planner.clearance.clearances`), one shape against the mount and 3 obstacles (a sphere, a
capsule and a box near the trunk), a teleop update's check of the way to its target
(:func:`planner.motion.first_collision` on 2 shapes, mount only), a batch of 1000 shapes against the
mount and the 3 obstacles, a 500-sample trajectory through :func:`planner.clearance.least_clearances`
and 200000 shapes through :func:`planner.clearance.clear_shapes` (both with the mount and the 3
obstacles). ``old`` is the sampled check as it was (the trunk every 2 mm,
:func:`planner.trunk.trunk_points`, less the old dip allowance; a coarse pass first for the many-shape
functions), kept below as the reference; ``new`` is the package's.
Reported: median and p99 per call (ms). Then :meth:`planner.ReachPlanner.solve` on ``--goals`` goals with
the default environment, the answer's check done the old way (patched in) and the new way.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from machine import machine_footer, start_run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
import planner.motion._planner as motion_module
import planner.reach._flow as reach_module
from planner import Box, Capsule, Environment, Sphere, TipGoal
from planner.clearance import check_points, clear_shapes, clearances, least_clearances
from planner.sampling import random_feasible_configs
from planner.trunk import trunk_points


def old_dip(robot, per_section):
    spacing = max(max(s.length_max, s.connector) for s in robot.sections) / (per_section - 1)
    kappa = float(np.max(robot.kappa_max))
    radius = max(s.outer_radius for s in robot.sections)
    return 1.5 * (kappa + radius * kappa**2) * spacing**2 / 8.0


def old_clearances(robot, environment, config, per_section=None):
    """The sampled check as it was (reference)."""
    per_section = per_section or check_points(robot)
    trunk = trunk_points(robot, config, per_section)
    dip = old_dip(robot, per_section)
    out = {}
    for i, obstacle in enumerate(environment.obstacles):
        gap = obstacle.distance(trunk.points) - trunk.radii - environment.margin_of(obstacle)
        out[environment.label(i)] = gap.min(axis=-1) - dip
    mount = environment.mount
    if mount is not None:
        n = np.asarray(mount.normal)
        across = np.sqrt(np.maximum(1.0 - (trunk.tangents @ n) ** 2, 0.0))
        lowest = mount.height(trunk.points) - trunk.radii * across
        if abs(float(mount.height([0.0, 0.0, 0.0]))) < 1e-9:
            lowest = np.where(trunk.arcs >= robot.sections[0].outer_radius, lowest, np.inf)
        out["mount"] = lowest.min(axis=-1) - dip
    return out


def old_environment_clearance(robot, environment, config, per_section=None):
    values = old_clearances(planner.robot.as_robot(robot), environment, np.asarray(config, dtype=float), per_section)
    return np.min(np.stack(list(values.values())), axis=0) if values else np.float64(np.inf)


def _coarse_points(robot):
    return max(3, math.ceil(max(max(s.length_max, s.connector) for s in robot.sections) / 0.025) + 1)


def old_least_clearances(robot, environment, configs):
    coarse = _coarse_points(robot)
    out = np.min(np.stack(list(old_clearances(robot, environment, configs, coarse).values())), axis=0)
    unsure = np.flatnonzero(out < 0.0)
    if unsure.size:
        out[unsure] = np.min(np.stack(list(old_clearances(robot, environment, configs[unsure]).values())), axis=0)
    return out


def old_clear_shapes(robot, environment, configs, chunk=8192):
    coarse_points = _coarse_points(robot)
    coarse_dip = old_dip(robot, coarse_points)
    out = np.ones(configs.shape[0], dtype=bool)
    for begin in range(0, configs.shape[0], chunk):
        part = configs[begin : begin + chunk]
        coarse = np.min(np.stack(list(old_clearances(robot, environment, part, coarse_points).values())), axis=0)
        inside = coarse + coarse_dip < 0.0
        unsure = np.flatnonzero((coarse < 0.0) & ~inside)
        clear = ~inside
        if unsure.size:
            fine = np.min(np.stack(list(old_clearances(robot, environment, part[unsure]).values())), axis=0)
            clear[unsure] = fine >= 0.0
        out[begin : begin + chunk] = clear
    return out


def obstacles_near(robot, config):
    """A sphere, a capsule and a box beside the trunk of ``config`` (about 2 cm off its backbone)."""
    points = trunk_points(robot, config, 5).points
    mid, tip = points[len(points) // 2], points[-1]
    side = np.cross(tip - mid, [0.0, 0.0, 1.0])
    side = side / (np.linalg.norm(side) + 1e-12)
    r = robot.sections[-1].outer_radius
    return (
        Sphere(mid + side * (0.05 + r), 0.02),
        Capsule(tip + side * (0.05 + r) - [0, 0, 0.05], tip + side * (0.05 + r) + [0, 0, 0.05], 0.015),
        Box(mid - side * (0.06 + r), (0.02, 0.02, 0.02)),
    )


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    t = np.array(times) * 1e3
    return np.median(t), np.percentile(t, 99)


def run(name, repeats, seed):
    robot = planner.load_robot(name)
    rng = np.random.default_rng(seed)
    mount = Environment()
    shapes = random_feasible_configs(robot, 1000, rng)
    one = shapes[0]
    env = Environment(obstacles_near(robot, one))
    ends = random_feasible_configs(robot, 2, rng)
    trajectory = ends[0] + np.linspace(0.0, 1.0, 500)[:, None, None] * (ends[1] - ends[0])
    many = random_feasible_configs(robot, 200_000, rng)
    few = max(3, repeats // 30)
    cases = [
        (
            "1 shape, mount only",
            repeats,
            lambda: old_clearances(robot, mount, one),
            lambda: clearances(robot, mount, one),
        ),
        (
            "1 shape, mount + 3 obstacles",
            repeats,
            lambda: old_clearances(robot, env, one),
            lambda: clearances(robot, env, one),
        ),
        (
            "1000 shapes, mount + 3",
            few,
            lambda: old_clearances(robot, env, shapes),
            lambda: clearances(robot, env, shapes),
        ),
        (
            "500-sample trajectory, least_clearances",
            few,
            lambda: old_least_clearances(robot, env, trajectory),
            lambda: least_clearances(robot, env, trajectory),
        ),
        (
            "200k shapes, clear_shapes",
            3,
            lambda: old_clear_shapes(robot, env, many),
            lambda: clear_shapes(robot, env, many),
        ),
    ]
    way = np.stack([shapes[1], shapes[2]])  # a teleop update checks the way to its target: 2 shapes
    cases.insert(
        2,
        (
            "teleop update's first_collision (2 shapes), mount only",
            repeats,
            None,
            lambda: motion_module.first_collision(robot, mount, way),
        ),
    )
    rows = []
    for label, count, old, new in cases:
        if old is None:  # the same call with the sampled check patched in
            motion_module.least_clearances, motion_module.clearances = old_least_clearances, old_clearances
            old_median, old_p99 = timed(new, count)
            motion_module.least_clearances, motion_module.clearances = least_clearances, clearances
            new_median, new_p99 = timed(new, count)
            rows.append(
                f"| {name} | {label} | {count} | {old_median:.3f} | {old_p99:.3f} | {new_median:.3f} | {new_p99:.3f} | "
                f"{old_median / new_median:.0f}x |"
            )
            continue
        old_median, old_p99 = timed(old, count)
        new_median, new_p99 = timed(new, count)
        rows.append(
            f"| {name} | {label} | {count} | {old_median:.3f} | {old_p99:.3f} | {new_median:.3f} | {new_p99:.3f} | "
            f"{old_median / new_median:.0f}x |"
        )
    return rows


def run_reach(name, goals, seed):
    robot = planner.load_robot(name)
    rng = np.random.default_rng(seed + 1)
    configs = random_feasible_configs(robot, 4 * goals, rng)
    configs = configs[least_clearances(robot, Environment(), configs) >= 0.0][:goals]
    targets = planner.tip_position(robot, configs)
    reach = planner.ReachPlanner(robot)
    reach.solve(TipGoal(targets[0]))  # build and warm the solvers
    rows = []
    for label, check in (("old", old_environment_clearance), ("new", planner.environment_clearance)):
        reach_module.environment_clearance = check
        times = []
        for target in targets:
            t0 = time.perf_counter()
            reach.solve(TipGoal(target))
            times.append(time.perf_counter() - t0)
        t = np.array(times) * 1e3
        rows.append(
            f"| {name} | ReachPlanner.solve, default environment, {label} check | {len(t)} | "
            f"{np.median(t):.3f} | {np.percentile(t, 99):.3f} |"
        )
    reach_module.environment_clearance = planner.environment_clearance
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["octarm", "air-octor"], help="models")
    parser.add_argument("--repeats", type=int, default=300, help="calls per single-shape case (default 300)")
    parser.add_argument("--goals", type=int, default=20, help="reach goals per model and check (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)
    started = start_run(argv)
    lines = [
        "| model | case | calls | old median [ms] | old p99 [ms] | new median [ms] | new p99 [ms] | speed-up |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    reach_lines = ["| model | case | goals | median [ms] | p99 [ms] |", "|---|---|---:|---:|---:|"]
    for name in args.models:
        lines += run(name, args.repeats, args.seed)
        if args.goals:
            reach_lines += run_reach(name, args.goals, args.seed)
    print(f"clearance benchmark: {args.repeats} single-shape calls, seed {args.seed}\n")
    print("\n".join(lines))
    if args.goals:
        print()
        print("\n".join(reach_lines))
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
