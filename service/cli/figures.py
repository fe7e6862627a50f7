"""The plot command: the paper's figures (Figs. 5-10), a multi-section workspace view and a backbone view."""

from __future__ import annotations

import planner
from planner.errors import InvalidInputError
from service.cli.common import (
    add_config_option,
    add_deg_option,
    add_json_option,
    check_output_paths,
    config_rows,
    emit,
    environment_arg,
    load_robot_arg,
)

#: Figures of one section (the paper's), and of the whole robot.
SECTION_FIGURES = ("fig5", "fig6", "fig7", "fig8", "fig9", "fig10")
ROBOT_FIGURES = ("workspace", "backbone")
#: Default model of each kind of figure.
PAPER_MODEL = "paper-section"
ROBOT_MODEL = "air-octor"


def _section(robot, key):
    if key is None:
        return robot.sections[0]
    for section in robot.sections:
        if section.name == key:
            return section
    if key.strip().isdigit() and 1 <= int(key) <= robot.n_sections:
        return robot.sections[int(key) - 1]
    names = ", ".join(s.name for s in robot.sections)
    raise InvalidInputError(
        f"section: {key!r} is not a section of {robot.name}; give 1..{robot.n_sections} or a name ({names})"
    )


def _refuse(args, figure: str, options: tuple[str, ...]) -> None:
    """Refuse options that the figure does not use (rather than ignore them)."""
    for option in options:
        if getattr(args, option.replace("-", "_")) is not None:
            raise InvalidInputError(f"--{option}: not used by {figure}")


def cmd_plot(args) -> int:
    """Draw one figure to a PNG and say what it drew."""
    from planner import figures

    check_output_paths(args.output)
    figure = args.figure
    if args.model is None:
        args.model = PAPER_MODEL if figure in SECTION_FIGURES else ROBOT_MODEL
    robot = load_robot_arg(args)
    if args.deg and figure != "backbone":
        raise InvalidInputError(f"--deg: only the backbone figure takes angles, not {figure}")
    if figure != "workspace":
        _refuse(args, figure, ("environment",))
    if figure in SECTION_FIGURES:
        _refuse(args, figure, ("config", "samples", "seed", "voxel"))
        if args.radii is not None and figure != "fig10":
            raise InvalidInputError(f"--radii: only fig10 draws two radii, not {figure}")
        section = _section(robot, args.section)
        extra = {} if args.radii is None else {"radii": tuple(args.radii)}
        result = figures.PAPER_FIGURES[figure](section, args.output, **extra)
        subject = f"{robot.name}, section {robot.sections.index(section) + 1} of {robot.n_sections}"
    elif figure == "workspace":
        _refuse(args, figure, ("config", "section", "radii"))
        chosen = (("samples", args.samples), ("seed", args.seed), ("voxel", args.voxel))
        options = {key: value for key, value in chosen if value is not None}
        result = figures.workspace_view(robot, args.output, environment=environment_arg(args), **options)
        subject = robot.name
    else:
        _refuse(args, figure, ("section", "radii", "samples", "seed", "voxel"))
        config = config_rows(robot, args.config, "config", args.deg)
        result = figures.backbone_view(robot, config, args.output)
        subject = robot.name
    payload = {
        "figure": result.name,
        "model": robot.name,
        "path": str(result.path),
        "title": result.title,
        "series": {key: list(value.shape) for key, value in result.series.items()},
    }
    emit(args, payload, f"wrote {result.path}: {result.title} [{subject}]")
    return 0


def register(sub) -> None:
    """Add the ``plot`` command to the ``continuum`` parser."""
    p = sub.add_parser(
        "plot",
        help="draw a figure to a PNG: the paper's Figs. 5-10, a workspace view or a backbone view",
        description=(
            "fig5: length cube, kappa isosurface, extreme corners; fig6: kappa_max(phi) and fixed-s curves; "
            "fig7: kappa_max(s, phi); fig8: the most bent trunks swept over phi; fig9: s range over phi and kappa; "
            "fig10: single-section workspace for two radii; workspace: sampled tips of the whole robot and their "
            "envelope (clear of the model's environment, or --environment); backbone: the shape of one "
            "configuration (--config per section)."
        ),
    )
    p.add_argument("figure", choices=SECTION_FIGURES + ROBOT_FIGURES, metavar="FIGURE", help="which figure")
    p.add_argument("-o", "--output", required=True, metavar="FILE.png", help="PNG file to write")
    p.add_argument(
        "--model",
        default=None,
        help=(
            f"model name ({', '.join(planner.available_models())}) or TOML file "
            f"(default: {PAPER_MODEL} for fig5..fig10, {ROBOT_MODEL} otherwise)"
        ),
    )
    p.add_argument(
        "--force", action="store_true", help="load a model file even with values implausible in SI units (mm?)"
    )
    p.add_argument("--section", metavar="K", help="fig5..fig10: the section, 1-based index or name (default: 1)")
    p.add_argument(
        "--radii", nargs=2, type=float, metavar=("D1", "D2"), help="fig10: the two trunk radii (m; default d, 2.25 d)"
    )
    add_config_option(
        p, "--config", "backbone: one section's configuration (m, 1/m, rad); repeat once per section, base first"
    )
    add_deg_option(p, "PHI of --config")
    p.add_argument("--samples", type=int, metavar="N", help="workspace: shapes to sample (default 200000)")
    p.add_argument("--seed", type=int, metavar="S", help="workspace: random seed (default 0)")
    p.add_argument("--voxel", type=float, metavar="V", help="workspace: voxel edge of the envelope (m)")
    p.add_argument(
        "--environment",
        metavar="FILE",
        help="workspace: the environment file the tips keep clear of (default: the model's [environment], else "
        "the base plane as mount; tips whose trunk crosses it are drawn grey and left out of the envelope); "
        "'none' for nothing",
    )
    add_json_option(p)
    p.set_defaults(func=cmd_plot)
