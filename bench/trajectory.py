"""Benchmark: generate and tangle one second of motion at 1 kHz (tendon-3s).

Run from the repository root::

    python bench/trajectory.py [--repeats 300] [--model tendon-3s] [--rate 1000]

Rows (times per 1000 samples, median and 99th percentile over the repeats):

* baseline -- one Ruckig solve over the section lengths, then a Python loop that
  calls ``Trajectory.at_time`` and :func:`planner.tangle` for every sample;
* sample + tangle -- the vectorised path of :mod:`planner.trajectory`: evaluate
  the Ruckig profile for all samples at once, map to section lengths, one
  :func:`planner.tangle` call (target: <= 2 ms per 1000 samples);
* solve + sample + tangle -- the same plus the Ruckig solve of the (one) segment:
  generating and tangling in the strict sense, no checks;
* plan_trajectory -- the whole public call: Ruckig solve, sampling, tangling,
  the box / arc / finite-difference rate checks, the independent
  :func:`planner.safety.limit_violations` check, configurations and tip positions.

Prints a markdown table. Timings depend on the machine and its load: quote the
command and the load average with the numbers.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import ruckig
from machine import machine_footer, start_run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner import Waypoints, limit_violations, plan_trajectory
from planner.trajectory import Motion, MotionState, PiecewiseCubic, limits_from_robot, make_segment, time_grid


def one_second_goal(model, rate_hz: float):
    """Start and goal section lengths (n, N) whose rest-to-rest trajectory lasts 1 s (to 1 ms).

    The goal lies on the segment from the straight mid-length pose to a fixed far
    corner of the length box (pulled inside every limit), found by bisection.
    """
    start = np.array(model.straight_lengths)
    lo_l, hi_l = model.length_min[:, None], model.length_max[:, None]
    pattern = np.resize([0.9, 0.15, 0.5, 0.7], (model.n_sections, model.n_cables))
    far = lo_l + (hi_l - lo_l) * pattern
    while limit_violations(model, planner.tangle(model, far)):
        far = start + 0.9 * (far - start)

    def duration(alpha):
        goal = start + alpha * (far - start)
        return plan_trajectory(
            model, Waypoints.from_section_lengths(model, goal), start=MotionState.at_rest(start), rate_hz=rate_hz
        ).duration

    if duration(1.0) < 1.0:
        raise SystemExit(f"{model.name}: no 1 s move found along the benchmark direction")
    lo, hi = 0.0, 1.0
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if duration(mid) < 1.0 else (lo, mid)
    return start, start + hi * (far - start)


def timed(fn, repeats: int) -> np.ndarray:
    for _ in range(max(3, repeats // 20)):
        fn()
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="tendon-3s")
    parser.add_argument("--rate", type=float, default=1000.0, help="sample rate (Hz)")
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args(argv)
    started = start_run(argv)

    model = planner.load_robot(args.model)
    start, goal = one_second_goal(model, args.rate)
    waypoints = Waypoints.from_section_lengths(model, [start, goal])
    traj = plan_trajectory(model, waypoints, rate_hz=args.rate)
    samples = traj.n_samples
    per_k = 1000.0 / samples

    # baseline: Ruckig over the section lengths, per-sample at_time + tangle
    n, N = model.n_sections, model.n_cables
    D = n * N
    l0 = traj.section_lengths[0].ravel()
    l1 = traj.section_lengths[-1].ravel()
    limits = limits_from_robot(model)

    def baseline():
        inp = ruckig.InputParameter(D)
        inp.current_position = l0
        inp.target_position = l1
        inp.max_velocity = limits.velocity.ravel()
        inp.max_acceleration = limits.acceleration.ravel()
        inp.max_jerk = limits.jerk.ravel()
        inp.synchronization = ruckig.Synchronization.Phase
        out = ruckig.Trajectory(D)
        ruckig.Ruckig(D).calculate(inp, out)
        cables = np.empty((samples, n, N))
        for k, t in enumerate(traj.t):
            pos = out.at_time(float(t))[0]
            cables[k] = planner.tangle(model, np.reshape(pos, (n, N)))
        return cables

    amap = model.actuators
    profile = traj.profile

    def vectorised():
        pos = profile.evaluate(traj.t)[0].reshape(samples, n, N)
        return planner.tangle(model, amap.sections(pos))

    vmax, amax, jmax = limits.flat(model)
    c0, c1 = traj.cable_lengths[0].ravel(), traj.cable_lengths[-1].ravel()
    z = np.zeros(D)

    def generate():
        seg = make_segment(0, Motion.LINE, c0, None, None, c1, None, vmax, amax, jmax)
        starts = np.concatenate([seg.starts, np.full((D, 1), seg.duration)], axis=1)
        pieces = [np.concatenate([getattr(seg, f), tail[:, None]], axis=1) for f, tail in zip("pvaj", (c1, z, z, z))]
        times = time_grid(seg.duration, args.rate)
        pos = PiecewiseCubic(np.maximum.accumulate(starts, axis=1), *pieces).evaluate(times)[0]
        return planner.tangle(model, amap.sections(pos.reshape(times.size, n, N)))

    def full():
        return plan_trajectory(model, waypoints, rate_hz=args.rate)

    rows = [
        ("baseline: Ruckig + per-sample at_time + tangle (Python loop)", timed(baseline, max(20, args.repeats // 10))),
        ("sample + tangle (vectorised profile evaluation, one tangle call)", timed(vectorised, args.repeats)),
        ("solve + sample + tangle (Ruckig, pieces, evaluation, tangle)", timed(generate, args.repeats)),
        ("plan_trajectory (solve, sample, tangle, all checks, config, tip)", timed(full, args.repeats)),
    ]
    np.testing.assert_allclose(vectorised(), traj.cable_lengths, atol=1e-12)
    np.testing.assert_allclose(generate(), traj.cable_lengths, atol=1e-12)

    print(f"`python bench/trajectory.py --model {args.model} --rate {args.rate:g} --repeats {args.repeats}`")
    print()
    print(f"{model.name}: {traj.duration:.3f} s of motion, {samples} samples at {args.rate:g} Hz, {n * N} DOF")
    print()
    print("| path | median [ms / 1000 samples] | p99 [ms / 1000 samples] | repeats |")
    print("|---|---:|---:|---:|")
    for name, times in rows:
        ms = times * 1e3 * per_k
        print(f"| {name} | {np.median(ms):.3f} | {np.percentile(ms, 99):.3f} | {times.size} |")
    base = np.median(rows[0][1])
    print()
    print(
        f"speed-up over the baseline: sample + tangle {base / np.median(rows[1][1]):.0f}x, "
        f"solve + sample + tangle {base / np.median(rows[2][1]):.0f}x, "
        f"full plan_trajectory {base / np.median(rows[3][1]):.1f}x"
    )
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
