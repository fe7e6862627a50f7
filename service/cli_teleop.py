"""The teleop command: an operator client for trying the joystick modes without hardware.

``--script FILE`` sends the deflections of a text file (one command per line, ``t x y [s]``: seconds
from the start, the deflection, an optional trunk length in m; in tip mode ``t x y z``, the tip velocity;
``#`` starts a comment) at their times; ``--circle SECONDS`` sweeps the stick round the unit circle (in
tip mode: the tip round a horizontal circle); ``--keyboard`` reads the arrow keys or WASD from the
terminal (each press moves the stick by 0.1, R/F move z in tip mode, space centres it, q quits) and sends
the stick at ``--rate`` Hz, so the service's dead-man keeps the trunk moving only while this runs.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time

from planner.errors import InvalidInputError
from planner.teleop import MODES, SCALES
from service.cli import add_model_option

log = logging.getLogger("continuum")


def load_script(path, tip: bool = False) -> list[tuple[float, float, float, float | None]]:
    """``(t, x, y, s or None)`` rows of a teleop script, in time order (``tip``: ``(t, x, y, z)`` rows, the
    tip's velocity); errors name the file and line."""
    form = "'t x y z'" if tip else "'t x y [s]'"
    rows = []
    try:
        text = open(path, encoding="utf-8").read()
    except OSError as exc:
        raise InvalidInputError(f"--script: cannot read {path}: {exc.strerror}") from None
    for number, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise InvalidInputError(f"{path}:{number}: expected numbers {form}, got {line!r}") from None
        counts = (4,) if tip else (3, 4)
        if len(values) not in counts or not all(math.isfinite(v) for v in values):
            raise InvalidInputError(f"{path}:{number}: expected {form} (finite numbers), got {line!r}")
        if tip and math.hypot(*values[1:]) > 1.0 + 1e-9:
            raise InvalidInputError(f"{path}:{number}: the tip velocity (x, y, z) must lie in the unit ball")
        if not tip and math.hypot(values[1], values[2]) > 1.0 + 1e-9:
            raise InvalidInputError(f"{path}:{number}: the deflection (x, y) must lie in the unit disc")
        if rows and values[0] < rows[-1][0]:
            raise InvalidInputError(f"{path}:{number}: times must not decrease ({values[0]} after {rows[-1][0]})")
        rows.append((values[0], values[1], values[2], values[3] if len(values) == 4 else None))
    if not rows:
        raise InvalidInputError(f"--script: {path} holds no commands")
    return rows


def circle_script(seconds: float, rate_hz: float, tip: bool = False) -> list[tuple[float, float, float, float]]:
    """The stick round the unit circle once in ``seconds``, at ``rate_hz`` (``tip``: ``z = 0`` as the fourth
    entry, so the tip goes round a horizontal circle; else ``None``, no trunk length)."""
    count = max(2, int(seconds * rate_hz))
    last = 0.0 if tip else None
    return [
        (k / rate_hz, math.cos(2 * math.pi * k / count), math.sin(2 * math.pi * k / count), last) for k in range(count)
    ]


def _command(args, x, y, extra=None) -> bytes:
    """The message: ``extra`` is z in tip mode, else the trunk length s (or None)."""
    if args.teleop_mode == "tip":
        return json.dumps({"mode": "tip", "x": x, "y": y, "z": extra}).encode()
    message = {"mode": args.teleop_mode, "section": args.section, "x": x, "y": y, "scale": args.scale}
    if extra is not None:
        message["s"] = extra
    return json.dumps(message).encode()


def _keyboard(args, publisher) -> None:
    import select
    import termios
    import tty

    if not sys.stdin.isatty():
        raise InvalidInputError("--keyboard: stdin is not a terminal; use --script or --circle")
    keys = {"w": (0, 0.1), "s": (0, -0.1), "a": (-0.1, 0), "d": (0.1, 0), "A": (0, 0.1), "B": (0, -0.1)}
    keys.update({"D": (-0.1, 0), "C": (0.1, 0)})  # arrow keys end in A (up), B (down), C (right), D (left)
    tip = args.teleop_mode == "tip"
    x = y = z = 0.0
    settings = termios.tcgetattr(sys.stdin)
    try:
        tty.setcbreak(sys.stdin.fileno())
        help_line = "arrows/WASD move the stick" + (", R/F up/down" if tip else "") + ", space centres it, q quits"
        print(help_line, file=sys.stderr)
        while True:
            if select.select([sys.stdin], [], [], 1.0 / args.rate)[0]:
                key = sys.stdin.read(1)
                if key == "q":
                    return
                if key == " ":
                    x = y = z = 0.0
                elif key in keys or (tip and key in "rf"):
                    dx, dy = keys.get(key, (0.0, 0.0))
                    x, y = x + dx, y + dy
                    z += {"r": 0.1, "f": -0.1}.get(key, 0.0) if tip else 0.0
                    r = math.hypot(x, y, z)
                    if r > 1.0:
                        x, y, z = x / r, y / r, z / r
                shown = f"x {x:+.2f} y {y:+.2f}" + (f" z {z:+.2f}" if tip else "")
                print(f"\rstick {shown}  ", end="", file=sys.stderr, flush=True)
            publisher.put(_command(args, x, y, z if tip else None))
    finally:
        termios.tcsetattr(sys.stdin, termios.TCSADRAIN, settings)


def cmd_teleop(args) -> int:
    """Send operator commands to ``<prefix>/teleop``."""
    from service import commands

    if sum(v is not None and v is not False for v in (args.script, args.circle, args.keyboard or None)) != 1:
        raise InvalidInputError("give one of --script FILE, --circle SECONDS or --keyboard")
    if not (isinstance(args.rate, float) and 1.0 <= args.rate <= 1000.0):
        raise InvalidInputError(f"--rate: must be between 1 and 1000 Hz, got {args.rate}")
    tip = args.teleop_mode == "tip"
    if tip and args.section is not None:
        raise InvalidInputError("--section: tip mode moves the tip with the whole trunk; give no section")
    if not tip and args.section is None:
        raise InvalidInputError(f"--section: {args.teleop_mode} mode drives one section; give --section K")
    if not tip and args.section < 1:
        raise InvalidInputError(f"--section: sections count from 1 (base first), got {args.section}")
    rows = None
    if args.script is not None:
        rows = load_script(args.script, tip)
    elif args.circle is not None:
        if not 0.1 <= args.circle <= 3600:
            raise InvalidInputError(f"--circle: seconds must be between 0.1 and 3600, got {args.circle}")
        rows = circle_script(args.circle, args.rate, tip)
    prefix = commands.request_prefix(args)
    session = commands.session_from(args)
    try:
        publisher = session.declare_publisher(f"{prefix}/teleop")
        time.sleep(0.3)  # let the route to the service settle
        if rows is None:
            _keyboard(args, publisher)
            return 0
        start = time.monotonic()
        for t, x, y, extra in rows:
            delay = start + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.put(_command(args, x, y, extra))
        log.info("sent %d teleop commands to %s/teleop in %.2f s", len(rows), prefix, time.monotonic() - start)
    finally:
        session.close()
    return 0


def register(sub) -> None:
    """Add the ``teleop`` command to the ``continuum`` parser."""
    from service import commands

    p = sub.add_parser(
        "teleop", help="drive one section, or the tip, from a script, a circle or the keyboard (joystick modes)"
    )
    add_model_option(p)
    p.add_argument("--robot", help="robot name for the prefix instead of loading --model")
    p.add_argument(
        "teleop_mode",
        choices=MODES,
        metavar="MODE",
        help="position, velocity or grasp (paper Sec. IV: one section), or tip (the tip's velocity, whole trunk)",
    )
    p.add_argument("--section", type=int, metavar="K", help="the section to drive, 1-based (not in tip mode)")
    p.add_argument("--scale", choices=SCALES, default="per_direction", help="what full deflection means (eq. 11 or 3)")
    p.add_argument(
        "--script", metavar="FILE", help="lines 't x y [s]' ('t x y z' in tip mode): send each command at its time"
    )
    p.add_argument("--circle", type=float, metavar="SECONDS", help="sweep the stick round the unit circle")
    p.add_argument("--keyboard", action="store_true", help="arrows/WASD move the stick, space centres, q quits")
    p.add_argument("--rate", type=float, default=50.0, help="commands per second for --circle/--keyboard (default 50)")
    commands.add_zenoh_options(p, listen_default=[], connect_default=[commands.DEFAULT_ENDPOINT])
    p.set_defaults(func=cmd_teleop)
