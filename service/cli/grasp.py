"""The grasp command: wrap the trunk around a cylinder and plan the approach (text, JSON, PNG, CSV)."""

from __future__ import annotations

import math

import numpy as np

import planner
from planner.grasp import CONTACT_BAND, GraspGoal, GraspPlanner
from service.cli.common import (
    add_config_option,
    add_deg_option,
    add_environment_option,
    add_json_option,
    add_model_option,
    angle,
    check_output_paths,
    config_rows,
    emit,
    environment_arg,
    fmt_config,
    fmt_lengths,
    load_robot_arg,
    tolist,
)


def _sections(robot, numbers):
    """1-based ``--sections`` numbers -> 0-based indices (None: the default)."""
    if numbers is None:
        return None
    out = []
    for number in numbers:
        if not 1 <= number <= robot.n_sections:
            raise planner.InvalidInputError(
                f"sections: numbered 1..{robot.n_sections} from the base for {robot.name}, got {number}"
            )
        out.append(number - 1)
    return tuple(out)


def cmd_grasp(args) -> int:
    """Cylinder -> wrapping shape inside every limit, and the approach trajectory."""
    from planner import trajio
    from planner.grasp import plot_grasp

    check_output_paths(args.plot, args.output)
    robot = load_robot_arg(args)
    goal = GraspGoal(
        args.center,
        args.axis,
        args.radius,
        height=args.height,
        sections=_sections(robot, args.sections),
        clearance=args.clearance,
        max_wrap=angle(args.max_wrap, "max-wrap", args.deg) if args.max_wrap is not None else 2 * math.pi,
    )
    start = None
    if args.start_config is not None:
        start = planner.MotionState.at_rest_config(
            robot, config_rows(robot, args.start_config, "start-config", args.deg)
        )
    # One solve per process: compiling the NLPs to C would not pay off.
    result = GraspPlanner(robot, rate_hz=args.rate, jit=False, environment=environment_arg(args)).solve(goal, start)
    written = []
    if args.plot:
        written.append(str(plot_grasp(args.plot, robot, goal, result)))
    if args.output and result.approach is not None:
        written.append(str(trajio.write_csv(args.output, robot, result.approach)))
    approach = result.approach
    payload = {
        "model": robot.name,
        "status": str(result.status),
        "reason": result.reason,
        "wrap_angle": result.wrap_angle,
        "clearance": result.clearance,
        "contact_band": CONTACT_BAND,
        "config": tolist(result.config),
        "section_lengths": tolist(result.section_lengths),
        "cable_lengths": tolist(result.cable_lengths),
        "approach_duration": None if approach is None else approach.duration,
        "solve_time": result.solve_time,
        "files": written,
    }
    lines = [
        f"model {robot.name}: {result.status}: {result.reason}",
        fmt_config(robot, result.config),
        f"wrap angle:        {np.degrees(result.wrap_angle):.1f} deg (centreline within trunk radius + "
        f"{CONTACT_BAND * 1e3:g} mm of the surface)",
        f"clearance:         {result.clearance * 1e3:.2f} mm (trunk surface to object surface, the least along the "
        f"trunk; asked {goal.clearance * 1e3:g} mm)",
        fmt_lengths(robot, result.cable_lengths, "cable lengths at the actuators (tangled):"),
        "approach:          "
        + ("none" if approach is None else f"{approach.duration:.3f} s, {approach.n_samples} samples"),
        f"solve time:        {result.solve_time:.2f} s",
        *(f"wrote {p}" for p in written),
    ]
    if args.output and approach is None:
        lines.append(f"{args.output} not written: there is no approach trajectory")
    emit(args, payload, "\n".join(lines))
    return 0 if result.success else 1


def register(sub) -> None:
    """Add the grasp command to the ``continuum`` parser."""
    p = sub.add_parser("grasp", help="cylinder -> whole-arm wrap inside every limit, and the approach (IPOPT)")
    add_model_option(p)
    p.add_argument(
        "--center", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"), help="a point on the axis (m)"
    )
    p.add_argument("--axis", nargs=3, type=float, required=True, metavar=("AX", "AY", "AZ"), help="axis direction")
    p.add_argument("--radius", type=float, required=True, help="cylinder radius (m)")
    p.add_argument(
        "--height", type=float, help="cylinder length along the axis, centred on --center (m; default: unbounded)"
    )
    p.add_argument(
        "--sections",
        nargs="+",
        type=int,
        metavar="J",
        help="the sections that may wrap, numbered 1..n from the base, consecutive, ending with the last "
        "(default: all but the first)",
    )
    p.add_argument(
        "--clearance",
        type=float,
        default=0.002,
        help="gap kept between trunk and object everywhere along the trunk (m, below the 0.005 contact band; "
        "default 0.002)",
    )
    p.add_argument("--max-wrap", type=float, help="largest bend of the wrapping sections (rad; default one turn)")
    add_config_option(
        p,
        "--start-config",
        "start configuration of one section (m, 1/m, rad); repeat per section (default: straight mid-length)",
    )
    add_deg_option(p, "--max-wrap and PHI of --start-config")
    p.add_argument("--rate", type=float, default=500.0, help="approach sample rate in Hz (default: 500)")
    p.add_argument("--plot", help="write a picture of the object, the wrap and the approach to this PNG file")
    p.add_argument("-o", "--output", help="write the approach trajectory to this CSV file")
    add_environment_option(p)
    add_json_option(p)
    p.set_defaults(func=cmd_grasp)
