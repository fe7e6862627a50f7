"""What the ``continuum`` commands share: the model, JSON, angle and output options, and the printing helpers.

The conventions these options keep (``--model``, ``--json``, ``--deg``, exit status 2 for bad input) are
described once, in :mod:`service.cli.main`.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
from pathlib import Path

import numpy as np

import planner
from planner.errors import ANGLE_MAX, InvalidInputError

log = logging.getLogger("continuum")

DEFAULT_MODEL = "air-octor"


class InterruptedWorkError(Exception):
    """Raised by a command's Ctrl-C handler with the one line to print."""


# ---------------------------------------------------------------------------
# options shared by the commands
# ---------------------------------------------------------------------------


def add_model_option(
    parser: argparse.ArgumentParser, *, default: str | None = DEFAULT_MODEL, default_help: str | None = None
) -> None:
    """``--model`` and ``--force``; ``default_help`` says what a ``None`` default means."""
    shown = f"default: {default}" if default else (default_help or "default: the goals file's model, else air-octor")
    parser.add_argument(
        "--model",
        default=default,
        help=f"model name ({', '.join(planner.available_models())}) or TOML file ({shown})",
    )
    parser.add_argument(
        "--force", action="store_true", help="load a model file even with values implausible in SI units (mm?)"
    )


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json``."""
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def add_deg_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--deg``: the command's angles are in degrees."""
    parser.add_argument("--deg", action="store_true", help=f"{what} in degrees (default: radians)")


def add_config_option(parser: argparse.ArgumentParser, flag: str, help_text: str) -> None:
    """``flag S KAPPA PHI``, repeated once per section (read with :func:`config_rows`)."""
    parser.add_argument(flag, nargs=3, type=float, action="append", metavar=("S", "KAPPA", "PHI"), help=help_text)


def load_robot_arg(args) -> planner.Robot:
    """The robot of ``--model`` (and ``--force``)."""
    return planner.load_robot(args.model, allow_implausible=getattr(args, "force", False))


def per_section(robot, rows, what: str, width: int) -> np.ndarray:
    """One ``--<what>`` row of ``width`` numbers per section, as an array (n_sections, width)."""
    if rows is None:
        raise InvalidInputError(f"{what}: give one --{what} per section ({robot.n_sections} for {robot.name})")
    if len(rows) != robot.n_sections:
        raise InvalidInputError(
            f"{what}: {robot.name} has {robot.n_sections} sections, got {len(rows)} --{what} options"
        )
    for row in rows:
        if len(row) != width:
            raise InvalidInputError(f"{what}: each --{what} takes {width} numbers, got {len(row)}")
    return np.array(rows, dtype=float)


def angle(value: float, name: str, deg: bool) -> float:
    """An angle option in rad; refuses more than a full turn in rad, which is almost always degrees.

    The API's rule (:func:`planner.errors.check_radians`), offering ``--deg``.
    """
    if not math.isfinite(value):
        raise InvalidInputError(f"{name}: must be finite, got {value!r}")
    if deg:
        return math.radians(value)
    if abs(value) > ANGLE_MAX:
        raise InvalidInputError(
            f"{name}: {value:g} rad is more than a full turn; looks like degrees? give --deg, or the angle in rad"
        )
    return value


def canonical_phi(phi: float) -> float:
    """``phi`` (rad) as the same bending direction in (-pi, pi]."""
    wrapped = math.remainder(phi, 2.0 * math.pi)
    return math.pi if wrapped <= -math.pi else wrapped


def config_rows(robot, rows, what: str, deg: bool, notes: list[str] | None = None) -> np.ndarray:
    """Configurations from ``--<what> S KAPPA PHI`` rows, PHI in rad (or degrees with ``--deg``), each phi
    made canonical (in (-pi, pi], the same shape). ``notes``: gets a line per phi that this changed,
    saying what was given and what it became."""
    config = per_section(robot, rows, what, 3)
    for j, section in enumerate(robot.sections):
        given = config[j, 2]
        phi = angle(given, f"{what} PHI of section {j + 1}", deg)
        config[j, 2] = canonical_phi(phi)
        if notes is not None and config[j, 2] != phi:
            said = f"{given:g} deg" if deg else f"{given:g} rad = {math.degrees(phi):.3f} deg"
            notes.append(
                f"phi of {section.name}: given {said}, shown as {math.degrees(config[j, 2]):.3f} deg "
                "(the same shape, in (-180, 180])"
            )
    return config


def check_output_paths(*paths) -> list[Path]:
    """Refuse, before any work, output files that cannot be written (missing or read-only folder)."""
    out = []
    for raw in paths:
        if raw is None:
            continue
        path = Path(raw)
        folder = path.parent if str(path.parent) else Path(".")
        if path.is_dir():
            raise InvalidInputError(f"output: {path} is a directory; give a file name")
        if not folder.is_dir():
            raise InvalidInputError(f"output: the directory {folder} of {path} does not exist; nothing was written")
        if not os.access(folder, os.W_OK):
            raise InvalidInputError(f"output: the directory {folder} of {path} is not writable; nothing was written")
        out.append(path)
    return out


def add_environment_option(parser: argparse.ArgumentParser) -> None:
    """``--environment FILE|none``: what the trunk keeps clear of, instead of the model's."""
    parser.add_argument(
        "--environment",
        metavar="FILE",
        help="TOML or JSON environment file (obstacles, mount, margin) to keep clear of instead of the model's "
        "[environment] (default: the model's, else the base plane as mount); 'none' for nothing",
    )


def environment_arg(args) -> planner.Environment | None:
    """The environment of ``--environment`` (None: not given, the model's applies)."""
    value = getattr(args, "environment", None)
    if value is None:
        return None
    if value.strip().lower() == "none":
        return planner.Environment.none()
    return planner.load_environment(value)


def add_rerun_options(parser: argparse.ArgumentParser) -> None:
    """``--rerun FILE.rrd`` and ``--rerun-spawn``."""
    parser.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also write a Rerun 3-D recording (pip install -e '.[view]'); open it with `rerun FILE.rrd`",
    )
    parser.add_argument(
        "--rerun-spawn", action="store_true", help="also show it live in a Rerun viewer (started if none runs)"
    )


def check_rerun_args(args) -> bool:
    """Refuse, before any work, a ``--rerun`` that cannot be written or a missing rerun-sdk; True when asked."""
    if args.rerun is None and not args.rerun_spawn:
        return False
    if args.rerun is not None:
        check_output_paths(args.rerun)
        if not str(args.rerun).endswith(".rrd"):
            raise InvalidInputError(f"--rerun: a Rerun recording is a .rrd file, got {args.rerun!r}")
    from planner import view

    try:
        view.require_rerun()
    except ImportError as exc:
        raise InvalidInputError(f"--rerun: {exc}") from None
    return True


def emit(args, payload: dict, text: str) -> None:
    """Print ``payload`` as JSON with ``--json``, else ``text``."""
    if getattr(args, "json", False):
        print(json.dumps(payload, indent=2))
    else:
        print(text)


def tolist(a):
    """JSON-ready nested lists of an array."""
    return np.asarray(a).tolist()


def fmt_config(robot, config) -> str:
    """A table of (s, kappa, phi, theta) per section."""
    lines = [f"{'section':>10} {'s [m]':>10} {'kappa [1/m]':>12} {'phi [deg]':>10} {'theta [deg]':>11}"]
    for section, (s, k, phi) in zip(robot.sections, config):
        lines.append(f"{section.name:>10} {s:10.5f} {k:12.5f} {np.degrees(phi):10.3f} {np.degrees(k * s):11.3f}")
    return "\n".join(lines)


def fmt_lengths(robot, lengths, title: str) -> str:
    """A table of N lengths per section."""
    head = " ".join(f"{f'l{i + 1} [m]':>10}" for i in range(robot.n_cables))
    lines = [title, f"{'section':>10} {head}"]
    for section, row in zip(robot.sections, lengths):
        lines.append(f"{section.name:>10} " + " ".join(f"{v:10.5f}" for v in row))
    return "\n".join(lines)


# ---------------------------------------------------------------------------
