"""Shape commands: models, check-model, fk, ik-lengths, tangle, untangle, limits."""

from __future__ import annotations

import sys

import numpy as np

import planner
from planner import limits
from planner.errors import InvalidInputError
from planner.modelfile import read_toml
from service.cli.common import (
    add_config_option,
    add_deg_option,
    add_json_option,
    add_model_option,
    angle,
    config_rows,
    emit,
    fmt_config,
    fmt_lengths,
    load_robot_arg,
    per_section,
    tolist,
)


def _lengths_option(parser, help_text: str) -> None:
    parser.add_argument("--lengths", nargs="+", type=float, action="append", metavar="L", help=help_text)


def _warn(command: str, problems: list[str], what: str) -> None:
    for problem in problems:
        print(f"continuum {command}: warning: {what}: {problem}", file=sys.stderr)


def cmd_models(args) -> int:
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
    emit(args, {"models": rows}, text)
    return 0


def cmd_check_model(args) -> int:
    model = planner.load_model(args.file, allow_implausible=True)
    warnings = planner.plausibility_warnings(model, read_toml(model.source, "model file"))
    robot = planner.Robot(model)  # refuses an empty feasible set, saying why
    lo, hi = robot.tangled_range()
    sections = []
    reach = f"reach {robot.straight_reach:.4g} m"
    if robot.straight_reach < robot.reach - 1e-12:
        reach += (
            f" (the actuator travel limits stop the straight tip there; {robot.reach:.4g} m with every section "
            "at length_max)"
        )
    lines = [
        f"model {model.name} ({model.source}): {model.n_sections} {model.sections[0].actuation} sections, "
        f"{model.n_cables} cables each; {reach}"
    ]
    for j, section in enumerate(model.sections):
        row = limits.limits_summary(section)
        row.update(
            connector=section.connector,
            actuator_min=section.actuator_min,
            actuator_max=section.actuator_max,
            tangled_range=[float(lo[j].min()), float(hi[j].max())],
            velocity_max=section.velocity_max,
            acceleration_max=section.acceleration_max,
            jerk_max=section.jerk_max,
        )
        sections.append(row)
        travel = (
            f"actuator travel {section.actuator_min}..{section.actuator_max} m"
            if section.actuator_min is not None or section.actuator_max is not None
            else "no actuator travel limit"
        )
        lines += [
            f"section {j + 1} {section.name}: d = {section.radius:g} m, lengths {section.length_min:g}.."
            f"{section.length_max:g} m, connector {section.connector:g} m"
            + (f", {section.guides} guides" if section.is_tendon else ""),
            f"  kappa_max {row['kappa_max']:.5f} 1/m (theta {np.degrees(row['theta_kappa_max']):.1f} deg at "
            f"s = {row['s_kappa_max']:.4f} m), kappa_2max {row['kappa_2max']:.5f} 1/m; s range straight "
            f"{row['s_range_straight'][0]:.4g}..{row['s_range_straight'][1]:.4g} m",
            f"  tangled lengths at the actuators {lo[j].min():.4g}..{hi[j].max():.4g} m; {travel}",
            f"  rate limits {section.velocity_max:g} m/s, {section.acceleration_max:g} m/s^2, "
            f"{section.jerk_max:g} m/s^3",
        ]
    lines += [f"warning: {w}" for w in warnings] or ["no warnings: every value is plausible in SI units"]
    emit(
        args,
        {
            "model": model.name,
            "source": model.source,
            "reach": robot.straight_reach,
            "reach_section_lengths": tolist(robot.straight_reach_lengths),
            "reach_at_length_max": robot.reach,
            "sections": sections,
            "warnings": warnings,
        },
        "\n".join(lines),
    )
    return 1 if warnings else 0


def cmd_fk(args) -> int:
    robot = load_robot_arg(args)
    notes: list[str] = []
    config = config_rows(robot, args.config, "config", args.deg, notes)
    T = planner.tip_transform(robot, config)
    lengths = planner.section_lengths_from_configs(robot, config)
    cables = planner.tangle(robot, lengths)
    _warn("fk", planner.section_length_violations(robot, lengths), "the shape is outside the limits")
    payload = {
        "model": robot.name,
        "config": tolist(config),
        "tip_transform": tolist(T),
        "tip_position": tolist(T[:3, 3]),
        "tip_direction": tolist(T[:3, 2]),
        "section_lengths": tolist(lengths),
        "cable_lengths": tolist(cables),
    }
    text = "\n".join(
        [
            f"model {robot.name}",
            fmt_config(robot, config),
            *notes,
            f"tip position [m]:  {np.array2string(T[:3, 3], precision=5)}",
            f"tip direction:     {np.array2string(T[:3, 2], precision=5)}",
            fmt_lengths(robot, lengths, "section lengths (untangled):"),
            fmt_lengths(robot, cables, "cable lengths at the actuators (tangled):"),
        ]
    )
    emit(args, payload, text)
    return 0


def cmd_ik_lengths(args) -> int:
    robot = load_robot_arg(args)
    lengths = per_section(robot, args.lengths, "lengths", robot.n_cables)
    config = planner.configs_from_section_lengths(robot, lengths)
    _warn("ik-lengths", planner.section_length_violations(robot, lengths), "the lengths are outside the limits")
    payload = {"model": robot.name, "section_lengths": tolist(lengths), "config": tolist(config)}
    emit(args, payload, f"model {robot.name}\n" + fmt_config(robot, config))
    return 0


def cmd_tangle(args) -> int:
    robot = load_robot_arg(args)
    lengths = per_section(robot, args.lengths, "lengths", robot.n_cables)
    cables = planner.tangle(robot, lengths)
    _warn("tangle", planner.section_length_violations(robot, lengths), "the section lengths are outside the limits")
    payload = {"model": robot.name, "section_lengths": tolist(lengths), "cable_lengths": tolist(cables)}
    emit(args, payload, fmt_lengths(robot, cables, f"model {robot.name}\ncable lengths at the actuators:"))
    return 0


def cmd_untangle(args) -> int:
    robot = load_robot_arg(args)
    cables = per_section(robot, args.lengths, "lengths", robot.n_cables)
    lengths = planner.untangle(robot, cables)
    config = planner.configs_from_section_lengths(robot, lengths)
    _warn("untangle", planner.limit_violations(robot, cables), "the measured lengths are outside the limits")
    payload = {
        "model": robot.name,
        "cable_lengths": tolist(cables),
        "section_lengths": tolist(lengths),
        "config": tolist(config),
    }
    text = "\n".join(
        [fmt_lengths(robot, lengths, f"model {robot.name}\nsection lengths (untangled):"), fmt_config(robot, config)]
    )
    emit(args, payload, text)
    return 0


def _limits_sections(robot, key) -> list:
    if key is None:
        return list(robot.sections)
    for section in robot.sections:
        if section.name == key:
            return [section]
    if key.strip().isdigit() and 1 <= int(key) <= robot.n_sections:
        return [robot.sections[int(key) - 1]]
    names = ", ".join(s.name for s in robot.sections)
    raise InvalidInputError(
        f"section: {key!r} is not a section of {robot.name}; give 1..{robot.n_sections} or a name ({names})"
    )


def _finite_or_none(x):
    x = float(x)
    return x if np.isfinite(x) else None


def _deg_list(angles) -> str:
    return ", ".join(f"{np.degrees(a):.6g}" for a in angles)


def cmd_limits(args) -> int:
    robot = load_robot_arg(args)
    sections = _limits_sections(robot, args.section)
    if args.kappa is not None and args.phi is None:
        raise InvalidInputError("kappa: --kappa needs --phi (the range of s depends on the bending direction)")
    phi = None if args.phi is None else angle(args.phi, "phi", args.deg)
    rows, lines = [], [f"model {robot.name}"]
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
            shown = f"{np.degrees(phi):g} deg"
            lines.append(
                f"  at phi = {shown}: kappa_max {at['kappa_max']:.5f} 1/m at s = {at['s_kappa_max']:.5f} m, "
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
                where = f"  at kappa = {args.kappa:g} 1/m, phi = {shown}: "
                lines.append(
                    where + f"s from {lo:.5f} to {hi:.5f} m"
                    if ok
                    else where + f"not achievable (kappa_max at this phi is {at['kappa_max']:.5f} 1/m)"
                )
        rows.append(row)
    emit(args, {"model": robot.name, "sections": rows}, "\n".join(lines))
    return 0


def register(sub) -> None:
    """Add the shape commands to the ``continuum`` parser."""
    p = sub.add_parser("models", help="list the shipped robot models")
    add_json_option(p)
    p.set_defaults(func=cmd_models)

    p = sub.add_parser(
        "check-model",
        help="load a model file and print its derived limits and any unit slips (exit 1 on warnings)",
    )
    p.add_argument("file", help="model TOML file (or a shipped model name)")
    add_json_option(p)
    p.set_defaults(func=cmd_check_model)

    p = sub.add_parser("fk", help="forward kinematics: (s, kappa, phi) per section -> tip frame and lengths")
    add_model_option(p)
    add_config_option(p, "--config", "one section's configuration (m, 1/m, rad); repeat once per section, base first")
    add_deg_option(p, "PHI")
    add_json_option(p)
    p.set_defaults(func=cmd_fk)

    p = sub.add_parser("ik-lengths", help="section (untangled) lengths -> (s, kappa, phi) per section")
    add_model_option(p)
    _lengths_option(p, "one section's N cable lengths (m); repeat once per section, base first")
    add_json_option(p)
    p.set_defaults(func=cmd_ik_lengths)

    p = sub.add_parser("tangle", help="section (untangled) lengths -> cable lengths at the actuators")
    add_model_option(p)
    _lengths_option(p, "one section's N untangled lengths (m); repeat once per section, base first")
    add_json_option(p)
    p.set_defaults(func=cmd_tangle)

    p = sub.add_parser("untangle", help="cable lengths at the actuators -> section lengths and shape")
    add_model_option(p)
    _lengths_option(p, "one section's N measured cable lengths (m); repeat once per section, base first")
    add_json_option(p)
    p.set_defaults(func=cmd_untangle)

    p = sub.add_parser("limits", help="actuator-length limits per section: kappa_max, theta_max, s range")
    add_model_option(p)
    p.add_argument("--section", metavar="K", help="only this section: 1-based index or name (default: all)")
    p.add_argument("--phi", type=float, metavar="PHI", help="also report the limits in this bending direction (rad)")
    p.add_argument("--kappa", type=float, metavar="K", help="with --phi: range of s at this curvature (1/m)")
    add_deg_option(p, "--phi")
    add_json_option(p)
    p.set_defaults(func=cmd_limits)
