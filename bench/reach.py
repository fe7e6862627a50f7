"""Benchmark: the reach planner's fast path against its IPOPT path (the baseline), and two naive baselines.

Run from the repository root::

    python bench/reach.py [--targets 1000] [--models octarm air-octor tendon-3s tendon-4c]
                          [--seed 0] [--baseline-targets N] [--track-seconds 10]

For every model, in one run and on the same targets, with no environment (the kinematics and the
limits; the mount's clearance checks cost the same on both paths):

* ``position cold`` -- the tip of random feasible shapes (lengths uniform in each box), from the
  straight mid-length pose;
* ``position warm`` -- the same targets from the generating shape with every section length moved by
  up to 2 mm (a controller tracking nearby goals);
* ``pose cold`` -- position and tip tangent of the same shapes, from the straight pose;
* ``beyond reach`` -- goals 1.5 to 2 times the robot's reach from the base, in random upward
  directions: the answer is "unreachable" with the closest feasible shape;
* ``tracking`` -- a tip path at 200 Hz for ``--track-seconds`` along a minimum-jerk blend of random
  feasible section lengths (every limit is a box or a linear inequality in the lengths, so the whole
  path is reachable), each tick warm from the previous answer: :meth:`ReachPlanner.track` against an
  IPOPT solve from the previous answer.

Planners: ``fast`` is :class:`planner.ReachPlanner` with its defaults (the compiled fast path, IPOPT
where it does not reach the goal); ``ipopt`` is the same planner with ``fast=False`` (the IPOPT path
as it was before the fast path); for position goals also ``slsqp`` (what a user would write first:
``scipy.optimize.minimize(method="SLSQP")`` over polar ``(s, kappa, phi)`` with the public numpy
functions and finite-difference gradients, one start) and ``ipopt-polar`` (a naive unscaled polar
CasADi/IPOPT model, default options, one start), on ``--baseline-targets`` targets.

Every answer is verified here with the public numpy functions: success is a tip within 0.1 mm (and
0.001 rad) with every length and actuator limit held (for goals beyond reach: "unreachable", every
limit held); "infeasible" counts answers that break a limit. Times are wall clock per solve, the
planner's checks included. Prints markdown tables; quote the command and the load average with them.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
from machine import machine_footer, start_run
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


class PlannerAdapter:
    """A :class:`planner.ReachPlanner` (``fast`` or ``ipopt``) on position goals, for the baseline table."""

    def __init__(self, planner_: ReachPlanner, name: str):
        self.planner, self.name = planner_, name

    def solve(self, target, start):
        result = self.planner.solve(TipGoal(target), start)
        return result.config, result.solve_time, result.iterations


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
        config, elapsed, iterations = solver.solve(target, start)
        ok, error = evaluate(model, target, config)
        rows.append((ok, error, elapsed, iterations, 0.0))
    return np.array(rows, dtype=float)


def run_goals(model, reach, goals, starts, label, *, beyond=False):
    """Rows (success, error, time, iterations, fast) of ``reach.solve`` on ``goals``."""
    rows = []
    bar = tqdm(zip(goals, starts), total=len(goals), desc=f"{model.name} {label}", file=sys.stderr, leave=False)
    for goal, start in bar:
        result = reach.solve(goal, start)
        ok = feasible(model, result.config)
        error = float(np.linalg.norm(planner.tip_position(model, result.config) - goal.position)) if ok else np.nan
        if beyond:
            ok = ok and result.status == ReachStatus.UNREACHABLE
        else:
            ok = ok and result.status == ReachStatus.SOLVED and error <= TOLERANCE
            if goal.direction is not None:
                T = planner.tip_transform(model, result.config)
                ok = ok and math.acos(min(1.0, float(T[:3, 2] @ np.asarray(goal.direction)))) <= 1e-3
        rows.append((ok, error, result.solve_time, result.iterations, result.solver == "fast"))
    return np.array(rows, dtype=float)


def smooth_path(model, rng, seconds, rate_hz, waypoints=6):
    """Tip positions (K, 3) along a minimum-jerk blend of random feasible section lengths."""
    points = section_lengths(model, random_feasible_configs(model, waypoints, rng))
    t = np.arange(int(seconds * rate_hz) + 1) / rate_hz
    u = t / seconds * (waypoints - 1)
    k = np.minimum(u.astype(int), waypoints - 2)
    w = (u - k)[:, None, None]
    blend = 10 * w**3 - 15 * w**4 + 6 * w**5
    lengths = points[k] * (1 - blend) + points[k + 1] * blend
    configs = np.stack([planner.config_from_lengths(sec, lengths[:, j]) for j, sec in enumerate(model.sections)], 1)
    return planner.tip_position(model, configs)


def run_tracking(model, reach, path, label, *, track: bool):
    """Rows per tick: (success, error, time, iterations, fast); each tick warm from the previous answer."""
    previous = reach.solve(TipGoal(path[0]))
    rows = []
    for target in tqdm(path[1:], desc=f"{model.name} {label}", file=sys.stderr, leave=False):
        goal = TipGoal(target)
        result = reach.track(goal, previous) if track else reach.solve(goal, previous.config)
        ok = feasible(model, result.config) and np.all(np.isfinite(result.cable_lengths))
        error = float(np.linalg.norm(planner.tip_position(model, result.config) - target))
        rows.append((ok and error <= 1e-3, error, result.solve_time, result.iterations, result.solver == "fast"))
        previous = result
    return np.array(rows, dtype=float)


def summary(rows: np.ndarray) -> dict:
    ok, err, t, it, fast = rows.T
    finite = err[np.isfinite(err)]
    return {
        "n": len(rows),
        "success": ok.mean(),
        "infeasible": int(np.sum(~np.isfinite(err))),
        "err_med": np.median(finite) if finite.size else float("nan"),
        "t_med": np.median(t) * 1e3,
        "t_p99": np.percentile(t, 99) * 1e3,
        "it_med": np.median(it),
        "fast": fast.mean(),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--targets", type=int, default=1000, help="random targets per model and goal kind (default 1000)"
    )
    parser.add_argument("--models", nargs="+", default=list(MULTI), help="models (default: the multi-section ones)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--baseline-targets",
        type=int,
        default=100,
        help="position targets per model for slsqp and ipopt-polar (default 100; 0: none; SLSQP ~0.1 s per solve)",
    )
    parser.add_argument("--track-seconds", type=float, default=10.0, help="tracking path length at 200 Hz (default 10)")
    args = parser.parse_args(argv)
    started = start_run(argv)
    if args.targets < 1 or args.baseline_targets < 0 or not 0 < args.track_seconds <= 600:
        parser.error("--targets >= 1, --baseline-targets >= 0 and 0 < --track-seconds <= 600")
    n_base = min(args.baseline_targets, args.targets)

    table, tracking = [], []
    for name in args.models:
        model = planner.load_robot(name)
        rng = np.random.default_rng(args.seed)
        configs = random_feasible_configs(model, args.targets, rng)
        T = planner.tip_transform(model, configs)
        cold = [None] * len(configs)
        warm = [perturbed(model, rng, c) for c in configs]
        d = rng.normal(size=(args.targets, 3))
        d[:, 2] = np.abs(d[:, 2])
        d /= np.linalg.norm(d, axis=1)[:, None]
        reach = reach_of(model)
        far = d * reach * rng.uniform(1.5, 2.0, size=(args.targets, 1))
        kinds = {
            "position cold": ([TipGoal(t) for t in T[:, :3, 3]], cold, False),
            "position warm": ([TipGoal(t) for t in T[:, :3, 3]], warm, False),
            "pose cold": ([TipGoal(t, direction=u) for t, u in zip(T[:, :3, 3], T[:, :3, 2])], cold, False),
            "beyond reach": ([TipGoal(t) for t in far], cold, True),
        }
        path = smooth_path(model, rng, args.track_seconds, 200.0)
        none = planner.Environment.none()
        planners = {
            "fast": ReachPlanner(model, environment=none),
            "ipopt": ReachPlanner(model, environment=none, fast=False),
        }
        for reach_planner in planners.values():  # warm-up (first-call overhead)
            reach_planner.solve(kinds["position cold"][0][0])
        for kind, (goals, starts, beyond) in kinds.items():
            medians = {}
            for label, reach_planner in planners.items():
                rows = run_goals(model, reach_planner, goals, starts, f"{label} {kind}", beyond=beyond)
                row = {"model": name, "goals": kind, "planner": label, **summary(rows)}
                medians[label] = row["t_med"]
                table.append(row)
            table[-2]["speedup"] = medians["ipopt"] / medians["fast"]
        if n_base:
            for solver in (SlsqpBaseline(model), PolarIpoptBaseline(model)):
                solver.solve(T[0, :3, 3], model.straight_config)
                for kind, starts in (("position cold", [model.straight_config] * n_base), ("position warm", warm)):
                    rows = run_planner(model, solver, T[:n_base, :3, 3], starts[:n_base], f"{solver.name} {kind}")
                    table.append({"model": name, "goals": kind, "planner": solver.name, **summary(rows)})
        for label, use_track in (("fast track", True), ("ipopt warm solve", False)):
            rows = run_tracking(model, planners["fast" if use_track else "ipopt"], path, label, track=use_track)
            tracking.append({"model": name, "planner": label, **summary(rows), "err_max": np.nanmax(rows[:, 1])})

    print(
        f"reach benchmark: {args.targets} targets per model and goal kind (slsqp, ipopt-polar: {n_base}), "
        f"seed {args.seed}, tracking {args.track_seconds:g} s at 200 Hz\n"
    )
    print(
        "| model | goals | planner | targets | success | infeasible | answered by the fast path | error median "
        "| time median | time p99 | iterations median | speedup (median) |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in table:
        speedup = f"{r['speedup']:.1f}x" if "speedup" in r else ""
        fast = f"{100 * r['fast']:.1f} %" if r["planner"] == "fast" else ""
        print(
            f"| {r['model']} | {r['goals']} | {r['planner']} | {r['n']} | {100 * r['success']:.1f} % "
            f"| {r['infeasible']} | {fast} | {r['err_med']:.1e} m | {r['t_med']:.3f} ms | {r['t_p99']:.3f} ms "
            f"| {r['it_med']:.0f} | {speedup} |"
        )
    print("\n| model | tracking | ticks | within 1 mm, limits held | error max | time median | time p99 |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for r in tracking:
        print(
            f"| {r['model']} | {r['planner']} | {r['n']} | {100 * r['success']:.1f} % | {r['err_max']:.1e} m "
            f"| {r['t_med']:.3f} ms | {r['t_p99']:.3f} ms |"
        )
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
