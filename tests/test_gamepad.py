"""``continuum teleop --gamepad`` with no device attached: the mapping against hand-computed values, the device
layer and the send loop driven by events posted to pygame's real event queue, and the command line."""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys

import pytest

from planner.errors import InvalidInputError
from service.cli import teleop as cli_teleop
from service.cli.gamepad import (
    DeadmanGate,
    Gamepad,
    GamepadDisconnectedError,
    GamepadMapping,
    command_from_state,
    deflection_from_axes,
    import_pygame,
    release_command,
)
from service.cli.main import main

#: Instance ids for the posted events: far above those SDL gives real devices (counted from 0).
PAD, OTHER = 40, 41
DEADMAN = 4
STILL = [0.0] * 6
# hand-computed with the default dead zone 0.08: a radius r outside it becomes (r - 0.08) / 0.92
HALF = 0.42 / 0.92  # r = 0.5


def _axes(**values) -> list[float]:
    axes = list(STILL)
    for key, value in values.items():
        axes[int(key[1:])] = value
    return axes


def _buttons(*held) -> list[bool]:
    return [i in held for i in range(11)]


# ---------------------------------------------------------------------------
# the mapping (no pygame)
# ---------------------------------------------------------------------------


def test_the_dead_zone_edge_reads_zero_and_full_deflection_one():
    mapping = GamepadMapping()
    assert deflection_from_axes(mapping, _axes(a0=0.08), tip=False) == (0.0, 0.0)
    assert deflection_from_axes(mapping, _axes(a0=0.05, a1=0.06), tip=False) == (0.0, 0.0)  # r = 0.078
    x, y = deflection_from_axes(mapping, _axes(a0=0.0801), tip=False)
    assert 0.0 < x < 2e-4 and y == 0.0  # continuous at the edge: (0.0801 - 0.08) / 0.92
    assert deflection_from_axes(mapping, _axes(a0=1.0), tip=False) == (1.0, 0.0)
    assert deflection_from_axes(mapping, _axes(a0=-1.0), tip=False) == (-1.0, 0.0)
    assert deflection_from_axes(mapping, _axes(a0=0.5), tip=False) == pytest.approx((HALF, 0.0), abs=1e-15)


def test_y_is_inverted_and_the_deflection_scales_radially():
    mapping = GamepadMapping()
    assert deflection_from_axes(mapping, _axes(a1=-1.0), tip=False) == (0.0, 1.0)  # pushed forward
    assert deflection_from_axes(mapping, _axes(a1=1.0), tip=False) == (0.0, -1.0)
    # (0.3, -0.4): r = 0.5, the direction kept, the length HALF
    assert deflection_from_axes(mapping, _axes(a0=0.3, a1=-0.4), tip=False) == pytest.approx(
        (0.6 * HALF, 0.8 * HALF), abs=1e-15
    )
    assert deflection_from_axes(GamepadMapping(invert_y=False), _axes(a1=-1.0), tip=False) == (0.0, -1.0)


def test_a_diagonal_is_clipped_into_the_unit_disc():
    x, y = deflection_from_axes(GamepadMapping(), _axes(a0=1.0, a1=-1.0), tip=False)
    assert x == pytest.approx(math.sqrt(0.5), abs=1e-15) and y == pytest.approx(math.sqrt(0.5), abs=1e-15)
    assert math.hypot(x, y) <= 1.0 + 1e-15
    x, y = deflection_from_axes(GamepadMapping(dead_zone=0.0), _axes(a0=0.9, a1=0.9), tip=False)
    assert (x, y) == pytest.approx((math.sqrt(0.5), -math.sqrt(0.5)), abs=1e-15)


def test_tip_mode_reads_z_from_the_right_stick_and_keeps_to_the_unit_ball():
    mapping = GamepadMapping()
    # left stick x 0.6 -> 0.52 / 0.92; right stick up (axis 4 = -0.5) -> z = +HALF; inside the ball: no clip
    assert deflection_from_axes(mapping, _axes(a0=0.6, a4=-0.5), tip=True) == pytest.approx(
        (0.52 / 0.92, 0.0, HALF), abs=1e-15
    )
    assert deflection_from_axes(mapping, _axes(a4=0.05, a0=0.5), tip=True) == pytest.approx((HALF, 0.0, 0.0))
    x, y, z = deflection_from_axes(mapping, _axes(a0=1.0, a4=-1.0), tip=True)
    assert (x, y, z) == pytest.approx((math.sqrt(0.5), 0.0, math.sqrt(0.5)), abs=1e-15)
    assert deflection_from_axes(mapping, _axes(a3=-1.0), tip=True) == (0.0, 0.0, 0.0)  # not the z axis
    assert deflection_from_axes(GamepadMapping(z_axis=3), _axes(a3=-1.0), tip=True) == (0.0, 0.0, 1.0)
    assert deflection_from_axes(mapping, _axes(a4=-1.0), tip=False) == (0.0, 0.0)  # z only in tip mode


def test_nothing_is_sent_without_the_deadman_button():
    mapping = GamepadMapping()
    assert command_from_state(mapping, _axes(a0=1.0), _buttons(), tip=False) is None
    assert command_from_state(mapping, _axes(a0=1.0), _buttons(5), tip=False) is None
    assert command_from_state(mapping, _axes(a0=1.0), _buttons(DEADMAN), tip=False) == (1.0, 0.0)
    assert command_from_state(GamepadMapping(deadman_button=9), _axes(a0=1.0), _buttons(9), tip=True) == (1, 0, 0)
    assert command_from_state(mapping, _axes(a0=1.0), [True] * 3, tip=False) is None  # a pad without button 4


def test_a_release_sends_one_stop_where_zero_is_a_stop():
    assert release_command("velocity") == (0.0, 0.0) and release_command("tip") == (0.0, 0.0, 0.0)
    # position and grasp: a zero deflection is the straight section, a motion: nothing is sent
    assert release_command("position") is None and release_command("grasp") is None
    gate = DeadmanGate(GamepadMapping(), "velocity")
    assert gate.step(_axes(a0=1.0), _buttons()) is None
    assert gate.step(_axes(a0=1.0), _buttons(DEADMAN)) == (1.0, 0.0)
    assert gate.step(_axes(a0=1.0), _buttons()) == (0.0, 0.0)
    assert gate.step(_axes(a0=1.0), _buttons()) is None
    assert gate.step(_axes(a0=1.0), _buttons(DEADMAN)) == (1.0, 0.0)
    assert gate.step(_axes(a0=1.0), _buttons(DEADMAN), connected=False) == (0.0, 0.0)
    assert gate.step(_axes(a0=1.0), _buttons(DEADMAN), connected=False) is None
    assert gate.release() is None


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"dead_zone": 0.6}, "dead_zone"),
        ({"dead_zone": -0.1}, "dead_zone"),
        ({"dead_zone": float("nan")}, "dead_zone"),
        ({"deadman_button": -1}, "deadman_button"),
        ({"z_axis": 1}, "three different axes"),
        ({"x_axis": True}, "x_axis"),
    ],
)
def test_a_bad_mapping_is_refused(kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        GamepadMapping(**kwargs)


def test_the_mapping_needs_no_pygame_and_the_device_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame raises ImportError
    assert deflection_from_axes(GamepadMapping(), _axes(a0=1.0), tip=False) == (1.0, 0.0)
    with pytest.raises(InvalidInputError, match=r"pip install 'continuum-planner\[gamepad\]'"):
        Gamepad(PAD, 6, 11)


# ---------------------------------------------------------------------------
# the device layer, driven through pygame's event queue
# ---------------------------------------------------------------------------


@pytest.fixture
def pygame():
    pygame = import_pygame()
    pygame.event.clear()
    yield pygame
    pygame.event.clear()


def _post(pygame, *events):
    for kind, fields in events:
        pygame.event.post(pygame.event.Event(kind, **fields))


def _axis(pygame, axis, value, pad=PAD):
    return pygame.JOYAXISMOTION, {"joy": pad, "instance_id": pad, "axis": axis, "value": value}


def _button(pygame, button, down, pad=PAD):
    kind = pygame.JOYBUTTONDOWN if down else pygame.JOYBUTTONUP
    return kind, {"joy": pad, "instance_id": pad, "button": button}


def _removed(pygame, pad=PAD):
    return pygame.JOYDEVICEREMOVED, {"instance_id": pad}


def test_the_pad_keeps_its_own_axes_and_buttons_from_the_queue(pygame):
    assert pygame.joystick.get_count() >= 0  # initialised: no "joystick module not initialized"
    pad = Gamepad(PAD, 6, 11)
    _post(pygame, _axis(pygame, 0, 0.5), _axis(pygame, 1, -0.25), _button(pygame, DEADMAN, True))
    _post(pygame, _axis(pygame, 0, -0.9, pad=OTHER), _button(pygame, 2, True, pad=OTHER), _removed(pygame, OTHER))
    _post(pygame, _axis(pygame, 9, 1.0), _button(pygame, 20, True))  # beyond what the pad has: ignored
    pad.pump()
    assert pad.axes == [0.5, -0.25, 0.0, 0.0, 0.0, 0.0]
    assert pad.buttons == _buttons(DEADMAN) and pad.connected
    assert pygame.event.peek() is False  # the queue was emptied
    _post(pygame, _button(pygame, DEADMAN, False), _button(pygame, 1, True))
    pad.pump()
    assert pad.buttons == _buttons(1) and pad.connected
    _post(pygame, _removed(pygame))
    pad.pump()
    assert not pad.connected and isinstance(pad.lost(), GamepadDisconnectedError)


def test_the_pad_refuses_a_mapping_it_cannot_serve(pygame):
    small = Gamepad(PAD, 4, 4, name="'tiny'")
    small.check(GamepadMapping(z_axis=3, deadman_button=3), tip=True)
    with pytest.raises(InvalidInputError, match=r"--z-axis: 'tiny' has 4 axes \(0 to 3\), no axis 4"):
        small.check(GamepadMapping(), tip=True)
    small.check(GamepadMapping(deadman_button=3), tip=False)  # section modes read no z
    with pytest.raises(InvalidInputError, match=r"--deadman-button: 'tiny' has 4 buttons \(0 to 3\), no button 4"):
        small.check(GamepadMapping(), tip=False)


class _Publisher:
    def __init__(self):
        self.sent = []  # (tick, message)
        self.tick = 0

    def put(self, payload: bytes) -> None:
        self.sent.append((self.tick, json.loads(payload)))


class _Clock:
    """The loop's clock and sleep: sleeping advances the clock and posts the next tick's events (no time
    passes)."""

    def __init__(self, pygame, ticks, publisher):
        self.pygame, self.ticks, self.publisher = pygame, ticks, publisher
        self.now = 100.0
        self.delays = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, delay: float) -> None:
        self.delays.append(delay)
        self.now += delay
        self.publisher.tick += 1
        if self.publisher.tick >= len(self.ticks):
            raise KeyboardInterrupt
        _post(self.pygame, *self.ticks[self.publisher.tick])


def _drive(pygame, mode, ticks, publisher=None):
    """Run the send loop, posting ``ticks[k]`` (events) before tick k; after the last tick Ctrl-C."""
    args = argparse.Namespace(teleop_mode=mode, section=None if mode == "tip" else 2, scale="uniform", rate=50.0)
    publisher = publisher or _Publisher()
    clock = _Clock(pygame, ticks, publisher)
    _post(pygame, *ticks[0])
    try:
        cli_teleop._gamepad(args, publisher, Gamepad(PAD, 6, 11), GamepadMapping(), sleep=clock.sleep, clock=clock)
    finally:
        assert clock.delays == pytest.approx([1.0 / 50.0] * len(clock.delays))  # at --rate
    return publisher.sent


def _section(mode, x, y):
    return {
        "mode": mode,
        "section": 2,
        "x": pytest.approx(x, abs=1e-12),
        "y": pytest.approx(y, abs=1e-12),
        "scale": "uniform",
    }


def test_the_loop_sends_the_stick_only_while_the_deadman_is_held(pygame, capsys):
    r = math.hypot(1.0, 0.3)
    ticks = [
        [_axis(pygame, 0, 0.3), _axis(pygame, 1, -0.4)],  # 0: not held: nothing
        [_button(pygame, DEADMAN, True)],  # 1: held: the stick
        [_axis(pygame, 0, 1.0), _axis(pygame, 1, -0.3)],  # 2: moved beyond the disc: clipped
        [_button(pygame, DEADMAN, False, pad=OTHER), _axis(pygame, 0, 0.0, pad=OTHER)],  # 3: another pad's
        [_button(pygame, DEADMAN, False)],  # 4: released: one zero
        [_axis(pygame, 0, -1.0)],  # 5: nothing
        [],  # 6: nothing, then Ctrl-C: nothing (not held)
    ]
    sent = _drive(pygame, "velocity", ticks)
    assert sent == [
        (1, _section("velocity", 0.6 * HALF, 0.8 * HALF)),
        (2, _section("velocity", 1.0 / r, 0.3 / r)),
        (3, _section("velocity", 1.0 / r, 0.3 / r)),
        (4, _section("velocity", 0.0, 0.0)),
    ]
    err = capsys.readouterr().err
    assert "hold button 4" in err and "dead-man held: x +0.27 y +0.37" in err and "Ctrl-C quits" in err


def test_in_position_mode_a_release_sends_nothing(pygame):
    ticks = [[_axis(pygame, 0, 0.5), _button(pygame, DEADMAN, True)], [_button(pygame, DEADMAN, False)], []]
    assert _drive(pygame, "position", ticks) == [(0, _section("position", HALF, 0.0))]
    # Ctrl-C while held: nothing more either (zero would straighten the section)
    assert _drive(pygame, "grasp", [[_axis(pygame, 0, 0.5), _button(pygame, DEADMAN, True)]]) == [
        (0, _section("grasp", HALF, 0.0))
    ]


def test_ctrl_c_while_held_sends_one_zero_and_returns(pygame):
    ticks = [[_axis(pygame, 0, 0.6), _axis(pygame, 4, -0.5), _button(pygame, DEADMAN, True)], []]
    sent = _drive(pygame, "tip", ticks)
    tip = {"mode": "tip", "x": pytest.approx(0.52 / 0.92), "y": 0.0, "z": pytest.approx(HALF)}
    assert sent == [(0, tip), (1, tip), (2, {"mode": "tip", "x": 0.0, "y": 0.0, "z": 0.0})]


def test_a_removed_pad_stops_sending_with_the_error(pygame):
    ticks = [
        [_axis(pygame, 0, 0.5), _button(pygame, DEADMAN, True)],
        [_removed(pygame), _axis(pygame, 0, 1.0)],  # removed while held: one zero, then the error
        [_button(pygame, DEADMAN, True)],  # (never reached)
    ]
    publisher = _Publisher()
    with pytest.raises(GamepadDisconnectedError, match="was disconnected; stopped sending"):
        _drive(pygame, "velocity", ticks, publisher)
    assert publisher.sent == [(0, _section("velocity", HALF, 0.0)), (1, _section("velocity", 0.0, 0.0))]
    assert publisher.tick == 1  # the loop slept once: it ended at the removal
    publisher = _Publisher()
    with pytest.raises(GamepadDisconnectedError):  # removed while released: nothing at all
        _drive(pygame, "tip", [[_axis(pygame, 0, 0.5)], [_removed(pygame)], []], publisher)
    assert publisher.sent == [] and publisher.tick == 1


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--gamepad", "--script", "stick.txt"],
            "give one of --script FILE, --circle SECONDS, --keyboard or --gamepad",
        ),
        (["--gamepad", "--keyboard"], "give one of"),
        (["--circle", "5", "--deadman-button", "5"], "--deadman-button: goes with --gamepad"),
        (["--circle", "5", "--gamepad-index", "1"], "--gamepad-index: goes with --gamepad"),
        (["--gamepad", "--gamepad-index", "-1"], "--gamepad-index: joysticks count from 0, got -1"),
        (["--gamepad", "--deadman-button", "-2"], "--deadman-button: buttons count from 0"),
        (["--gamepad", "--dead-zone", "0.7"], r"--dead-zone: a share of full deflection between 0 and 0.5"),
        (["--gamepad", "--dead-zone", "nan"], "--dead-zone"),
        (["--gamepad", "--z-axis", "3"], "--z-axis: only tip mode reads z"),
    ],
)
def test_the_cli_refuses_bad_gamepad_options(extra, message, capsys):
    assert main(["teleop", "velocity", "--section", "2", "--robot", "test", *extra]) == 2
    err = capsys.readouterr().err
    assert "continuum teleop: error:" in err, err
    assert message in err, err


def test_the_cli_refuses_a_z_axis_of_the_left_stick(capsys):
    assert main(["teleop", "tip", "--robot", "test", "--gamepad", "--z-axis", "1"]) == 2
    assert "--z-axis: axes 0 and 1 are the left stick's x and y" in capsys.readouterr().err


def test_the_cli_without_pygame_says_which_extra_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pygame", None)
    assert main(["teleop", "velocity", "--section", "2", "--robot", "test", "--gamepad"]) == 2
    assert "pip install 'continuum-planner[gamepad]'" in capsys.readouterr().err


@pytest.mark.integration
def test_the_cli_with_no_joystick_says_so_headless_and_quietly(pygame):
    count = pygame.joystick.get_count()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SDL_", "PYGAME_")) and k != "DISPLAY"}
    out = subprocess.run(
        [sys.executable, "-m", "service.cli", "teleop", "tip", "--robot", "test", "--gamepad"]
        + ([] if count == 0 else ["--gamepad-index", str(count)]),  # a joystick is attached: one past the last
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert out.returncode == 2, out
    expected = "no joystick found (pygame sees 0)" if count == 0 else f"no joystick {count}; pygame sees {count}"
    assert f"continuum teleop: error: --gamepad{'' if count == 0 else '-index'}: {expected}" in out.stderr, out.stderr
    assert out.stdout == "" and "pygame-ce" not in out.stderr  # no "Hello from the pygame community" banner
