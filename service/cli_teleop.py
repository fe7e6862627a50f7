"""The teleop command: an operator client for trying the joystick modes without hardware.

``--script FILE`` sends the deflections of a text file (one command per line, ``t x y [s]``: seconds
from the start, the deflection, an optional trunk length in m; ``#`` starts a comment) at their times;
``--circle SECONDS`` sweeps the stick round the unit circle; ``--keyboard`` reads the arrow keys or
WASD from the terminal (each press moves the stick by 0.1, space centres it, q quits) and sends the
stick at ``--rate`` Hz, so the service's dead-man keeps the trunk moving only while this runs.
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


def load_script(path) -> list[tuple[float, float, float, float | None]]:
    """``(t, x, y, s or None)`` rows of a teleop script, in time order; errors name the file and line."""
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
            raise InvalidInputError(f"{path}:{number}: expected numbers 't x y [s]', got {line!r}") from None
        if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
            raise InvalidInputError(f"{path}:{number}: expected 't x y [s]' (finite numbers), got {line!r}")
        if math.hypot(values[1], values[2]) > 1.0 + 1e-9:
            raise InvalidInputError(f"{path}:{number}: the deflection (x, y) must lie in the unit disc")
        if rows and values[0] < rows[-1][0]:
            raise InvalidInputError(f"{path}:{number}: times must not decrease ({values[0]} after {rows[-1][0]})")
        rows.append((values[0], values[1], values[2], values[3] if len(values) == 4 else None))
    if not rows:
        raise InvalidInputError(f"--script: {path} holds no commands")
    return rows


def circle_script(seconds: float, rate_hz: float) -> list[tuple[float, float, float, None]]:
    """The stick round the unit circle once in ``seconds``, at ``rate_hz``."""
    count = max(2, int(seconds * rate_hz))
    return [
        (k / rate_hz, math.cos(2 * math.pi * k / count), math.sin(2 * math.pi * k / count), None) for k in range(count)
    ]


def _command(args, x, y, s=None) -> bytes:
    message = {"mode": args.teleop_mode, "section": args.section, "x": x, "y": y, "scale": args.scale}
    if s is not None:
        message["s"] = s
    return json.dumps(message).encode()


def _keyboard(args, publisher) -> None:
    import select
    import termios
    import tty

    if not sys.stdin.isatty():
        raise InvalidInputError("--keyboard: stdin is not a terminal; use --script or --circle")
    keys = {"w": (0, 0.1), "s": (0, -0.1), "a": (-0.1, 0), "d": (0.1, 0), "A": (0, 0.1), "B": (0, -0.1)}
    keys.update({"D": (-0.1, 0), "C": (0.1, 0)})  # arrow keys end in A (up), B (down), C (right), D (left)
    x = y = 0.0
    settings = termios.tcgetattr(sys.stdin)
    try:
        tty.setcbreak(sys.stdin.fileno())
        print("arrows/WASD move the stick, space centres it, q quits", file=sys.stderr)
        while True:
            if select.select([sys.stdin], [], [], 1.0 / args.rate)[0]:
                key = sys.stdin.read(1)
                if key == "q":
                    return
                if key == " ":
                    x = y = 0.0
                elif key in keys:
                    dx, dy = keys[key]
                    x, y = x + dx, y + dy
                    r = math.hypot(x, y)
                    if r > 1.0:
                        x, y = x / r, y / r
                print(f"\rstick x {x:+.2f} y {y:+.2f}  ", end="", file=sys.stderr, flush=True)
            publisher.put(_command(args, x, y))
    finally:
        termios.tcsetattr(sys.stdin, termios.TCSADRAIN, settings)


def cmd_teleop(args) -> int:
    """Send operator commands to ``<prefix>/teleop``."""
    from service import commands

    if sum(v is not None and v is not False for v in (args.script, args.circle, args.keyboard or None)) != 1:
        raise InvalidInputError("give one of --script FILE, --circle SECONDS or --keyboard")
    if not (isinstance(args.rate, float) and 1.0 <= args.rate <= 1000.0):
        raise InvalidInputError(f"--rate: must be between 1 and 1000 Hz, got {args.rate}")
    if args.section < 1:
        raise InvalidInputError(f"--section: sections count from 1 (base first), got {args.section}")
    rows = None
    if args.script is not None:
        rows = load_script(args.script)
    elif args.circle is not None:
        if not 0.1 <= args.circle <= 3600:
            raise InvalidInputError(f"--circle: seconds must be between 0.1 and 3600, got {args.circle}")
        rows = circle_script(args.circle, args.rate)
    prefix = commands.request_prefix(args)
    session = commands.session_from(args)
    try:
        publisher = session.declare_publisher(f"{prefix}/teleop")
        time.sleep(0.3)  # let the route to the service settle
        if rows is None:
            _keyboard(args, publisher)
            return 0
        start = time.monotonic()
        for t, x, y, s in rows:
            delay = start + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.put(_command(args, x, y, s))
        log.info("sent %d teleop commands to %s/teleop in %.2f s", len(rows), prefix, time.monotonic() - start)
    finally:
        session.close()
    return 0


def register(sub) -> None:
    """Add the ``teleop`` command to the ``continuum`` parser."""
    from service import commands

    p = sub.add_parser("teleop", help="drive one section from a script, a circle or the keyboard (joystick modes)")
    add_model_option(p)
    p.add_argument("--robot", help="robot name for the prefix instead of loading --model")
    p.add_argument("teleop_mode", choices=MODES, metavar="MODE", help="position, velocity or grasp (paper Sec. IV)")
    p.add_argument("--section", type=int, required=True, metavar="K", help="the section to drive, 1-based")
    p.add_argument("--scale", choices=SCALES, default="per_direction", help="what full deflection means (eq. 11 or 3)")
    p.add_argument("--script", metavar="FILE", help="lines 't x y [s]': send each deflection at its time")
    p.add_argument("--circle", type=float, metavar="SECONDS", help="sweep the stick round the unit circle")
    p.add_argument("--keyboard", action="store_true", help="arrows/WASD move the stick, space centres, q quits")
    p.add_argument("--rate", type=float, default=50.0, help="commands per second for --circle/--keyboard (default 50)")
    commands.add_zenoh_options(p, listen_default=[], connect_default=[commands.DEFAULT_ENDPOINT])
    p.set_defaults(func=cmd_teleop)
