"""Benchmark: the numpy kinematics hot paths, one sample and 1000 at once.

Run from the repository root::

    python bench/kinematics.py [--models air-octor tendon-3s] [--repeats 1.0]
                               [--save FILE.json] [--compare FILE.json]

For every model and function, median and 99th percentile (µs per call) of

* 1 sample -- one call on one setpoint ``(n_sections, N)`` or one configuration
  ``(n_sections, 3)`` (what the service does per control tick, and what the
  reach planner does per solver answer);
* 1000 -- one vectorised call on a batch ``(1000, n_sections, ...)`` (what
  :func:`planner.plan_trajectory` does per second of motion at 1 kHz);
* naive 1000 -- the baseline: a Python loop of 1000 one-sample calls of the
  same public function.

``config_from_lengths`` and ``lengths_from_config`` are per section; their rows
time all sections of the model (one call per section). ``reach verify`` is the
reach planner's numpy check of one solver answer (lengths per section, tangle,
:func:`planner.safety.limit_violations`, tip frame). The samples are random
setpoints inside every limit (fixed seed), so the checks take their common,
no-violation path; curvatures start at 0, so a batch mixes (nearly) straight
sections with bent ones, as trajectories from or to the straight pose do.
Every batched result is checked against the per-sample loop first.

``--save`` writes the medians to a JSON file; ``--compare`` prints a second
table against such a file (for example one saved before a change). Timings
depend on the machine and its load: quote the command and the load average
with the numbers.
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np
from machine import machine_footer, start_run

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner import limit_violations
from planner.reach import Candidate, TipGoal

BATCH = 1000


def feasible_samples(model, count: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` random configurations inside every limit, their section and tangled lengths."""
    rng = np.random.default_rng(seed)
    n = model.n_sections
    mid, span = 0.5 * (model.length_min + model.length_max), model.length_max - model.length_min
    radius = np.array([sec.radius for sec in model.sections])
    configs, lengths, cables = [], [], []
    while len(configs) < count:
        s = mid + span * rng.uniform(-0.3, 0.3, n)
        kappa = rng.uniform(0.0, 1.0, n) * 0.4 * span / (radius * mid)
        phi = rng.uniform(-np.pi, np.pi, n)
        config = np.stack([s, kappa, phi], axis=-1)
        try:
            own = np.stack([planner.lengths_from_config(sec, c) for sec, c in zip(model.sections, config)])
            tangled = planner.tangle(model, own)
        except planner.InvalidInputError:
            continue
        if limit_violations(model, tangled):
            continue
        configs.append(config)
        lengths.append(own)
        cables.append(tangled)
    return np.array(configs), np.array(lengths), np.array(cables)


def timed(fn, repeats: int) -> np.ndarray:
    """Seconds per call of ``fn()``, ``repeats`` times after a short warm-up."""
    for _ in range(max(3, repeats // 20)):
        fn()
    gc.collect()
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out


def cases(model, configs, lengths, cables):
    """(name, one-sample call, batched call, per-sample call, batch input) per benchmarked function."""
    sections = model.sections

    def per_section_config(l):  # noqa: E741
        return [planner.config_from_lengths(sec, l[..., j, :]) for j, sec in enumerate(sections)]

    def per_section_lengths(c):
        return [planner.lengths_from_config(sec, c[..., j, :]) for j, sec in enumerate(sections)]

    return [
        ("limit_violations", lambda x: limit_violations(model, x), cables),
        ("tangle", lambda x: planner.tangle(model, x), lengths),
        ("untangle", lambda x: planner.untangle(model, x), cables),
        ("tip_transform", lambda x: planner.tip_transform(model, x), configs),
        ("tip_position", lambda x: planner.tip_position(model, x), configs),
        ("config_from_lengths (all sections)", per_section_config, lengths),
        ("lengths_from_config (all sections)", per_section_lengths, configs),
    ]


def check_batched_equals_loop(fn, batch) -> None:
    vec = fn(batch)
    loop = [fn(x) for x in batch]
    if isinstance(vec, list) and (not vec or isinstance(vec[0], str)):
        assert vec == [] and all(v == [] for v in loop), "limit_violations: the samples should be inside every limit"
        return
    vec = np.asarray(vec)
    loop = np.asarray(loop)
    if vec.ndim == loop.ndim and vec.shape != loop.shape:  # per-section lists: (n, B, ...) vs (B, n, ...)
        loop = np.swapaxes(loop, 0, 1)
    np.testing.assert_allclose(vec, loop, rtol=1e-14, atol=1e-15)


def run_model(name: str, scale: float) -> list[dict]:
    model = planner.load_robot(name)
    configs, lengths, cables = feasible_samples(model, BATCH)
    r_one, r_vec, r_loop = max(50, int(2000 * scale)), max(10, int(200 * scale)), max(3, int(10 * scale))
    rows = []
    for label, fn, batch in cases(model, configs, lengths, cables):
        check_batched_equals_loop(fn, batch)
        one = batch[0]
        rows.append(
            {
                "model": name,
                "function": label,
                "one": timed(lambda fn=fn, one=one: fn(one), r_one),
                "vec": timed(lambda fn=fn, batch=batch: fn(batch), r_vec),
                "loop": timed(lambda fn=fn, batch=batch: [fn(x) for x in batch], r_loop),
            }
        )

    # The reach planner's numpy verification of one solver answer (limits and tip frame).
    tip = planner.tip_position(model, configs[1])
    goal = TipGoal(position=tuple(float(v) for v in tip))
    config = configs[0]

    def verify():
        candidate = Candidate.evaluate(model, config, goal, True)
        assert candidate is not None
        return candidate

    rows.append({"model": name, "function": "reach verify (one answer)", "one": timed(verify, r_one)})
    return rows


def stats(times) -> tuple[float, float]:
    us = np.asarray(times) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["air-octor", "tendon-3s"])
    parser.add_argument("--repeats", type=float, default=1.0, help="scale of the repeat counts (default 1)")
    parser.add_argument("--save", help="write the medians to this JSON file")
    parser.add_argument("--compare", help="also print a table against medians saved with --save")
    args = parser.parse_args(argv)
    started = start_run(argv)

    rows = [row for name in args.models for row in run_model(name, args.repeats)]

    print(f"kinematics benchmark: models {', '.join(args.models)}, repeat scale {args.repeats:g}; times in µs per call")
    print()
    print(
        "| model | function | 1 sample median | 1 sample p99 | 1000 median | 1000 p99 "
        "| naive 1000 median | naive 1000 p99 | naive / vectorised |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    saved = {}
    for row in rows:
        one = stats(row["one"])
        cells = [f"{one[0]:.1f}", f"{one[1]:.1f}"]
        entry = {"one": one[0]}
        if "vec" in row:
            vec, loop = stats(row["vec"]), stats(row["loop"])
            cells += [f"{vec[0]:.1f}", f"{vec[1]:.1f}", f"{loop[0]:.0f}", f"{loop[1]:.0f}", f"{loop[0] / vec[0]:.0f}x"]
            entry.update(vec=vec[0], loop=loop[0])
        else:
            cells += ["", "", "", "", ""]
        saved[f"{row['model']}: {row['function']}"] = entry
        print(f"| {row['model']} | {row['function']} | " + " | ".join(cells) + " |")

    if args.save:
        Path(args.save).write_text(json.dumps(saved, indent=1) + "\n")
    if args.compare:
        before = json.loads(Path(args.compare).read_text())
        print()
        print(f"Medians (µs) against `{args.compare}`:")
        print()
        print("| model: function | 1 sample before | after | speed-up | 1000 before | after | speed-up |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for key, now in saved.items():
            old = before.get(key)
            if old is None:
                continue
            cells = [f"{old['one']:.1f}", f"{now['one']:.1f}", f"{old['one'] / now['one']:.1f}x"]
            if "vec" in now and "vec" in old:
                cells += [f"{old['vec']:.1f}", f"{now['vec']:.1f}", f"{old['vec'] / now['vec']:.1f}x"]
            else:
                cells += ["", "", ""]
            print(f"| {key} | " + " | ".join(cells) + " |")
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
