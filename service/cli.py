"""The ``continuum`` command line: a thin layer over the public functions.

Every command takes ``--model`` (a shipped model name or a TOML path), prints a
human-readable answer by default and JSON with ``--json``. Bad input prints one
line saying what was wrong and exits with status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

import numpy as np

import planner
from planner.errors import InvalidInputError

log = logging.getLogger("continuum")

DEFAULT_MODEL = "air-octor"


# ---------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------


def _add_common(parser: argparse.ArgumentParser, *, model: bool = True) -> None:
    if model:
        parser.add_argument(
            "--model",
            default=DEFAULT_MODEL,
            help=f"model name ({', '.join(planner.available_models())}) or TOML file (default: {DEFAULT_MODEL})",
        )
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def _add_lengths_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--lengths", nargs="+", type=float, action="append", metavar="L", help=help_text)


def _per_section(model: planner.RobotModel, rows, what: str, width: int) -> np.ndarray:
    if rows is None:
        raise InvalidInputError(f"{what}: give one --{what} per section ({model.n_sections} for {model.name})")
    if len(rows) != model.n_sections:
        raise InvalidInputError(
            f"{what}: {model.name} has {model.n_sections} sections, got {len(rows)} --{what} options"
        )
    for row in rows:
        if len(row) != width:
            raise InvalidInputError(f"{what}: each --{what} takes {width} numbers, got {len(row)}")
    return np.array(rows, dtype=float)


def _config_arg(args, model) -> np.ndarray:
    config = _per_section(model, args.config, "config", 3)
    if args.deg:
        config[:, 2] = np.radians(config[:, 2])
    return config


def _fmt_config(model, config) -> str:
    lines = [f"{'section':>10} {'s [m]':>10} {'kappa [1/m]':>12} {'phi [deg]':>10} {'theta [deg]':>11}"]
    for section, (s, k, phi) in zip(model.sections, config):
        lines.append(f"{section.name:>10} {s:10.5f} {k:12.5f} {np.degrees(phi):10.3f} {np.degrees(k * s):11.3f}")
    return "\n".join(lines)


def _fmt_lengths(model, lengths, title: str) -> str:
    head = " ".join(f"{f'l{i + 1} [m]':>10}" for i in range(model.n_cables))
    lines = [title, f"{'section':>10} {head}"]
    for section, row in zip(model.sections, lengths):
        lines.append(f"{section.name:>10} " + " ".join(f"{v:10.5f}" for v in row))
    return "\n".join(lines)


def _emit(args, payload: dict, text: str) -> None:
    if args.json:
        print(json.dumps(payload, indent=2))
    else:
        print(text)


def _tolist(a):
    return np.asarray(a).tolist()


# ---------------------------------------------------------------------------
# kinematics commands
# ---------------------------------------------------------------------------


def _cmd_fk(args) -> int:
    model = planner.load_model(args.model)
    config = _config_arg(args, model)
    T = planner.tip_transform(model, config)
    lengths = planner.section_lengths_from_configs(model, config)
    cables = planner.tangle(model, lengths)
    payload = {
        "model": model.name,
        "config": _tolist(config),
        "tip_transform": _tolist(T),
        "tip_position": _tolist(T[:3, 3]),
        "tip_direction": _tolist(T[:3, 2]),
        "section_lengths": _tolist(lengths),
        "cable_lengths": _tolist(cables),
    }
    text = "\n".join(
        [
            f"model {model.name}",
            _fmt_config(model, config),
            f"tip position [m]:  {np.array2string(T[:3, 3], precision=5)}",
            f"tip direction:     {np.array2string(T[:3, 2], precision=5)}",
            _fmt_lengths(model, lengths, "section lengths (untangled):"),
            _fmt_lengths(model, cables, "cable lengths at the actuators (tangled):"),
        ]
    )
    _emit(args, payload, text)
    return 0


def _cmd_ik_lengths(args) -> int:
    model = planner.load_model(args.model)
    lengths = _per_section(model, args.lengths, "lengths", model.n_cables)
    config = planner.configs_from_section_lengths(model, lengths)
    payload = {"model": model.name, "section_lengths": _tolist(lengths), "config": _tolist(config)}
    _emit(args, payload, f"model {model.name}\n" + _fmt_config(model, config))
    return 0


def _cmd_tangle(args) -> int:
    model = planner.load_model(args.model)
    lengths = _per_section(model, args.lengths, "lengths", model.n_cables)
    cables = planner.tangle(model, lengths)
    payload = {"model": model.name, "section_lengths": _tolist(lengths), "cable_lengths": _tolist(cables)}
    _emit(args, payload, _fmt_lengths(model, cables, f"model {model.name}\ncable lengths at the actuators:"))
    return 0


def _cmd_untangle(args) -> int:
    model = planner.load_model(args.model)
    cables = _per_section(model, args.lengths, "lengths", model.n_cables)
    lengths = planner.untangle(model, cables)
    config = planner.configs_from_section_lengths(model, lengths)
    payload = {
        "model": model.name,
        "cable_lengths": _tolist(cables),
        "section_lengths": _tolist(lengths),
        "config": _tolist(config),
    }
    text = "\n".join(
        [_fmt_lengths(model, lengths, f"model {model.name}\nsection lengths (untangled):"), _fmt_config(model, config)]
    )
    _emit(args, payload, text)
    return 0


def _cmd_models(args) -> int:
    rows = []
    for name in planner.available_models():
        model = planner.load_model(name)
        rows.append(
            {
                "name": name,
                "sections": model.n_sections,
                "cables": model.n_cables,
                "actuation": model.sections[0].actuation,
                "description": model.description,
            }
        )
    text = "\n".join(
        f"{r['name']:>14}  {r['sections']} x {r['actuation']:<9} {r['cables']} cables  {r['description']}" for r in rows
    )
    _emit(args, {"models": rows}, text)
    return 0


# ---------------------------------------------------------------------------
# limits command (actuator-length limits, paper Sec. II; planner.limits)
# ---------------------------------------------------------------------------


def _limits_sections(model, key) -> list:
    if key is None:
        return list(model.sections)
    for section in model.sections:
        if section.name == key:
            return [section]
    if key.strip().isdigit() and 1 <= int(key) <= model.n_sections:
        return [model.sections[int(key) - 1]]
    names = ", ".join(s.name for s in model.sections)
    raise InvalidInputError(
        f"section: {key!r} is not a section of {model.name}; give 1..{model.n_sections} or a name ({names})"
    )


def _finite_or_none(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _deg_list(angles) -> str:
    return ", ".join(f"{np.degrees(a):.6g}" for a in angles)


def _cmd_limits(args) -> int:
    from planner import limits

    model = planner.load_model(args.model)
    sections = _limits_sections(model, args.section)
    if args.kappa is not None and args.phi is None:
        raise InvalidInputError("kappa: --kappa needs --phi DEG (the range of s depends on the bending direction)")
    phi = None if args.phi is None else float(np.radians(args.phi))
    rows, lines = [], [f"model {model.name}"]
    for section in sections:
        row = limits.limits_summary(section)
        guides = f", {section.guides} guides" if section.is_tendon else ""
        lines += [
            f"section {section.name} ({section.actuation}, {section.n_cables} cables, "
            f"d = {section.radius:g} m{guides}, "
            f"lengths {section.length_min:g}..{section.length_max:g} m; extremes over phi: {row['method']})",
            f"  kappa_max   {row['kappa_max']:10.5f} 1/m at phi = {_deg_list(row['phi_kappa_max'])} deg; "
            f"s = {row['s_kappa_max']:.5f} m, theta = {np.degrees(row['theta_kappa_max']):.1f} deg",
            f"  kappa_2max  {row['kappa_2max']:10.5f} 1/m at phi = {_deg_list(row['phi_kappa_2max'])} deg; "
            f"s = {row['s_kappa_2max']:.5f} m, theta = {np.degrees(row['theta_kappa_2max']):.1f} deg",
            f"  theta_max   {np.degrees(row['theta_max_range'][0]):.1f} .. "
            f"{np.degrees(row['theta_max_range'][1]):.1f} deg over phi",
            f"  s (straight) {row['s_range_straight'][0]:.5f} .. {row['s_range_straight'][1]:.5f} m",
        ]
        if phi is not None:
            at = {
                "phi": phi,
                "kappa_max": float(limits.kappa_max_at(section, phi)),
                "s_kappa_max": float(limits.s_at_kappa_max(section, phi)),
                "theta_max": float(limits.theta_max_at(section, phi)),
            }
            row["at_phi"] = at
            lines.append(
                f"  at phi = {args.phi:g} deg: kappa_max {at['kappa_max']:.5f} 1/m at s = {at['s_kappa_max']:.5f} m, "
                f"theta_max {np.degrees(at['theta_max']):.1f} deg"
            )
            if args.kappa is not None:
                lo, hi = limits.s_range(section, args.kappa, phi)
                ok = bool(lo <= hi)
                row["at_kappa"] = {
                    "kappa": args.kappa,
                    "phi": phi,
                    "achievable": ok,
                    "s_lo": _finite_or_none(lo),
                    "s_hi": _finite_or_none(hi),
                }
                where = f"  at kappa = {args.kappa:g} 1/m, phi = {args.phi:g} deg: "
                lines.append(
                    where + f"s from {lo:.5f} to {hi:.5f} m"
                    if ok
                    else where + f"not achievable (kappa_max at this phi is {at['kappa_max']:.5f} 1/m)"
                )
        rows.append(row)
    _emit(args, {"model": model.name, "sections": rows}, "\n".join(lines))
    return 0


def _cmd_trajectory(args) -> int:
    """Goals file -> reach plans -> one checked trajectory -> CSV (+ NPZ, PNG)."""
    from tqdm import tqdm

    from planner import trajio

    model = planner.load_robot(args.model)
    goals = planner.load_goals(args.goals)
    goals.goals_for(model)
    start = None
    if args.start_config is not None:
        config = _per_section(model, args.start_config, "start-config", 3)
        if args.deg:
            config[:, 2] = np.radians(config[:, 2])
        start = planner.MotionState.at_rest_config(model, config)
    bar = tqdm(total=len(goals.goals), desc="reach goals", unit="goal", file=sys.stderr, disable=None, delay=0.5)
    try:
        # Compiling the NLP to C (1-2.5 s) pays off only over many solves.
        motion = planner.MotionPlanner(model, rate_hz=args.rate, jit=None if len(goals.goals) >= 200 else False)
        plan = motion.plan(
            start,
            goals.goals,
            pass_through=args.pass_through,
            allow_partial=args.allow_partial,
            on_goal=lambda _i, _r: bar.update(1),
        )
    finally:
        bar.close()
    if plan.trajectory_status is not None:
        print(f"continuum trajectory: trajectory failed ({plan.trajectory_status}): {plan.message}", file=sys.stderr)
        return 1
    if plan.status != "solved":
        print(f"continuum trajectory: {plan.message}", file=sys.stderr)
        if plan.trajectory is None:
            hint = "nothing written (use --allow-partial to keep the goals reached)"
            print(f"continuum trajectory: {hint}", file=sys.stderr)
            return 1
    traj = plan.trajectory
    with tqdm(total=traj.n_samples, desc="write csv", unit="row", file=sys.stderr, disable=None, delay=0.5) as wbar:
        written = [trajio.write_csv(args.output, model, traj, progress=wbar.update)]
    if args.npz:
        written.append(trajio.write_npz(args.npz, model, traj))
    if args.plot:
        written.append(trajio.plot_trajectory(args.plot, model, traj))
    payload = {
        "model": model.name,
        "status": plan.status,
        "goals": len(goals.goals),
        "reached": plan.reached,
        "duration": traj.duration,
        "samples": traj.n_samples,
        "rate_hz": traj.rate_hz,
        "position_errors": [float(r.position_error) for r in plan.reaches[: plan.reached]],
        "files": [str(p) for p in written],
    }
    text = "\n".join(
        [
            f"model {model.name}: {plan.message}",
            f"trajectory: {traj.duration:.3f} s, {traj.n_samples} samples at {traj.rate_hz:g} Hz",
            *(f"wrote {p}" for p in written),
        ]
    )
    _emit(args, payload, text)
    return 0


def _cmd_reach(args) -> int:
    """Tip goal -> section configurations inside every limit (planner.reach)."""
    from planner.reach import ReachPlanner, ReachStatus, TipGoal

    model = planner.load_robot(args.model)
    goal = TipGoal((args.x, args.y, args.z), direction=args.direction)
    start = None if args.start_config is None else _per_section(model, args.start_config, "start-config", 3)
    # One solve per process: compiling the NLP to C (about a second) would not pay off.
    result = ReachPlanner(model, jit=False).solve(goal, start)
    payload = {
        "model": model.name,
        "status": str(result.status),
        "message": result.message,
        "config": _tolist(result.config),
        "section_lengths": _tolist(result.section_lengths),
        "cable_lengths": _tolist(result.cable_lengths),
        "tip_position": _tolist(result.tip_position),
        "tip_direction": _tolist(result.tip_direction),
        "position_error": result.position_error,
        "direction_error": result.direction_error,
        "solve_time": result.solve_time,
        "iterations": result.iterations,
    }
    lines = [
        f"model {model.name}: {result.status}: {result.message}",
        _fmt_config(model, result.config),
        f"tip position [m]:  {np.array2string(result.tip_position, precision=5)}",
        f"position error:    {result.position_error:.3g} m",
    ]
    if result.direction_error is not None:
        lines.append(f"direction error:   {np.degrees(result.direction_error):.4f} deg")
    lines += [
        _fmt_lengths(model, result.cable_lengths, "cable lengths at the actuators (tangled):"),
        f"solve time:        {result.solve_time * 1e3:.2f} ms ({result.iterations} IPOPT iterations)",
    ]
    _emit(args, payload, "\n".join(lines))
    return 0 if result.status == ReachStatus.SOLVED else 1


# ---------------------------------------------------------------------------
# parser
# ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of the ``continuum`` command."""
    parser = argparse.ArgumentParser(
        prog="continuum",
        description="Shape planner for multi-section continuum robots (SI units: m, rad, 1/m, s).",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-v info, -vv debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("models", help="list the shipped robot models")
    _add_common(p, model=False)
    p.set_defaults(func=_cmd_models)

    p = sub.add_parser("fk", help="forward kinematics: (s, kappa, phi) per section -> tip frame and lengths")
    _add_common(p)
    p.add_argument(
        "--config",
        nargs=3,
        type=float,
        action="append",
        metavar=("S", "KAPPA", "PHI"),
        help="one section's configuration (m, 1/m, rad); repeat once per section, base first",
    )
    p.add_argument("--deg", action="store_true", help="PHI is in degrees")
    p.set_defaults(func=_cmd_fk)

    p = sub.add_parser("ik-lengths", help="section (untangled) lengths -> (s, kappa, phi) per section")
    _add_common(p)
    _add_lengths_option(p, "one section's N cable lengths (m); repeat once per section, base first")
    p.set_defaults(func=_cmd_ik_lengths)

    p = sub.add_parser("tangle", help="section (untangled) lengths -> cable lengths at the actuators")
    _add_common(p)
    _add_lengths_option(p, "one section's N untangled lengths (m); repeat once per section, base first")
    p.set_defaults(func=_cmd_tangle)

    p = sub.add_parser("untangle", help="cable lengths at the actuators -> section lengths and shape")
    _add_common(p)
    _add_lengths_option(p, "one section's N measured cable lengths (m); repeat once per section, base first")
    p.set_defaults(func=_cmd_untangle)

    p = sub.add_parser("limits", help="actuator-length limits per section: kappa_max, theta_max, s range")
    _add_common(p)
    p.add_argument("--section", metavar="K", help="only this section: 1-based index or name (default: all)")
    p.add_argument("--phi", type=float, metavar="DEG", help="also report the limits in this bending direction (deg)")
    p.add_argument("--kappa", type=float, metavar="K", help="with --phi: range of s at this curvature (1/m)")
    p.set_defaults(func=_cmd_limits)

    p = sub.add_parser("trajectory", help="goals file -> reach plans -> jerk-limited trajectory (CSV, NPZ, PNG)")
    _add_common(p)
    p.add_argument("--goals", required=True, help="TOML goals file ([[goals]] position = [x, y, z] in m, ...)")
    p.add_argument("--rate", type=float, default=500.0, help="sample rate in Hz (default: 500)")
    p.add_argument("-o", "--output", required=True, help="CSV file to write (t, shapes, lengths, setpoints, tip)")
    p.add_argument("--npz", help="also write every array to this .npz file")
    p.add_argument("--plot", help="also write an overview plot to this PNG file")
    p.add_argument(
        "--start-config",
        nargs=3,
        type=float,
        action="append",
        metavar=("S", "KAPPA", "PHI"),
        help="start configuration of one section (m, 1/m, rad); repeat per section (default: straight mid-length)",
    )
    p.add_argument("--deg", action="store_true", help="PHI of --start-config is in degrees")
    p.add_argument("--pass-through", action="store_true", help="pass intermediate goals without stopping")
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="when a goal is unreachable, still write the trajectory through the goals before it",
    )
    p.set_defaults(func=_cmd_trajectory)

    p = sub.add_parser("reach", help="tip goal -> section configurations inside every limit (IPOPT)")
    _add_common(p)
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
    p.add_argument(
        "--start-config",
        nargs=3,
        type=float,
        action="append",
        metavar=("S", "KAPPA", "PHI"),
        help="start configuration of one section (m, 1/m, rad); repeat per section (default: straight mid-length)",
    )
    p.set_defaults(func=_cmd_reach)

    for register in _EXTRA_COMMANDS:
        register(sub)
    return parser


# Other modules add their sub-commands here: each entry takes the subparsers
# object and registers one or more commands.
def _transport_commands(sub) -> None:
    from service.commands import register

    register(sub)


_EXTRA_COMMANDS: list = [_transport_commands]


def main(argv=None) -> int:
    """Entry point of the ``continuum`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except InvalidInputError as exc:
        print(f"continuum {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
