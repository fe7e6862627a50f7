"""Planning commands: reach (one tip goal) and trajectory (a goals file to setpoint files)."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

import planner
from service.cli.common import (
    DEFAULT_MODEL,
    InterruptedWorkError,
    add_config_option,
    add_deg_option,
    add_environment_option,
    add_json_option,
    add_model_option,
    add_rerun_options,
    check_output_paths,
    check_rerun_args,
    config_rows,
    emit,
    environment_arg,
    fmt_config,
    fmt_lengths,
    load_robot_arg,
    tolist,
)

#: How the reach text names what answered (:attr:`planner.ReachResult.solver`).
SOLVER_WORDS = {
    "fast": "answered by the fast path",
    "ipopt": "answered by IPOPT",
    "start": "the start kept: no solve improved on it",
}


def solver_words(result) -> str:
    """``"12 iterations, answered by the fast path"``: the iterations of every solve (fast path and IPOPT) and
    what produced the answer's configuration."""
    iterations = f"{result.iterations} iteration{'s' * (result.iterations != 1)}"
    return f"{iterations}, {SOLVER_WORDS.get(result.solver, result.solver)}"


def cmd_reach(args) -> int:
    """Tip goal -> section configurations inside every limit."""
    want_rerun = check_rerun_args(args)
    robot = load_robot_arg(args)
    environment = environment_arg(args)
    goal = planner.TipGoal((args.x, args.y, args.z), direction=args.direction)
    start = None if args.start_config is None else config_rows(robot, args.start_config, "start-config", args.deg)
    # One solve per process: compiling the NLP to C (about a second) would not pay off.
    result = planner.ReachPlanner(robot, environment=environment, jit=False).solve(goal, start)
    payload = {
        "model": robot.name,
        "status": str(result.status),
        "message": result.message,
        "config": tolist(result.config),
        "section_lengths": tolist(result.section_lengths),
        "cable_lengths": tolist(result.cable_lengths),
        "tip_position": tolist(result.tip_position),
        "tip_direction": tolist(result.tip_direction),
        "position_error": result.position_error,
        "direction_error": result.direction_error,
        "solve_time": result.solve_time,
        "iterations": result.iterations,
        "solver": result.solver,
        "clearance": None if result.clearance == float("inf") else result.clearance,
    }
    lines = [
        f"model {robot.name}: {result.status}: {result.message}",
        fmt_config(robot, result.config),
        f"tip position [m]:  {np.array2string(result.tip_position, precision=5)}",
        f"position error:    {result.position_error:.3g} m",
    ]
    if result.clearance != float("inf"):
        lines.append(f"clearance:         {result.clearance * 1e3:.2f} mm from the environment (margins included)")
    if result.direction_error is not None:
        lines.append(f"direction error:   {np.degrees(result.direction_error):.4f} deg")
    lines += [
        fmt_lengths(robot, result.cable_lengths, "cable lengths at the actuators (tangled):"),
        f"solve time:        {result.solve_time * 1e3:.2f} ms ({solver_words(result)})",
    ]
    if want_rerun:
        from planner import view

        shown = planner.reach.default_environment(robot) if environment is None else environment
        rrd = view.record_reach(args.rerun, robot, result, goal, spawn=args.rerun_spawn, environment=shown)
        if rrd is not None:
            lines.append(f"wrote {rrd}")
    emit(args, payload, "\n".join(lines))
    return 0 if result.status == planner.ReachStatus.SOLVED else 1


def cmd_trajectory(args) -> int:
    """Goals file -> reach plans -> one checked trajectory -> CSV (+ NPZ, PNG)."""
    check_output_paths(args.output, args.npz, args.plot)
    want_rerun = check_rerun_args(args)
    robot, environment, goal_list, start = _trajectory_inputs(args)
    work = _TrajectoryWork()
    try:
        motion, plan = _plan_goals(args, robot, environment, goal_list, start)
        if not _writable(plan):
            return 1
        shown = motion.reach.environment if environment is None else environment
        _write_trajectory(args, robot, plan.trajectory, goal_list[: plan.reached], shown, want_rerun, work)
    except KeyboardInterrupt:
        wanted = [p for p in (args.output, args.npz, args.plot, args.rerun) if p]
        missing = [str(p) for p in wanted if str(p) not in work.written]
        done = f"written: {', '.join(work.written)}" if work.written else "nothing was written"
        raise InterruptedWorkError(
            f"interrupted while {work.stage}; {done}; not written: {', '.join(missing)}"
        ) from None
    _report_trajectory(args, robot, plan, len(goal_list), work.written)
    return 0


def _trajectory_inputs(args):
    """The robot (the goals file's unless ``--model``), environment, goals and start state of ``continuum
    trajectory``; warns when ``--pass-through`` cannot change the motion."""
    goals = planner.load_goals(args.goals)
    if args.model is None:
        args.model = goals.model_ref or DEFAULT_MODEL
    robot = load_robot_arg(args)
    environment = environment_arg(args)
    goal_list = goals.goals_for(robot)
    start = None
    if args.start_config is not None:
        start = planner.MotionState.at_rest_config(
            robot, config_rows(robot, args.start_config, "start-config", args.deg)
        )
    if args.pass_through and len(goal_list) > 1 and all(g.dwell > 0 for g in goal_list[:-1]):
        print(
            "continuum trajectory: warning: --pass-through does nothing here: every goal but the last has a "
            "dwell, so the motion stops at each of them",
            file=sys.stderr,
        )
    return robot, environment, goal_list, start


def _plan_goals(args, robot, environment, goal_list, start):
    """The motion planner and its plan through the goals, with a progress bar of the goals reach-planned."""
    from tqdm import tqdm

    bar = tqdm(total=len(goal_list), desc="reach goals", unit="goal", file=sys.stderr, disable=None, delay=0.5)
    try:
        # Compiling the NLP to C (1-2.5 s) pays off only over many solves.
        motion = planner.MotionPlanner(
            robot, rate_hz=args.rate, environment=environment, jit=None if len(goal_list) >= 200 else False
        )
        plan = motion.plan(
            start,
            goal_list,
            pass_through=args.pass_through,
            allow_partial=args.allow_partial,
            on_goal=lambda _i, _r: bar.update(1),
        )
    finally:
        bar.close()
    return motion, plan


def _writable(plan) -> bool:
    """Whether the plan has a trajectory to write; says why not (or what it left out) on stderr."""
    if plan.trajectory_status is not None:
        print(
            f"continuum trajectory: trajectory failed ({plan.trajectory_status}): {plan.message}; nothing written",
            file=sys.stderr,
        )
        return False
    if plan.status != "solved":
        print(f"continuum trajectory: {plan.message}", file=sys.stderr)
        if plan.trajectory is None:
            hint = "nothing written (use --allow-partial to keep the goals reached)"
            print(f"continuum trajectory: {hint}", file=sys.stderr)
            return False
    return True


@dataclass
class _TrajectoryWork:
    """What ``continuum trajectory`` is doing and the files it has written so far (told when interrupted)."""

    stage: str = "reach-planning the goals"
    written: list[str] = field(default_factory=list)


def _write_trajectory(args, robot, traj, reached_goals, environment, want_rerun, work: _TrajectoryWork) -> None:
    """Write the CSV and, when asked, the NPZ, the plot and the Rerun recording, noting each in ``work``."""
    from tqdm import tqdm

    from planner import plots, trajio

    work.stage = f"writing {args.output}"
    with tqdm(total=traj.n_samples, desc="write csv", unit="row", file=sys.stderr, disable=None, delay=0.5) as wbar:
        work.written.append(str(trajio.write_csv(args.output, robot, traj, progress=wbar.update)))
    if args.npz:
        work.stage = f"writing {args.npz}"
        work.written.append(str(trajio.write_npz(args.npz, robot, traj)))
    if args.plot:
        work.stage = f"plotting {args.plot}"
        work.written.append(
            str(plots.plot_trajectory(args.plot, robot, traj, goals=reached_goals, environment=environment))
        )
    if want_rerun:
        from planner import view

        work.stage = f"recording {args.rerun or 'to the Rerun viewer'}"
        rrd = view.record_trajectory(
            args.rerun, robot, traj, goals=reached_goals, spawn=args.rerun_spawn, environment=environment
        )
        if rrd is not None:
            work.written.append(str(rrd))


def _report_trajectory(args, robot, plan, n_goals: int, written: list[str]) -> None:
    """Print what was planned and written (as text, or JSON with ``--json``)."""
    traj = plan.trajectory
    payload = {
        "model": robot.name,
        "status": str(plan.status),
        "goals": n_goals,
        "reached": plan.reached,
        "duration": traj.duration,
        "samples": traj.n_samples,
        "rate_hz": traj.rate_hz,
        "position_errors": [float(r.position_error) for r in plan.reaches[: plan.reached]],
        "via": plan.via,
        "files": written,
    }
    text = "\n".join(
        [
            f"model {robot.name}: {plan.message}",
            f"trajectory: {traj.duration:.3f} s, {traj.n_samples} samples at {traj.rate_hz:g} Hz",
            *(f"wrote {p}" for p in written),
        ]
    )
    emit(args, payload, text)


def _start_option(parser) -> None:
    add_config_option(
        parser,
        "--start-config",
        "start configuration of one section (m, 1/m, rad); repeat per section (default: straight mid-length)",
    )
    add_deg_option(parser, "PHI of --start-config")


def register(sub) -> None:
    """Add the planning commands to the ``continuum`` parser."""
    p = sub.add_parser("reach", help="tip goal -> section configurations inside every limit (IPOPT)")
    add_model_option(p)
    p.add_argument("--x", type=float, required=True, help="goal tip position x (m, base frame)")
    p.add_argument("--y", type=float, required=True, help="goal tip position y (m)")
    p.add_argument("--z", type=float, required=True, help="goal tip position z (m)")
    p.add_argument(
        "--direction",
        nargs=3,
        type=float,
        metavar=("DX", "DY", "DZ"),
        help="also reach this tip tangent direction (any length, normalised)",
    )
    _start_option(p)
    add_environment_option(p)
    add_rerun_options(p)
    add_json_option(p)
    p.set_defaults(func=cmd_reach)

    p = sub.add_parser("trajectory", help="goals file -> reach plans -> jerk-limited trajectory (CSV, NPZ, PNG)")
    add_model_option(p, default=None)
    p.add_argument("--goals", required=True, help="TOML goals file ([[goals]] position = [x, y, z] in m, ...)")
    p.add_argument("--rate", type=float, default=500.0, help="sample rate in Hz (default: 500)")
    p.add_argument("-o", "--output", required=True, help="CSV file to write (t, goal, shapes, lengths, setpoints, tip)")
    p.add_argument("--npz", help="also write every array to this .npz file")
    p.add_argument("--plot", help="also write an overview plot to this PNG file")
    _start_option(p)
    p.add_argument("--pass-through", action="store_true", help="pass intermediate goals without stopping")
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="when a goal is unreachable, still write the trajectory through the goals before it",
    )
    add_environment_option(p)
    add_rerun_options(p)
    add_json_option(p)
    p.set_defaults(func=cmd_trajectory)
