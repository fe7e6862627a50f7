"""Benchmark: workspace sampling throughput, and the reachability test against the reach planner.

Run from the repository root::

    python bench/workspace.py [--shapes 1000000] [--runs 7] [--points 1000]
                              [--models octarm air-octor tendon-3s tendon-4c] [--seed 0] [--no-reach]

Sampling: configurations per second of :func:`planner.workspace.sample_workspace` (feasible
shapes, lengths uniform in every section's box, and their tips), median and 99th percentile
over ``--runs`` runs of ``--shapes`` shapes, side by side with two baselines that produce the
same thing:

* ``rejection`` -- :func:`planner.sampling.random_feasible_configs` then
  :func:`planner.tip_position` (vectorised rejection with the general-purpose functions);
* ``loop`` -- a per-sample Python loop over the public functions (draw the lengths,
  :func:`planner.configs_from_section_lengths`, :func:`planner.configs_feasible`,
  :func:`planner.tip_position`), on 2000 shapes.

Reachability (unless ``--no-reach``): ``--points`` points uniform in the ball of 1.2 times the
robot's reach, each checked with a :class:`planner.workspace.ReachabilityMap` and solved twice:
by ``ReachPlanner(robot, reachability=False)`` (every seed; the truth and the baseline:
"reachable" means solved within 0.1 mm) and by ``ReachPlanner(robot)`` (the default, which
answers a goal proved out of reach after one solve from the map's nearest sampled shape).
Reported: how often "outside" is wrong (it must never be) and how often the default planner
calls a reachable goal unreachable (never), the share of unreachable points certified outside
(all, and those within the reach sphere), how often "probably inside" is unreachable, the time
of one check, the solve times side by side (reachable goals; unreachable goals with and without
the test) and how much farther the default's closest shape is than the baseline's.
Timings depend on the machine and its load: quote the command and the load
average with the numbers.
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
from planner import ReachPlanner, ReachStatus, TipGoal
from planner.sampling import random_feasible_configs
from planner.workspace import ReachabilityMap, Verdict, sample_workspace

MULTI = ("octarm", "air-octor", "tendon-3s", "tendon-4c")
LOOP_SHAPES = 2000


# ---------------------------------------------------------------------------
# sampling throughput
# ---------------------------------------------------------------------------


def ours(robot, count, rng):
    sample = sample_workspace(robot, count, rng, progress=False)
    return sample.points, sample.configs


def rejection(robot, count, rng):
    configs = random_feasible_configs(robot, count, rng)
    return planner.tip_position(robot, configs), configs


def loop(robot, count, rng):
    points, configs = [], []
    while len(points) < count:
        lengths = np.stack([rng.uniform(s.length_min, s.length_max, robot.n_cables) for s in robot.sections])
        try:
            config = planner.configs_from_section_lengths(robot, lengths)
        except planner.InvalidInputError:
            continue
        if planner.configs_feasible(robot, config[None])[0]:
            configs.append(config)
            points.append(planner.tip_position(robot, config))
    return np.array(points), np.array(configs)


def rates(method, robot, count, runs, seed) -> np.ndarray:
    """Configurations per second of ``runs`` runs."""
    out = []
    for r in range(runs):
        rng = np.random.default_rng(seed + r)
        t0 = time.perf_counter()
        points, configs = method(robot, count, rng)
        elapsed = time.perf_counter() - t0
        assert points.shape == (count, 3) and configs.shape == (count, robot.n_sections, 3)
        out.append(count / elapsed)
    return np.array(out)


def sampling_table(models, shapes, runs, seed) -> list[str]:
    rows = [
        "| model | sampler | shapes per run | runs | configs/s median | configs/s p99 (slowest 1 %) | vs loop |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name in models:
        robot = planner.load_robot(name)
        ours(robot, 1000, np.random.default_rng(seed))  # warm-up
        loop_runs = max(3, runs // 2)
        results = [
            ("sample_workspace", shapes, rates(ours, robot, shapes, runs, seed)),
            ("rejection: random_feasible_configs + tip_position", shapes, rates(rejection, robot, shapes, runs, seed)),
            ("loop: per-sample public functions", LOOP_SHAPES, rates(loop, robot, LOOP_SHAPES, loop_runs, seed)),
        ]
        base = float(np.median(results[-1][2]))
        for label, count, r in results:
            rows.append(
                f"| {name} | {label} | {count} | {len(r)} | {np.median(r):,.0f} | {np.percentile(r, 1):,.0f} "
                f"| {np.median(r) / base:,.0f}x |"
            )
        print(f"{name}: sampled", file=sys.stderr)
    return rows


# ---------------------------------------------------------------------------
# reachability against the reach planner
# ---------------------------------------------------------------------------


def in_ball(rng, radius, count) -> np.ndarray:
    direction = rng.normal(size=(count, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * radius * rng.random(count)[:, None] ** (1.0 / 3.0)


def reach_rows(name, points, seed) -> dict:
    robot = planner.load_robot(name)
    t0 = time.perf_counter()
    rmap = ReachabilityMap.build(robot)
    build = time.perf_counter() - t0
    full, ours = ReachPlanner(robot, reachability=False), ReachPlanner(robot)
    goals = in_ball(np.random.default_rng(seed), 1.2 * robot.reach, points)  # a fifth beyond the reach
    rows = []
    for p in tqdm(goals, desc=f"{name} reachability", file=sys.stderr, leave=False):
        t0 = time.perf_counter()
        answer = rmap.check(p)
        t_check = time.perf_counter() - t0
        truth = full.solve(TipGoal(p))
        mine = ours.solve(TipGoal(p))
        rows.append(
            (
                truth.status == ReachStatus.SOLVED,
                answer.verdict == Verdict.OUTSIDE,
                answer.verdict == Verdict.PROBABLY_INSIDE,
                np.linalg.norm(p) <= robot.reach,
                t_check,
                truth.solve_time,
                mine.solve_time,
                truth.position_error,
                answer.lower_bound,
                mine.status == ReachStatus.SOLVED,
                mine.position_error - truth.position_error,
            )
        )
    a = np.array(rows, dtype=float)
    solved, outside, maybe, within = (a[:, i] == 1 for i in range(4))
    unreachable = ~solved
    return {
        "model": name,
        "points": len(a),
        "build": build,
        "unreachable": int(unreachable.sum()),
        "false_outside": int(np.sum(outside & solved)),
        "false_unreachable": int(np.sum(solved & (a[:, 9] == 0))),
        "ours_solved_med": np.median(a[solved, 6]) * 1e3,
        "farther_med": np.median(a[outside, 10]) * 1e3 if outside.any() else math.nan,
        "farther_max": np.max(a[outside, 10]) * 1e3 if outside.any() else math.nan,
        "coverage": np.sum(outside & unreachable) / max(1, unreachable.sum()),
        "coverage_within": np.sum(outside & unreachable & within) / max(1, np.sum(unreachable & within)),
        "maybe_error": np.sum(maybe & unreachable) / max(1, maybe.sum()),
        "check_med": np.median(a[:, 4]) * 1e3,
        "check_p99": np.percentile(a[:, 4], 99) * 1e3,
        "solved_med": np.median(a[solved, 5]) * 1e3,
        "full_unreach_med": np.median(a[outside, 5]) * 1e3 if outside.any() else math.nan,
        "fast_med": np.nanmedian(a[outside, 6]) * 1e3 if outside.any() else math.nan,
        "fast_p99": np.nanpercentile(a[outside, 6], 99) * 1e3 if outside.any() else math.nan,
        "gap_med": np.median(a[outside, 7] - a[outside, 8]) * 1e3 if outside.any() else math.nan,
    }


def reach_table(models, points, seed) -> list[str]:
    rows = [
        "| model | points | unreachable | false 'outside' | unreachable called 'outside' | ... within the reach "
        "| 'probably inside' unreachable | check median / p99 | map build "
        "| reachable solve median: baseline / default | reachable called unreachable "
        "| proved unreachable: baseline solve median | ... default median / p99 | closest shape farther median / max "
        "| certified gap median |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in models:
        r = reach_rows(name, points, seed)
        rows.append(
            f"| {r['model']} | {r['points']} | {r['unreachable']} | {r['false_outside']} | {100 * r['coverage']:.1f} % "
            f"| {100 * r['coverage_within']:.1f} % | {100 * r['maybe_error']:.1f} % "
            f"| {r['check_med']:.2f} / {r['check_p99']:.2f} ms | {r['build'] * 1e3:.0f} ms "
            f"| {r['solved_med']:.2f} / {r['ours_solved_med']:.2f} ms | {r['false_unreachable']} "
            f"| {r['full_unreach_med']:.2f} ms | {r['fast_med']:.2f} / {r['fast_p99']:.2f} ms "
            f"| {r['farther_med']:.2f} / {r['farther_max']:.1f} mm "
            f"| {r['gap_med']:.1f} mm |"
        )
        print(f"{name}: reachability checked", file=sys.stderr)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", type=int, default=1_000_000, help="shapes per sampling run (default 1000000)")
    parser.add_argument("--runs", type=int, default=7, help="sampling runs per sampler (default 7)")
    parser.add_argument("--points", type=int, default=1000, help="reachability points per model (default 1000)")
    parser.add_argument("--models", nargs="+", default=list(MULTI), help="models (default: the multi-section ones)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--no-reach", action="store_true", help="only benchmark the sampling")
    args = parser.parse_args(argv)
    started = start_run(argv)
    lines = sampling_table(args.models, args.shapes, args.runs, args.seed)
    if not args.no_reach:
        lines += ["", *reach_table(args.models, args.points, args.seed)]
    print(
        f"workspace benchmark: {args.shapes} shapes x {args.runs} runs, {args.points} reachability points per model, "
        f"seed {args.seed}\n"
    )
    print("\n".join(lines))
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
