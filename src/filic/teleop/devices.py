"""Teleoperation input devices: a Cartesian velocity command and the recording buttons, polled at 25 Hz.

Every device's ``poll()`` returns a ``DeviceCommand``: ``velocity`` (3,) is the commanded TCP velocity in the
world frame (x forward, y left, z up) as a fraction of the teleoperation speed, each axis in [-1, 1]
(``TeleopSource`` multiplies by its ``speed_m_s`` and caps the norm at 1); the buttons are edge events
(record = start/stop recording, discard, quit) plus the held ``slow`` mode.

- ``KeyboardDevice``: a pygame window; arrows = x (up/down) and y (left/right), W/S or PageUp/PageDown = z,
  space = record, backspace = discard, esc = quit, shift = slow. Needs a display.
- ``GamepadDevice``: a pygame joystick; sticks with a deadzone and an expo curve, buttons (``GamepadMap``).
- ``SpaceMouseDevice``: a 3Dconnexion SpaceMouse through the optional ``pyspacemouse`` package.
- ``ScriptedDevice``: a list of (duration_s, velocity) segments, for tests and demos.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from filic.errors import FilicError
from filic.teleop.haptics import open_joystick


@dataclass(frozen=True)
class DeviceCommand:
    """One poll: velocity (3,) world x y z, fraction of full speed in [-1, 1]; button edges; slow held."""

    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    record: bool = False  # pressed since the last poll: start/stop recording
    discard: bool = False  # pressed since the last poll: drop the episode being recorded
    quit: bool = False  # pressed since the last poll: end the session
    slow: bool = False  # held: fine-motion mode


@runtime_checkable
class InputDevice(Protocol):
    """A teleoperation input: ``poll()`` once per outer tick, ``close()`` at the end."""

    def poll(self) -> DeviceCommand: ...

    def close(self) -> None: ...


def shape_axis(value: float, deadzone: float, expo: float) -> float:
    """A stick axis in [-1, 1] -> command in [-1, 1]: zero inside ``deadzone``, rescaled outside, then expo.

    expo in [0, 1] blends linear and cubic: out = sign(u) ((1 - expo) |u| + expo |u|^3), u the rescaled
    deflection, so small deflections move finely and full deflection is still full speed.
    """
    v = float(np.clip(value, -1.0, 1.0))
    a = abs(v)
    if a <= deadzone:
        return 0.0
    u = (a - deadzone) / (1.0 - deadzone)
    return math.copysign((1.0 - expo) * u + expo * u**3, v)


# -- scripted -----------------------------------------------------------------------------------------------


class ScriptedDevice:
    """Plays (duration_s, velocity (3,)) segments, one poll per ``1 / rate_hz`` s; zero velocity afterwards.

    ``events`` maps a poll index (0-based) to button names ("record", "discard", "quit", "slow") pressed at
    that poll. ``finished`` turns True once every segment has been played.
    """

    def __init__(self, segments: Sequence[tuple[float, Sequence[float]]], rate_hz: float = 25.0,
                 events: dict[int, Sequence[str]] | None = None) -> None:
        if rate_hz <= 0:
            raise FilicError(f"scripted device rate must be positive, got {rate_hz}")
        self.rate_hz = rate_hz
        self._velocities: list[np.ndarray] = []
        for duration, vel in segments:
            v = np.asarray(vel, dtype=float).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise FilicError(f"a scripted velocity is 3 finite numbers, got {list(np.ravel(vel))}")
            if duration < 0:
                raise FilicError(f"a scripted duration must be non-negative, got {duration}")
            self._velocities += [v] * round(duration * rate_hz)
        known = {"record", "discard", "quit", "slow"}
        self.events = {int(k): tuple(v) for k, v in (events or {}).items()}
        for names in self.events.values():
            bad = set(names) - known
            if bad:
                raise FilicError(f"unknown scripted button(s) {sorted(bad)} (known: {', '.join(sorted(known))})")
        self.polls = 0

    @property
    def finished(self) -> bool:
        return self.polls >= len(self._velocities)

    def poll(self) -> DeviceCommand:
        i = self.polls
        self.polls += 1
        vel = self._velocities[i].copy() if i < len(self._velocities) else np.zeros(3)
        names = self.events.get(i, ())
        return DeviceCommand(vel, record="record" in names, discard="discard" in names, quit="quit" in names,
                             slow="slow" in names)

    def close(self) -> None:
        pass


# -- keyboard -----------------------------------------------------------------------------------------------

_HEADLESS_DRIVERS = ("dummy", "offscreen")


class KeyboardDevice:
    """Keyboard teleoperation through a small pygame window (it must have focus).

    Keys held are tracked from KEYDOWN/KEYUP events (released all when the window loses focus, so a key
    cannot stick). ``allow_headless=True`` accepts SDL's dummy/offscreen video drivers (tests post events).
    """

    def __init__(self, window_size: tuple[int, int] = (320, 120), allow_headless: bool = False) -> None:
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - pygame is a dependency
            raise FilicError("keyboard teleop needs pygame (pip install pygame)") from exc
        self._pg = pygame
        try:
            pygame.display.init()
        except pygame.error as exc:
            raise FilicError(f"keyboard teleop needs a display: pygame cannot open one ({exc})") from exc
        driver = pygame.display.get_driver()
        if driver in _HEADLESS_DRIVERS and not allow_headless:
            pygame.display.quit()
            raise FilicError(f"keyboard teleop needs a display (SDL video driver is {driver!r}: no DISPLAY or "
                             "WAYLAND_DISPLAY); run it on a desktop or teleoperate with a gamepad")
        self.screen = pygame.display.set_mode(window_size)
        pygame.display.set_caption("filic teleop: arrows x/y, W/S z, space record, backspace discard, esc quit")
        k = pygame
        self._axis_keys: dict[int, tuple[int, float]] = {
            k.K_UP: (0, 1.0), k.K_DOWN: (0, -1.0), k.K_LEFT: (1, 1.0), k.K_RIGHT: (1, -1.0),
            k.K_w: (2, 1.0), k.K_s: (2, -1.0), k.K_PAGEUP: (2, 1.0), k.K_PAGEDOWN: (2, -1.0),
        }
        self._slow_keys = {k.K_LSHIFT, k.K_RSHIFT}
        self._held: set[int] = set()

    def poll(self) -> DeviceCommand:
        pg = self._pg
        record = discard = quit_ = False
        for ev in pg.event.get():
            if ev.type == pg.KEYDOWN:
                self._held.add(ev.key)
                record |= ev.key == pg.K_SPACE
                discard |= ev.key == pg.K_BACKSPACE
                quit_ |= ev.key == pg.K_ESCAPE
            elif ev.type == pg.KEYUP:
                self._held.discard(ev.key)
            elif ev.type == pg.WINDOWFOCUSLOST:
                self._held.clear()
            elif ev.type == pg.QUIT:
                quit_ = True
        vel = np.zeros(3)
        for key in self._held:
            axis = self._axis_keys.get(key)
            if axis is not None:
                vel[axis[0]] += axis[1]
        return DeviceCommand(np.clip(vel, -1.0, 1.0), record=record, discard=discard, quit=quit_,
                             slow=bool(self._held & self._slow_keys))

    def close(self) -> None:
        self._pg.display.quit()


# -- gamepad ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GamepadMap:
    """Which joystick axis drives which world axis (index, sign) and which buttons do what.

    Defaults: an Xbox-style pad under SDL on Linux. Left stick up = +x (away from the operator), left stick
    right = -y, right stick up = +z (SDL stick axes read +1 when pushed down or right). A = record, B = discard,
    Start = quit, LB (held) = slow.
    """

    x_axis: tuple[int, float] = (1, -1.0)
    y_axis: tuple[int, float] = (0, -1.0)
    z_axis: tuple[int, float] = (4, -1.0)
    record_button: int = 0
    discard_button: int = 1
    quit_button: int = 7
    slow_button: int = 4
    deadzone: float = 0.12
    expo: float = 0.4

    def __post_init__(self) -> None:
        if not 0.0 <= self.deadzone < 1.0:
            raise FilicError(f"gamepad deadzone must be in [0, 1), got {self.deadzone}")
        if not 0.0 <= self.expo <= 1.0:
            raise FilicError(f"gamepad expo must be in [0, 1], got {self.expo}")


class GamepadDevice:
    """A pygame joystick: three stick axes -> x y z command (deadzone + expo), buttons -> edges.

    ``joystick`` is anything with pygame's ``get_numaxes/get_axis/get_numbuttons/get_button`` (tests pass a
    fake); None opens joystick ``index`` (one-line FilicError when none is connected). The same joystick can
    drive a ``PygameRumble`` (``device.joystick``).
    """

    def __init__(self, mapping: GamepadMap | None = None, joystick: Any | None = None, index: int = 0) -> None:
        self.map = mapping or GamepadMap()
        self._own = joystick is None
        self.joystick = joystick if joystick is not None else open_joystick(index)
        n_axes, n_buttons = self.joystick.get_numaxes(), self.joystick.get_numbuttons()
        m = self.map
        for name, (idx, _) in (("x", m.x_axis), ("y", m.y_axis), ("z", m.z_axis)):
            if not 0 <= idx < n_axes:
                raise FilicError(f"gamepad {name} axis {idx} does not exist ({n_axes} axes); set GamepadMap")
        for name, idx in (("record", m.record_button), ("discard", m.discard_button),
                          ("quit", m.quit_button), ("slow", m.slow_button)):
            if not 0 <= idx < n_buttons:
                raise FilicError(f"gamepad {name} button {idx} does not exist ({n_buttons} buttons); "
                                 "set GamepadMap")
        self._prev = {"record": False, "discard": False, "quit": False}

    def _pump(self) -> None:
        if self._own:
            import pygame

            pygame.event.pump()

    def poll(self) -> DeviceCommand:
        self._pump()
        m, joy = self.map, self.joystick
        vel = np.array([sign * shape_axis(joy.get_axis(idx), m.deadzone, m.expo)
                        for idx, sign in (m.x_axis, m.y_axis, m.z_axis)])
        edges = {}
        for name, idx in (("record", m.record_button), ("discard", m.discard_button), ("quit", m.quit_button)):
            down = bool(joy.get_button(idx))
            edges[name] = down and not self._prev[name]
            self._prev[name] = down
        return DeviceCommand(vel, record=edges["record"], discard=edges["discard"], quit=edges["quit"],
                             slow=bool(joy.get_button(m.slow_button)))

    def close(self) -> None:
        if self._own:
            self.joystick.quit()


# -- SpaceMouse ---------------------------------------------------------------------------------------------


class SpaceMouseDevice:
    """A 3Dconnexion SpaceMouse through ``pyspacemouse`` (optional: ``pip install pyspacemouse``, needs hidapi).

    Translation axes x y z (each in [-1, 1]) times ``signs`` -> command, with a deadzone; button 0 = record,
    button 1 = discard. ``mouse`` is anything with ``read()`` returning a state with x, y, z and buttons
    (tests pass a fake); None opens the first SpaceMouse.
    """

    def __init__(self, mouse: Any | None = None, signs: tuple[float, float, float] = (1.0, 1.0, 1.0),
                 deadzone: float = 0.05) -> None:
        if mouse is None:
            try:
                import pyspacemouse
            except ImportError as exc:
                raise FilicError("the SpaceMouse needs the optional package pyspacemouse (pip install "
                                 "pyspacemouse; it needs the hidapi library)") from exc
            try:
                mouse = pyspacemouse.open()
            except Exception as exc:  # the library raises its own errors when no device is found
                raise FilicError(f"no SpaceMouse could be opened: {exc}") from exc
            if not mouse:
                raise FilicError("no SpaceMouse connected (pyspacemouse found none)")
        self.mouse = mouse
        self.signs = np.asarray(signs, dtype=float)
        self.deadzone = deadzone
        self._prev = [False, False]

    def poll(self) -> DeviceCommand:
        state = self.mouse.read()
        raw = np.array([state.x, state.y, state.z], dtype=float)
        vel = np.array([shape_axis(v, self.deadzone, 0.0) for v in raw]) * self.signs
        buttons = list(getattr(state, "buttons", None) or getattr(state, "button", None) or [])
        down = [bool(buttons[i]) if i < len(buttons) else False for i in range(2)]
        edges = [d and not p for d, p in zip(down, self._prev)]
        self._prev = down
        return DeviceCommand(vel, record=edges[0], discard=edges[1])

    def close(self) -> None:
        close = getattr(self.mouse, "close", None)
        if callable(close):
            close()


DEVICES = ("keyboard", "gamepad", "spacemouse", "scripted")


def make_device(name: str, **kwargs: Any) -> InputDevice:
    """An input device by name (``DEVICES``); ``kwargs`` go to its constructor."""
    if name == "keyboard":
        return KeyboardDevice(**kwargs)
    if name == "gamepad":
        return GamepadDevice(**kwargs)
    if name == "spacemouse":
        return SpaceMouseDevice(**kwargs)
    if name == "scripted":
        if "segments" not in kwargs:
            raise FilicError("the scripted device needs segments=[(duration_s, (vx, vy, vz)), ...]")
        return ScriptedDevice(**kwargs)
    raise FilicError(f"unknown teleop device {name!r} (known: {', '.join(DEVICES)})")
