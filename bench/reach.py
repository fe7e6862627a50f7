"""Benchmark: the reach planner on random reachable targets, against two baselines.

Run from the repository root::

    python bench/reach.py [--targets 1000] [--models octarm air-octor tendon-3s tendon-4c]
                          [--seed 0] [--baseline-targets N] [--no-baselines]

Targets are the tip positions of random feasible configurations: section lengths
uniform in each section's box, configurations from :func:`planner.config_from_lengths`,
kept when every length and actuator limit holds. Each target is solved

* cold -- from the straight mid-length pose, and
* warm -- from the generating configuration with every section length moved by up
  to 2 mm (a controller tracking nearby goals),

by three planners:

* ``ours`` -- :class:`planner.reach.ReachPlanner` with its defaults;
* ``slsqp`` -- what a user would write first: ``scipy.optimize.minimize(method="SLSQP")``
  over ``(s, kappa, phi)`` with the public numpy functions (:func:`planner.tip_position`,
  :func:`planner.lengths_from_config`, :func:`planner.tangle`), the same constraints
  (every section length and actuator length in its box), objective ``|p - goal|^2 / L^2``,
  finite-difference gradients, one start;
* ``ipopt-polar`` -- a naive CasADi/IPOPT model: polar variables ``(s, kappa, phi)``,
  unscaled, objective ``|p - goal|^2``, the same constraints, exact Hessian, default
  IPOPT options, one start.

A solve succeeds when the numpy check finds the answer inside every limit
(:func:`planner.safety.limit_violations`) and within 0.1 mm of the target. Times are
wall-clock per solve (all seeds and checks included for ``ours``). Prints a markdown
table; timings depend on the machine and its load, so quote the command and the load
average with the numbers.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.optimize import minimize
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner
from planner import InvalidInputError, ReachPlanner, ReachStatus, TipGoal, limit_violations
from planner.formulas import CA, arc_entries, cable_length_expr
from planner.sampling import random_feasible_configs

MULTI = ("octarm", "air-octor", "tendon-3s", "tendon-4c")
TOLERANCE = 1e-4  # m


# ---------------------------------------------------------------------------
# targets
# ---------------------------------------------------------------------------


def section_lengths(model, config):
    """Section lengths (..., n, N) of configurations (..., n, 3)."""
    config = np.asarray(config, dtype=float)
    return np.stack([planner.lengths_from_config(s, config[..., j, :]) for j, s in enumerate(model.sections)], -2)


def feasible(model, config) -> bool:
    """True when ``config`` (n, 3) is a valid arc configuration inside every limit."""
    try:
        return not limit_violations(model, planner.tangle(model, section_lengths(model, config)))
    except InvalidInputError:
        return False


def perturbed(model, rng, config, size=0.002):
    """``config`` with every section length moved by up to ``size`` m, still feasible."""
    lengths = section_lengths(model, config)
    for _ in range(1000):
        trial = lengths + rng.uniform(-size, size, size=lengths.shape)
        try:
            candidate = np.stack([planner.config_from_lengths(s, row) for s, row in zip(model.sections, trial)])
        except InvalidInputError:
            continue
        if feasible(model, candidate):
            return candidate
    return config


# ---------------------------------------------------------------------------
# baselines
# ---------------------------------------------------------------------------


def reach_of(model) -> float:
    return float(sum(s.length_max + s.connector for s in model.sections))


class SlsqpBaseline:
    """scipy SLSQP over (s, kappa, phi) with the public numpy functions."""

    name = "slsqp"

    def __init__(self, model):
        self.model = model
        self.scale = reach_of(model)
        n = model.n_sections
        kmax = [3.0 / s.radius for s in model.sections]  # generous box a user might pick
        self.bounds = []
        for sec, k in zip(model.sections, kmax):
            self.bounds += [(sec.length_min, sec.length_max * math.pi / 2), (0.0, k), (-2 * math.pi, 2 * math.pi)]
        self.n = n

    def _lengths(self, x):
        config = x.reshape(self.n, 3).copy()
        config[:, 1] = np.maximum(config[:, 1], 0.0)
        for j, sec in enumerate(self.model.sections):  # keep the numpy functions in their domain
            if sec.is_tendon:
                config[j, 1] = min(config[j, 1], math.pi * sec.guides / config[j, 0])
        return config, section_lengths(self.model, config)

    def _constraints(self, x):
        _, lengths = self._lengths(x)
        cables = planner.tangle(self.model, lengths)
        parts = []
        for j, sec in enumerate(self.model.sections):
            parts += [lengths[j] - sec.length_min, sec.length_max - lengths[j]]
            if sec.actuator_min is not None:
                parts.append(cables[j] - sec.actuator_min)
            if sec.actuator_max is not None:
                parts.append(sec.actuator_max - cables[j])
        return np.concatenate(parts)

    def solve(self, target, start):
        def objective(x):
            config, _ = self._lengths(x)
            e = planner.tip_position(self.model, config) - target
            return float(e @ e) / self.scale**2

        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(
                objective,
                np.asarray(start, dtype=float).ravel(),
                method="SLSQP",
                bounds=self.bounds,
                constraints=[{"type": "ineq", "fun": self._constraints}],
                options={"maxiter": 200, "ftol": 1e-12},
            )
        elapsed = time.perf_counter() - t0
        config, _ = self._lengths(res.x)
        return config, elapsed, int(res.nit)


class PolarIpoptBaseline:
    """Naive CasADi/IPOPT model: polar (s, kappa, phi), unscaled, default options."""

    name = "ipopt-polar"

    def __init__(self, model):
        self.model = model
        n = model.n_sections
        x = ca.SX.sym("x", 3 * n)
        p = ca.SX.sym("p", 3)
        g, lbg, ubg, sections = [], [], [], []
        for j, sec in enumerate(model.sections):
            s, kappa, phi = x[3 * j], x[3 * j + 1], x[3 * j + 2]
            kx, ky = kappa * ca.cos(phi), kappa * ca.sin(phi)
            sections.append((s, kx, ky))
            own = [cable_length_expr(CA, s, kx, ky, sec.radius, psi, sec.guides) for psi in sec.psi]
            g += own
            lbg += [sec.length_min] * len(own)
            ubg += [sec.length_max] * len(own)
            if sec.actuator_min is not None or sec.actuator_max is not None:
                for i, psi in enumerate(sec.psi):
                    total = own[i]
                    for jj in range(j):
                        prox = model.sections[jj]
                        sj, kxj, kyj = sections[jj]
                        total += cable_length_expr(CA, sj, kxj, kyj, prox.radius, psi, prox.guides) + prox.connector
                    g.append(total)
                    lbg.append(-np.inf if sec.actuator_min is None else sec.actuator_min)
                    ubg.append(np.inf if sec.actuator_max is None else sec.actuator_max)
        R, pos = ca.SX.eye(3), ca.SX.zeros(3)
        for j, sec in enumerate(model.sections):
            rot, arc = arc_entries(CA, *sections[j])
            Rj = ca.vertcat(*[ca.horzcat(*row) for row in rot])
            pos = pos + R @ ca.vertcat(*arc)
            R = R @ Rj
            if sec.connector:
                pos = pos + R[:, 2] * sec.connector
        e = pos - p
        self.solver = ca.nlpsol(
            "polar",
            "ipopt",
            {"x": x, "p": p, "f": ca.dot(e, e), "g": ca.vertcat(*g)},
            {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 500}},
        )
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.lbx = np.tile([1e-6, 0.0, -np.inf], n)
        self.ubx = np.tile([np.inf, np.inf, np.inf], n)

    def solve(self, target, start):
        t0 = time.perf_counter()
        out = self.solver(
            x0=np.asarray(start, dtype=float).ravel(),
            p=target,
            lbx=self.lbx,
            ubx=self.ubx,
            lbg=self.lbg,
            ubg=self.ubg,
        )
        elapsed = time.perf_counter() - t0
        config = np.asarray(out["x"]).reshape(-1, 3)
        config[:, 1] = np.maximum(config[:, 1], 0.0)
        return config, elapsed, int(self.solver.stats()["iter_count"])


class OursAdapter:
    name = "ours"

    def __init__(self, model):
        self.planner = ReachPlanner(model)

    def solve(self, target, start):
        result = self.planner.solve(TipGoal(target), start)
        ok = result.status == ReachStatus.SOLVED
        return result.config, result.solve_time, result.iterations, ok


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------


def evaluate(model, target, config) -> tuple[bool, float]:
    """(success, position error) of an answer, from the numpy check."""
    if not feasible(model, config):
        return False, float("nan")
    error = float(np.linalg.norm(planner.tip_position(model, config) - target))
    return error <= TOLERANCE, error


def run_planner(model, solver, targets, starts, label):
    rows = []
    bar = tqdm(zip(targets, starts), total=len(targets), desc=f"{model.name} {label}", file=sys.stderr, leave=False)
    for target, start in bar:
        out = solver.solve(target, start)
        config, elapsed, iterations = out[:3]
        ok, error = evaluate(model, target, config)
        rows.append((ok, error, elapsed, iterations))
    return np.array(rows, dtype=float)


def summary(rows: np.ndarray) -> dict:
    ok, err, t, it = rows.T
    finite = err[np.isfinite(err)]
    return {
        "n": len(rows),
        "success": ok.mean(),
        "err_med": np.median(finite) if finite.size else float("nan"),
        "err_max": finite.max() if finite.size else float("nan"),
        "infeasible": int(np.sum(~np.isfinite(err))),
        "t_med": np.median(t) * 1e3,
        "t_p99": np.percentile(t, 99) * 1e3,
        "it_med": np.median(it),
        "it_p99": np.percentile(it, 99),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=1000, help="random reachable targets per model (default 1000)")
    parser.add_argument("--models", nargs="+", default=list(MULTI), help="models (default: the multi-section ones)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--baseline-targets",
        type=int,
        default=None,
        help="targets per model for the baselines (default: --targets; SLSQP takes ~0.1 s per solve)",
    )
    parser.add_argument("--no-baselines", action="store_true", help="only benchmark the reach planner")
    args = parser.parse_args(argv)
    n_base = args.targets if args.baseline_targets is None else min(args.baseline_targets, args.targets)

    table = []
    for name in args.models:
        model = planner.load_robot(name)
        rng = np.random.default_rng(args.seed)
        configs = random_feasible_configs(model, args.targets, rng)
        targets = planner.tip_position(model, configs)
        cold = [model.straight_config] * len(configs)
        warm = [perturbed(model, rng, c) for c in configs]
        t0 = time.perf_counter()
        solvers = [OursAdapter(model)]
        build = time.perf_counter() - t0
        if not args.no_baselines and n_base > 0:
            solvers += [SlsqpBaseline(model), PolarIpoptBaseline(model)]
        for solver in solvers:
            count = args.targets if solver.name == "ours" else n_base
            solver.solve(targets[0], cold[0])  # warm-up (first-call overhead)
            for mode, starts in (("cold", cold), ("warm", warm)):
                rows = run_planner(model, solver, targets[:count], starts[:count], f"{solver.name} {mode}")
                table.append({"model": name, "planner": solver.name, "start": mode, **summary(rows)})
        print(f"{name}: reach planner built in {build:.2f} s", file=sys.stderr)

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(
        f"reach benchmark: {args.targets} targets per model (baselines: {n_base}), seed {args.seed}; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}\n"
    )
    print(
        "| model | planner | start | targets | success | infeasible | error median | error max "
        "| time median | time p99 | iterations median | iterations p99 |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in table:
        print(
            f"| {r['model']} | {r['planner']} | {r['start']} | {r['n']} | {100 * r['success']:.1f} % "
            f"| {r['infeasible']} | {r['err_med']:.1e} m | {r['err_max']:.1e} m | {r['t_med']:.2f} ms "
            f"| {r['t_p99']:.2f} ms | {r['it_med']:.0f} | {r['it_p99']:.0f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
