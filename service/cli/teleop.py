"""The teleop command: an operator client for trying the joystick modes with a gamepad or without hardware.

``--script FILE`` sends the deflections of a text file (one command per line, ``t x y [s]``: seconds
from the start, the deflection, an optional trunk length in m; in tip mode ``t x y z``, the tip velocity;
``#`` starts a comment) at their times; ``--circle SECONDS`` sweeps the stick round the unit circle (in
tip mode: the tip round a horizontal circle); ``--keyboard`` reads the arrow keys or WASD from the
terminal (each press moves the stick by 0.1, R/F move z in tip mode, space centres it, q quits) and sends
the stick at ``--rate`` Hz, so the service's dead-man keeps the trunk moving only while this runs.
``--gamepad`` reads a gamepad with pygame (:mod:`service.cli.gamepad`; ``--gamepad-index``, ``--deadman-button``,
``--dead-zone``, ``--z-axis``) and sends the left stick (tip mode: and the right stick's vertical as z) at
``--rate`` Hz only while the dead-man button is held; letting it go stops sending (in velocity and tip mode
after one zero command, which stops the target at once), and Ctrl-C ends it the same way.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time

from planner.errors import InvalidInputError
from planner.teleop import MODES, SCALES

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


def _open_gamepad(args, tip: bool):
    """The pad of ``--gamepad-index`` and the mapping of ``--deadman-button``, ``--dead-zone`` and ``--z-axis``,
    each checked (the pad has the button and the axes)."""
    from service.cli.gamepad import DEAD_ZONE, DEADMAN_BUTTON, MAX_DEAD_ZONE, Z_AXIS, Gamepad, GamepadMapping

    index = 0 if args.gamepad_index is None else args.gamepad_index
    if index < 0:
        raise InvalidInputError(f"--gamepad-index: joysticks count from 0, got {index}")
    button = DEADMAN_BUTTON if args.deadman_button is None else args.deadman_button
    if button < 0:
        raise InvalidInputError(f"--deadman-button: buttons count from 0 (as pygame numbers them), got {button}")
    zone = DEAD_ZONE if args.dead_zone is None else args.dead_zone
    if not (math.isfinite(zone) and 0.0 <= zone <= MAX_DEAD_ZONE):
        raise InvalidInputError(
            f"--dead-zone: a share of full deflection between 0 and {MAX_DEAD_ZONE} (default {DEAD_ZONE}), got {zone}"
        )
    if args.z_axis is not None and not tip:
        raise InvalidInputError(f"--z-axis: only tip mode reads z; {args.teleop_mode} mode reads the left stick")
    z_axis = Z_AXIS if args.z_axis is None else args.z_axis
    if z_axis < 2:
        raise InvalidInputError(f"--z-axis: axes 0 and 1 are the left stick's x and y; give an axis >= 2, got {z_axis}")
    mapping = GamepadMapping(z_axis=z_axis, dead_zone=zone, deadman_button=button)
    pad = Gamepad.open(index)
    try:
        pad.check(mapping, tip)
    except InvalidInputError:
        pad.close()
        raise
    return pad, mapping


def _gamepad(args, publisher, pad, mapping, sleep=time.sleep, clock=time.monotonic) -> None:
    """Send the stick at ``--rate`` Hz while the dead-man button is held, until Ctrl-C or the pad is lost
    (:class:`service.cli.gamepad.DeadmanGate` says what a release sends)."""
    from service.cli.gamepad import DeadmanGate

    tip = args.teleop_mode == "tip"
    gate = DeadmanGate(mapping, args.teleop_mode)
    sticks = "the left stick" + (" (x, y) and the right stick up/down (z)" if tip else "")
    print(f"{pad.name}: hold button {mapping.deadman_button} and move {sticks}; Ctrl-C quits", file=sys.stderr)
    period = 1.0 / args.rate
    shown = None
    next_tick = clock()
    try:
        while True:
            pad.pump()
            command = gate.step(pad.axes, pad.buttons, pad.connected)
            if command is not None:
                publisher.put(_command(args, *command))
            if not pad.connected:
                raise pad.lost()
            if gate.held:
                text = "held: " + " ".join(f"{name} {value:+.2f}" for name, value in zip("xyz", command))
            else:
                text = f"released (hold button {mapping.deadman_button} to move)"
            if text != shown:
                print(f"\rdead-man {text}   ", end="", file=sys.stderr, flush=True)
                shown = text
            next_tick += period
            now = clock()
            if next_tick < now - period:  # late (a stalled machine): no burst to catch up
                next_tick = now
            sleep(max(0.0, next_tick - now))
    except KeyboardInterrupt:
        command = gate.release()
        if command is not None:
            publisher.put(_command(args, *command))
        log.info("gamepad teleop ended (Ctrl-C)")
    finally:
        print(file=sys.stderr)  # end the status line


def cmd_teleop(args) -> int:
    """Send operator commands to ``<prefix>/teleop``."""
    from service.cli import network as commands

    sources = (args.script, args.circle, args.keyboard or None, args.gamepad or None)
    if sum(v is not None for v in sources) != 1:
        raise InvalidInputError("give one of --script FILE, --circle SECONDS, --keyboard or --gamepad")
    pad_options = {
        "--gamepad-index": args.gamepad_index,
        "--deadman-button": args.deadman_button,
        "--dead-zone": args.dead_zone,
        "--z-axis": args.z_axis,
    }
    for flag, value in pad_options.items():
        if value is not None and not args.gamepad:
            raise InvalidInputError(f"{flag}: goes with --gamepad")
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
    pad = mapping = None
    if args.gamepad:
        pad, mapping = _open_gamepad(args, tip)  # before the session: a missing pad fails at once
    try:
        return _send(args, rows, prefix, pad, mapping)
    finally:
        if pad is not None:
            pad.close()


def _send(args, rows, prefix: str | None, pad, mapping) -> int:
    """Open the session and send from the source: the pad, the keyboard or the rows of a script or circle.

    ``prefix`` None: the one planner service running (exit 1 when there is none).
    """
    from service.cli import network as commands

    session = commands.session_from(args)
    try:
        prefix = commands.service_prefix(session, args, prefix)
        if prefix is None:
            return 1
        publisher = session.declare_publisher(f"{prefix}/teleop")
        time.sleep(0.3)  # let the route to the service settle
        if pad is not None:
            _gamepad(args, publisher, pad, mapping)
            return 0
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
    from service.cli import network as commands

    p = sub.add_parser(
        "teleop",
        help="drive one section, or the tip, from a script, a circle, the keyboard or a gamepad (joystick modes)",
    )
    commands.add_service_options(p)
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
    p.add_argument(
        "--gamepad",
        action="store_true",
        help="a gamepad (pygame, extra 'gamepad'): the left stick is (x, y), in tip mode the right stick up/down is z; "
        "sent only while the dead-man button is held; Ctrl-C quits",
    )
    p.add_argument("--gamepad-index", type=int, metavar="N", help="--gamepad: the joystick to open (default 0)")
    p.add_argument(
        "--deadman-button",
        type=int,
        metavar="B",
        help="--gamepad: the button to hold while moving (default 4: left shoulder of an Xbox pad; PS4 pad: 9)",
    )
    p.add_argument(
        "--dead-zone",
        type=float,
        metavar="F",
        help="--gamepad: radial stick dead zone, a share of full deflection in [0, 0.5] (default 0.08)",
    )
    p.add_argument(
        "--z-axis",
        type=int,
        metavar="A",
        help="--gamepad, tip mode: the axis of z (default 4: right stick up/down on an Xbox pad; PS4 pad: 3)",
    )
    p.add_argument(
        "--rate", type=float, default=50.0, help="commands per second for --circle/--keyboard/--gamepad (default 50)"
    )
    commands.add_zenoh_options(
        p, listen_default=[], connect_default=[commands.DEFAULT_ENDPOINT], prefix_help=commands.FOUND_PREFIX_HELP
    )
    p.set_defaults(func=cmd_teleop)
