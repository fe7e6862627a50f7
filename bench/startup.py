"""Benchmark of start-up: building a reach planner with and without the compiled-code cache, and the commands.

Run: ``python bench/startup.py [--models air-octor,octarm] [--repeat 3] [--tree PATH]``

Per shipped model, every figure the median of ``--repeat`` fresh processes:

1. ``import planner`` (once, not per model).
2. Cold build: ``ReachPlanner(load_model(model))`` in a fresh process with an empty compiled-code cache (a
   new ``CONTINUUM_CACHE`` directory per run): the compilers run.
3. Warm build: the same in a fresh process with the cache filled: the libraries are loaded.
4. ``continuum reach`` wall time, warm (one goal inside the workspace; the process start and imports included).
5. ``continuum serve`` to first answer: from starting the service process until a plan-only reach request sent
   over zenoh is answered (the request is sent again every 10 ms until one is).

``--tree PATH`` runs the children on the planner source tree at PATH (``PYTHONPATH``) instead of this one:
compare a checkout before the cache (whose "warm" build compiles too). Python bytecode is cached as in an
installed package. Timings depend on the machine and its load: quote the command and the load average with
the numbers. Prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from machine import machine_footer, start_run

import planner
from planner.clearance import least_clearances
from planner.kinematics import tip_position
from planner.reach import default_environment
from planner.sampling import random_feasible_configs
from service.cli.demo import free_port
from service.protocol import messages
from service.protocol.transport import default_prefix, make_config, open_session

ROOT = Path(__file__).resolve().parent.parent

#: Child: build one planner and print the constructor's time (s) and what the cache did.
BUILD = """
import json, sys, time
import planner
from planner import nlp
model = planner.load_model(sys.argv[1])
t0 = time.perf_counter()
planner.ReachPlanner(model)
counts = nlp.cache_counts() if hasattr(nlp, "cache_counts") else {}
print(json.dumps({"build": time.perf_counter() - t0, **counts}))
"""
IMPORT = "import time; t0 = time.perf_counter(); import planner; print(time.perf_counter() - t0)"


def child_env(tree: Path, cache: Path) -> dict:
    """The children's environment: ``tree`` on the path, ``cache`` as the compiled-code cache, bytecode kept."""
    env = {**os.environ, "PYTHONPATH": str(tree), "CONTINUUM_CACHE": str(cache)}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run(args, env, timeout=600) -> str:
    """Run a child in its tree (``python -c`` and ``-m`` put the working directory first on the path)."""
    out = subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout, cwd=env["PYTHONPATH"])
    if out.returncode not in (0, 1):
        raise RuntimeError(f"{' '.join(args[:4])}... exited with {out.returncode}: {out.stderr[-2000:]}")
    return out.stdout


def build_time(model: str, env: dict) -> dict:
    return json.loads(run([sys.executable, "-c", BUILD, model], env).splitlines()[-1])


def reach_goal(model: str) -> np.ndarray:
    """The tip of a feasible shape clear of the model's mount (fixed seed)."""
    robot = planner.load_robot(model)
    mount = default_environment(robot)
    configs = random_feasible_configs(robot, 50, np.random.default_rng(3))
    return tip_position(robot, configs[least_clearances(robot, mount, configs) >= 0.0][0])


def reach_wall(model: str, goal, env: dict) -> float:
    x, y, z = (f"{v:.6f}" for v in goal)
    t0 = time.perf_counter()
    run([sys.executable, "-m", "service.cli", "reach", "--model", model, "--x", x, "--y", y, "--z", z], env)
    return time.perf_counter() - t0


def serve_first_answer(model: str, goal, env: dict) -> float:
    """Seconds from starting ``continuum serve`` until it answers a plan-only reach request."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(make_config(listen=[endpoint]))
    key = f"{default_prefix(planner.load_model(model).name)}/plan"
    request = {"id": "startup", "kind": "reach", "goal": {"position": [float(v) for v in goal]}, "timeout": 10.0}
    payload = messages.encode(request)
    cmd = [sys.executable, "-m", "service.cli", "-q", "serve", "--model", model, "--connect", endpoint]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, env=env, cwd=env["PYTHONPATH"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        while True:
            for reply in session.get(key, payload=payload, timeout=10.0):
                if reply.ok is not None:
                    answer = messages.decode(reply.ok.payload.to_bytes())
                    if answer.get("status") != "solved":
                        raise RuntimeError(f"{model}: the service answered {answer}")
                    return time.perf_counter() - t0
            if proc.poll() is not None:
                raise RuntimeError(f"continuum serve exited with {proc.returncode}: {proc.stderr.read()[-2000:]}")
            if time.perf_counter() - t0 > 120:
                raise RuntimeError("continuum serve did not answer within 120 s")
            time.sleep(0.01)
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        session.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", default=",".join(planner.available_models()), help="comma-separated models")
    parser.add_argument("--repeat", type=int, default=3, help="fresh processes per figure (the median is shown)")
    parser.add_argument("--tree", type=Path, default=ROOT, help="planner source tree the children run on")
    args = parser.parse_args(argv)
    started = start_run(argv)
    args.tree = args.tree.resolve()
    models = [m for m in args.models.split(",") if m]
    scratch = Path(tempfile.mkdtemp(prefix="continuum-startup-"))
    rows = []
    try:
        no_cache = child_env(args.tree, scratch / "none")
        imports = [float(run([sys.executable, "-c", IMPORT], no_cache)) for _ in range(args.repeat)]
        for model in models:
            cold = [
                build_time(model, child_env(args.tree, scratch / f"cold-{model}-{k}"))["build"]
                for k in range(args.repeat)
            ]
            env = child_env(args.tree, scratch / f"cold-{model}-0")
            warm_runs = [build_time(model, env) for _ in range(args.repeat)]
            goal = reach_goal(model)
            reach_wall(model, goal, env)  # (the first run may compile nothing: continuum reach uses no C)
            walls = [reach_wall(model, goal, env) for _ in range(args.repeat)]
            serve = [serve_first_answer(model, goal, env) for _ in range(args.repeat)]
            rows.append(
                {
                    "model": model,
                    "cold": statistics.median(cold),
                    "warm": statistics.median(r["build"] for r in warm_runs),
                    "loaded": warm_runs[-1].get("loaded", 0),
                    "reach": statistics.median(walls),
                    "serve": statistics.median(serve),
                }
            )
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"start-up benchmark: tree {args.tree}; median of {args.repeat}\n")
    print(f"`import planner`: {statistics.median(imports):.2f} s\n")
    print(
        "| model | build, cold cache | build, warm cache | libraries loaded | `continuum reach` wall, warm "
        "| `continuum serve` to first answer |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['model']} | {r['cold']:.2f} s | {r['warm']:.2f} s | {r['loaded']} | {r['reach']:.2f} s "
            f"| {r['serve']:.2f} s |"
        )
    print()
    print(machine_footer(started))
    return 0


if __name__ == "__main__":
    sys.exit(main())
