"""Benchmark: reach solves and motion plans with no environment, the mount plane only, 5 and 20 obstacles.

Run from the repository root::

    python bench/environment.py [--goals 200] [--models air-octor tendon-3s] [--seed 0]

For every model and environment size, ``--goals`` goals are drawn as the tips of random feasible shapes
that keep clear of that environment (so every goal is reachable), in ``--goals / 20`` seeded random
environments of spheres, capsules and boxes placed in the workspace. Each goal is solved by one
:class:`planner.ReachPlanner` from the straight start, side by side in one run: no environment at all
(the baseline: what the planner did before it knew about surroundings), the base plane as mount, and the
mount with 5 and 20 obstacles. Reported: solved share, median and p99 solve time, and for a tenth of the
goals a whole :meth:`planner.MotionPlanner.plan` (reach + trajectory + the check of every sample, routes
around obstacles included) with its median and p99 and how many needed a route. Every answer is checked
with :func:`planner.environment_clearance`; a clearance below zero would be a bug and is counted. The
solvers for each obstacle-slot size are built before the timing (once per planner, about 0.5-2 s).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from machine import machine_footer, start_run
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner import Box, Capsule, Environment, ReachStatus, Sphere, TipGoal
from planner.sampling import random_feasible_configs

SIZES = ("none", "mount", 5, 20)


def random_obstacle(rng, robot):
    """A sphere, capsule or box in the workspace, clear of the base (as the tests draw them)."""
    while True:
        center = rng.uniform(-0.6, 0.6, 3) * robot.reach
        center[2] = abs(center[2]) + 0.1 * robot.reach
        size = rng.uniform(0.03, 0.1) * robot.reach
        kind = rng.integers(3)
        if kind == 0:
            obstacle = Sphere(center, size)
        elif kind == 1:
            axis = rng.normal(size=3)
            axis *= 0.5 * rng.uniform(0.1, 0.4) * robot.reach / np.linalg.norm(axis)
            obstacle = Capsule(center - axis, center + axis, 0.5 * size)
        else:
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            obstacle = Box(center, rng.uniform(0.3, 1.0, 3) * size, rotation=q * np.sign(np.linalg.det(q)))
        if float(obstacle.distance(np.zeros(3))) > 0.25 * robot.reach:
            return obstacle


def environment_of(size, rng, robot) -> Environment:
    if size == "none":
        return Environment.none()
    if size == "mount":
        return Environment()
    return Environment([random_obstacle(rng, robot) for _ in range(size)])


def clear_goals(robot, env, count, rng) -> list[np.ndarray]:
    """Tips of random feasible shapes clear of ``env`` (reachable goals)."""
    configs = random_feasible_configs(robot, 20 * count, rng)
    clear = planner.clearance.least_clearances(robot, env, configs) >= 0.0
    return list(planner.tip_position(robot, configs[clear][:count]))


def run(name, goals, seed) -> list[str]:
    robot = planner.load_robot(name)
    reach = planner.ReachPlanner(robot)
    motion = planner.MotionPlanner(robot, rate_hz=500.0, reach=reach)
    per_env = 20
    rows = []
    for size in SIZES:
        rng = np.random.default_rng(seed)
        times, solved, bad, plan_times, routed, planned = [], 0, 0, [], 0, 0
        for _ in tqdm(range(max(1, goals // per_env)), desc=f"{name} {size}", file=sys.stderr, leave=False):
            env = environment_of(size, rng, robot)
            reach.solver_for(planner.clearance.near_environment(robot, env))  # built once per slot size, untimed
            for i, goal in enumerate(clear_goals(robot, env, per_env, rng)):
                result = reach.solve(TipGoal(goal), environment=env)
                times.append(result.solve_time)
                solved += result.status == ReachStatus.SOLVED
                if result.status != ReachStatus.FAILED:
                    bad += float(planner.environment_clearance(robot, env, result.config)) < 0.0
                if i % 10 == 0:
                    t0 = time.perf_counter()
                    plan = motion.plan(None, [TipGoal(goal)], environment=env)
                    plan_times.append(time.perf_counter() - t0)
                    planned += plan.trajectory is not None
                    routed += plan.via > 0
        t = np.array(times) * 1e3
        p = np.array(plan_times) * 1e3
        names = {"none": "no environment (baseline)", "mount": "mount plane only"}
        label = names.get(size, f"mount + {size} obstacles")
        rows.append(
            f"| {name} | {label} | {len(t)} | {100 * solved / len(t):.1f} % | {np.median(t):.2f} | "
            f"{np.percentile(t, 99):.1f} | {bad} | {len(p)} | {planned} ({routed} routed) | {np.median(p):.1f} | "
            f"{np.percentile(p, 99):.0f} |"
        )
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=200, help="goals per model and environment size (default 200)")
    parser.add_argument("--models", nargs="+", default=["air-octor", "tendon-3s"], help="models")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    args = parser.parse_args(argv)
    started = start_run(argv)
    lines = [
        "| model | environment | goals | solved | solve median [ms] | p99 [ms] | colliding answers "
        "| plans | with a trajectory | plan median [ms] | p99 [ms] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in args.models:
        lines += run(name, args.goals, args.seed)
    print(f"environment benchmark: {args.goals} goals per model and size, seed {args.seed}\n")
    print("\n".join(lines))
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
