"""Physics commands: ``continuum export-mjcf`` and the ``--physics`` choice of controller.

``export-mjcf`` writes the MuJoCo model of :mod:`planner.mjcf`. :func:`add_physics_options` and
:func:`controller_factory` give ``controller-sim`` and ``demo`` their ``--physics pd|mujoco`` and
``--gravity`` options: both controllers take the same constructor arguments.
"""

from __future__ import annotations

import functools

from planner import mjcf
from planner.errors import InvalidInputError, check_number
from service.cli.common import add_json_option, add_model_option, check_output_paths, emit, load_robot_arg

PHYSICS = ("pd", "mujoco")


def _options(args) -> mjcf.MjcfOptions:
    kwargs = {"links": args.links, "gravity": args.gravity, "timestep": args.timestep}
    if args.bending_stiffness is not None:
        kwargs["bending_stiffness"] = args.bending_stiffness
    return mjcf.MjcfOptions(**kwargs)


def cmd_export_mjcf(args) -> int:
    """Robot model -> MJCF file; checked by loading it in MuJoCo before anything is written."""
    (path,) = check_output_paths(args.output)
    robot = load_robot_arg(args)
    options = _options(args)
    text = mjcf.to_mjcf(robot, options)
    counts = {}
    try:
        import mujoco
    except ImportError:  # the writer needs no MuJoCo; say that the file was not loaded
        mujoco = None
    if mujoco is not None:
        model = mujoco.MjModel.from_xml_string(text)
        counts = {"bodies": model.nbody, "joints": model.njnt, "tendons": model.ntendon, "actuators": model.nu}
    mjcf.write_mjcf(robot, path, options)
    links = mjcf.link_counts(robot, options)
    mechanics = {key: value.tolist() for key, value in mjcf.section_mechanics(robot, options).items()}
    payload = {"model": robot.name, "output": str(path), "links": links, **counts, "mechanics": mechanics}
    summary = ", ".join(f"{v} {k}" for k, v in counts.items()) if counts else "not loaded: mujoco is not installed"
    lines = [
        f"model {robot.name}: wrote {path} ({summary}; links per section {' + '.join(map(str, links))})",
        "  bending stiffness EI [N m^2] " + " ".join(f"{v:.4g}" for v in mechanics["bending_stiffness"]),
        "  backbone compression [N] " + " ".join(f"{v:.4g}" for v in mechanics["backbone_force"]),
        f"  gravity {options.gravity:g} m/s^2, time step {options.timestep:g} s",
        f"view it: python -m mujoco.viewer --mjcf={path}",
    ]
    emit(args, payload, "\n".join(lines))
    return 0


def add_physics_options(parser) -> None:
    """``--physics pd|mujoco`` and ``--gravity`` (for ``controller-sim`` and ``demo``)."""
    parser.add_argument(
        "--physics",
        choices=PHYSICS,
        default="pd",
        help="pd: actuators servoed exactly to the setpoints (default); mujoco: the exported trunk simulated",
    )
    parser.add_argument(
        "--gravity",
        type=float,
        default=0.0,
        help="with --physics mujoco: gravity along -z in m/s^2 (default: 0, off; 9.81 on Earth)",
    )


def controller_factory(physics: str = "pd", gravity: float = 0.0):
    """The controller class for ``--physics``: called as ``ControllerSim(robot, session, prefix=..., ...)``.

    Raises
    ------
    InvalidInputError
        Unknown ``physics``, bad ``gravity``, or gravity without ``mujoco``.
    """
    gravity = check_number(gravity, "gravity", low=0.0, strict=False, unit="m/s^2")
    if physics == "pd":
        if gravity:
            raise InvalidInputError("gravity: only --physics mujoco simulates gravity; drop --gravity or add it")
        from service.sim.controller import ControllerSim

        return ControllerSim
    if physics == "mujoco":
        try:
            from service.sim.physics import PhysicsSim
        except ImportError as exc:
            raise InvalidInputError(
                f"physics: --physics mujoco needs MuJoCo ({exc}); install it with pip install -e '.[physics]'"
            ) from None

        return functools.partial(PhysicsSim, gravity=gravity)
    raise InvalidInputError(f"physics: must be one of {PHYSICS}, got {physics!r}")


def register(sub) -> None:
    """Add ``export-mjcf`` to the ``continuum`` parser."""
    p = sub.add_parser("export-mjcf", help="write the robot as a MuJoCo model (links, discs, tendons, actuators)")
    add_model_option(p)
    p.add_argument("-o", "--output", required=True, help="MJCF file to write (robot.xml)")
    p.add_argument(
        "--links", type=int, default=mjcf.MjcfOptions.links, help="links per intrinsic section (default: %(default)s)"
    )
    p.add_argument(
        "--gravity", type=float, default=0.0, help="gravity along -z in m/s^2 (default: 0, off; 9.81 on Earth)"
    )
    p.add_argument(
        "--timestep", type=float, default=mjcf.MjcfOptions.timestep, help="time step in s (default: %(default)s)"
    )
    p.add_argument(
        "--bending-stiffness",
        type=float,
        metavar="EI",
        help="backbone bending stiffness in N m^2 (default: sized so that the design tension bends to kappa_max)",
    )
    add_json_option(p)
    p.set_defaults(func=cmd_export_mjcf)
