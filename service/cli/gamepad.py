"""A gamepad as the operator's joystick for ``continuum teleop --gamepad`` (pygame's joystick API, pygame-ce).

Two layers:

* the mapping, pure and testable without pygame: :class:`GamepadMapping` says which axes are x, y and (tip
  mode) z, which are inverted, the radial dead zone and the dead-man button; :func:`deflection_from_axes`
  turns the axes into a deflection in the unit disc (tip mode: a velocity in the unit ball) and
  :func:`command_from_state` gives it only while the dead-man button is held. :class:`DeadmanGate` adds the
  release: what is sent once when the button is let go.
* the device, :class:`Gamepad`: joystick N opened with pygame (:meth:`Gamepad.open`), its axes and buttons
  kept from pygame's event queue (:meth:`Gamepad.pump`). Reading events is separate from opening the
  device, so it can be driven by events posted to the queue with no device attached.

The default mapping is the pygame 2 layout of an Xbox 360 pad (pygame's "Common Controller Axis Mappings"):
the left stick (axes 0, 1) is (x, y), the right stick's vertical (axis 4) is z, and the left shoulder button
(button 4) is the dead-man. Other pads number them differently (a PS4 pad under pygame 2: the right stick's
vertical is axis 3, button 4 is Share and the left shoulder is button 9), so the axes and the button are
configurable. pygame's vertical axes point down (the stick pushed forward reads -1); they are inverted, so
forward is +y (and +z).

Safety: nothing is sent unless the dead-man button is held, so the service's dead-man brakes the trunk when
the operator lets go. Releasing the button (or losing the pad, or Ctrl-C while it is held) sends one more
command first, where the mode allows one that stops: in velocity and tip modes a zero command is a zero rate,
so the target stops at once rather than running on after the last command. In position and grasp modes the
deflection is a shape, and a zero command would straighten the section: a motion, not a stop; there nothing
more is sent and the service's dead-man brakes the trunk after its timeout (``continuum serve --deadman``).
No command is ever sent while the button is not held: one would take the stream over from a running plan.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

from planner.errors import InvalidInputError

log = logging.getLogger(__name__)

#: Default radial dead zone: stick deflections up to this are read as centred.
DEAD_ZONE = 0.08
#: Largest dead zone accepted.
MAX_DEAD_ZONE = 0.5
#: Default dead-man button (the left shoulder button of an Xbox pad in pygame 2).
DEADMAN_BUTTON = 4
#: Default tip-mode z axis (the right stick's vertical on an Xbox pad in pygame 2).
Z_AXIS = 4
#: The modes in which a zero command is a zero rate (it stops the target); in the others it is a shape.
RATE_MODES = ("velocity", "tip")
_INSTALL = "pip install 'continuum-planner[gamepad]'"


class GamepadDisconnectedError(InvalidInputError):
    """The gamepad was unplugged (or lost) while teleop ran: sending has stopped."""


def _index(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InvalidInputError(f"{name}: expected an index >= 0 (pygame counts from 0), got {value!r}")
    return value


@dataclass(frozen=True)
class GamepadMapping:
    """Which axes and button of a pad drive teleop, and how.

    Parameters
    ----------
    x_axis, y_axis : int
        The axes of the deflection's x and y (default 0 and 1, the left stick).
    z_axis : int
        Tip mode: the axis of the velocity's z (default :data:`Z_AXIS`, the right stick's vertical).
    invert_x, invert_y, invert_z : bool
        Negate the axis (default: y and z, as pygame's vertical axes read -1 pushed forward).
    dead_zone : float
        Radial dead zone in [0, :data:`MAX_DEAD_ZONE`]: a stick inside it reads as centred, and outside it the
        deflection is rescaled to run continuously from 0 at its edge to 1 at full deflection.
    deadman_button : int
        The button that must be held for anything to be sent (default :data:`DEADMAN_BUTTON`).
    """

    x_axis: int = 0
    y_axis: int = 1
    z_axis: int = Z_AXIS
    invert_x: bool = False
    invert_y: bool = True
    invert_z: bool = True
    dead_zone: float = DEAD_ZONE
    deadman_button: int = DEADMAN_BUTTON

    def __post_init__(self):
        for name in ("x_axis", "y_axis", "z_axis"):
            _index(getattr(self, name), name)
        _index(self.deadman_button, "deadman_button")
        if len({self.x_axis, self.y_axis, self.z_axis}) != 3:
            raise InvalidInputError(
                f"axes: x, y and z need three different axes, got {self.x_axis}, {self.y_axis}, {self.z_axis}"
            )
        zone = self.dead_zone
        if isinstance(zone, bool) or not isinstance(zone, (int, float)) or not 0.0 <= zone <= MAX_DEAD_ZONE:
            raise InvalidInputError(f"dead_zone: expected a number in [0, {MAX_DEAD_ZONE}], got {zone!r}")

    def axes_used(self, tip: bool) -> tuple[int, ...]:
        """The axes the mode reads."""
        return (self.x_axis, self.y_axis, self.z_axis) if tip else (self.x_axis, self.y_axis)


def _rescaled(vector: tuple[float, ...], dead_zone: float) -> tuple[float, ...]:
    """``vector`` with the radial dead zone applied: 0 inside it, length ``(r - dead_zone) / (1 - dead_zone)``
    outside, at most 1 (a square stick's corner is clipped onto the unit circle)."""
    r = math.hypot(*vector)
    if r <= dead_zone:
        return tuple(0.0 for _ in vector)
    scale = min(1.0, (r - dead_zone) / (1.0 - dead_zone)) / r
    return tuple(v * scale + 0.0 for v in vector)  # (+ 0.0: no -0.0)


def deflection_from_axes(mapping: GamepadMapping, axes: Sequence[float], tip: bool) -> tuple[float, ...]:
    """The stick's deflection: ``(x, y)`` in the unit disc, or in tip mode ``(x, y, z)`` in the unit ball.

    Parameters
    ----------
    mapping : GamepadMapping
    axes : sequence of float
        Every axis of the pad, each in [-1, 1] as pygame reports it.
    tip : bool
        Tip mode: add z. The dead zone applies to the left stick's (x, y) and to z on its own (they are two
        sticks), and the vector is then clipped into the unit ball.

    Returns
    -------
    tuple of float
        ``(x, y)`` or ``(x, y, z)``, forward positive.

    Raises
    ------
    InvalidInputError
        An axis of the mapping that the pad does not have, or a value that is not finite.
    """
    values = []
    for axis, invert in zip(mapping.axes_used(tip), (mapping.invert_x, mapping.invert_y, mapping.invert_z)):
        if axis >= len(axes):
            raise InvalidInputError(f"axis {axis}: the gamepad has {len(axes)} axes (0 to {len(axes) - 1})")
        value = float(axes[axis])
        if not math.isfinite(value):
            raise InvalidInputError(f"axis {axis}: expected a finite value, got {value!r}")
        values.append(-value if invert else value)
    x, y = _rescaled((values[0], values[1]), mapping.dead_zone)
    if not tip:
        return (x, y)
    (z,) = _rescaled((values[2],), mapping.dead_zone)
    r = math.hypot(x, y, z)
    return (x / r, y / r, z / r) if r > 1.0 else (x, y, z)


def command_from_state(
    mapping: GamepadMapping, axes: Sequence[float], buttons: Sequence[bool], tip: bool
) -> tuple[float, ...] | None:
    """The deflection to send, or None when the dead-man button is not held (then nothing is sent)."""
    button = mapping.deadman_button
    if button >= len(buttons) or not buttons[button]:
        return None
    return deflection_from_axes(mapping, axes, tip)


def release_command(mode: str) -> tuple[float, ...] | None:
    """What is sent once when the dead-man is let go: a zero rate in velocity and tip modes (the target stops
    at once); None in position and grasp modes, where zero is the straight shape, not a stop."""
    if mode not in RATE_MODES:
        return None
    return (0.0, 0.0, 0.0) if mode == "tip" else (0.0, 0.0)


class DeadmanGate:
    """Each tick's command: the stick while the dead-man is held, then :func:`release_command` once.

    Parameters
    ----------
    mapping : GamepadMapping
    mode : str
        The teleop mode (``tip`` reads z; the release depends on it).
    """

    def __init__(self, mapping: GamepadMapping, mode: str):
        self.mapping = mapping
        self.mode = mode
        self.held = False

    def step(self, axes: Sequence[float], buttons: Sequence[bool], connected: bool = True) -> tuple[float, ...] | None:
        """The command to send this tick (None: send nothing); a lost pad counts as the button let go."""
        command = command_from_state(self.mapping, axes, buttons, self.mode == "tip") if connected else None
        if command is not None:
            self.held = True
            return command
        return self.release()

    def release(self) -> tuple[float, ...] | None:
        """Let go (Ctrl-C, a lost pad): the release command if the button was held, else None."""
        was_held, self.held = self.held, False
        return release_command(self.mode) if was_held else None


def import_pygame():
    """pygame with its display (the dummy video driver unless SDL_VIDEODRIVER says otherwise: no window) and
    joystick modules initialised: joystick events go through the display's event queue."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")  # events without a focused window
    try:
        import pygame
    except ImportError:
        raise InvalidInputError(f"--gamepad: pygame is not installed; {_INSTALL} (pygame-ce)") from None
    try:
        pygame.display.init()
        pygame.joystick.init()
    except pygame.error as exc:
        raise InvalidInputError(f"--gamepad: pygame could not start its joystick support: {exc}") from None
    return pygame


class Gamepad:
    """A pad's axes and buttons, kept from pygame's event queue.

    The constructor reads events for joystick ``instance_id`` without opening a device (events posted with
    ``pygame.event.post`` drive it as a pad would); :meth:`open` opens joystick N and starts from its state.

    Parameters
    ----------
    instance_id : int
        pygame's instance id of the joystick (the ``instance_id`` of its events).
    n_axes, n_buttons : int
    name : str
        For messages.
    """

    def __init__(self, instance_id: int, n_axes: int, n_buttons: int, *, name: str = "gamepad"):
        self._pygame = import_pygame()
        self.instance_id = instance_id
        self.name = name
        self.axes = [0.0] * n_axes
        self.buttons = [False] * n_buttons
        self.connected = True
        self._joystick = None

    @classmethod
    def open(cls, index: int = 0) -> Gamepad:
        """Open joystick ``index`` (``--gamepad-index``).

        Raises
        ------
        InvalidInputError
            pygame is missing, or no joystick ``index`` is attached (the message says how many are).
        """
        pygame = import_pygame()
        count = pygame.joystick.get_count()
        if count == 0:
            raise InvalidInputError(
                "--gamepad: no joystick found (pygame sees 0); plug in a gamepad, or check that this user may "
                "read its device (/dev/input/event* on Linux)"
            )
        if not 0 <= index < count:
            raise InvalidInputError(
                f"--gamepad-index: no joystick {index}; pygame sees {count} (indices 0 to {count - 1})"
            )
        try:
            joystick = pygame.joystick.Joystick(index)  # (opened: since pygame 2 there is no separate init)
            pad = cls(joystick.get_instance_id(), joystick.get_numaxes(), joystick.get_numbuttons())
            pad.name = f"{joystick.get_name()!r} (joystick {index})"
            pad.axes = [joystick.get_axis(i) for i in range(len(pad.axes))]
            pad.buttons = [bool(joystick.get_button(i)) for i in range(len(pad.buttons))]
        except pygame.error as exc:
            raise InvalidInputError(f"--gamepad-index: cannot open joystick {index}: {exc}") from None
        pad._joystick = joystick
        log.info("gamepad %s: %d axes, %d buttons", pad.name, len(pad.axes), len(pad.buttons))
        return pad

    def check(self, mapping: GamepadMapping, tip: bool) -> None:
        """Refuse a mapping that names an axis or a button this pad does not have."""
        for axis in mapping.axes_used(tip):
            if axis >= len(self.axes):
                which = "--z-axis" if axis == mapping.z_axis and tip else "axes"
                raise InvalidInputError(
                    f"{which}: {self.name} has {len(self.axes)} axes (0 to {len(self.axes) - 1}), no axis {axis}"
                )
        if mapping.deadman_button >= len(self.buttons):
            raise InvalidInputError(
                f"--deadman-button: {self.name} has {len(self.buttons)} buttons (0 to {len(self.buttons) - 1}), "
                f"no button {mapping.deadman_button}"
            )

    def pump(self) -> None:
        """Take every queued event: this pad's axis and button events update its state, its removal marks it
        disconnected (for good); other events are dropped."""
        pygame = self._pygame
        for event in pygame.event.get():
            if getattr(event, "instance_id", None) != self.instance_id:
                continue
            if event.type == pygame.JOYAXISMOTION and 0 <= event.axis < len(self.axes):
                self.axes[event.axis] = float(event.value)
            elif event.type in (pygame.JOYBUTTONDOWN, pygame.JOYBUTTONUP) and 0 <= event.button < len(self.buttons):
                self.buttons[event.button] = event.type == pygame.JOYBUTTONDOWN
            elif event.type == pygame.JOYDEVICEREMOVED:
                if self.connected:
                    log.warning("gamepad %s was disconnected", self.name)
                self.connected = False

    def lost(self) -> GamepadDisconnectedError:
        """The error for a pad that was disconnected."""
        return GamepadDisconnectedError(
            f"--gamepad: {self.name} was disconnected; stopped sending (the service's dead-man brakes the trunk)"
        )

    def close(self) -> None:
        """Release the device (if :meth:`open` opened one)."""
        if self._joystick is not None:
            self._joystick.quit()
            self._joystick = None
