"""Vibro-haptic feedback (paper section IV-C): estimated force magnitude -> discrete vibration levels.

"Vibration frequency increases discretely as force magnitude increases": |f| (N, the estimated
robot-on-environment force at the TCP) falls into one of ``len(thresholds) + 1`` levels; level 0 is silent,
level k >= 1 pulses the handheld controller at ``frequencies_hz[k-1]`` with ``intensities[k-1]`` (0..1).
A hysteresis band below each threshold keeps the level from flickering when |f| hovers at a threshold.

Devices: ``FakeHapticDevice`` (records calls, for tests) and ``PygameRumble`` (a game controller's rumble
motors, switched on and off at the level's pulse frequency by ``update(t)`` from the 25 Hz loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any, Protocol, runtime_checkable

from filic.errors import FilicError


@dataclass(frozen=True)
class HapticMap:
    """Force thresholds (N, ascending), per-level pulse frequency (Hz) and intensity (0..1), hysteresis (N).

    The default frequencies are 25 Hz / (12, 8, 6, 4, 2): whole numbers of 40 ms outer ticks per pulse period,
    so a 25 Hz ``update`` reproduces them exactly (12.5 Hz = one tick on, one tick off, the fastest it can).
    """

    thresholds_n: tuple[float, ...] = (1.0, 3.0, 6.0, 10.0, 15.0)
    frequencies_hz: tuple[float, ...] = (25 / 12, 25 / 8, 25 / 6, 25 / 4, 25 / 2)
    intensities: tuple[float, ...] = (0.35, 0.5, 0.65, 0.8, 1.0)
    hysteresis_n: float = 0.3  # a level drops only when |f| < its threshold - this

    def __post_init__(self) -> None:
        th, fr, it = self.thresholds_n, self.frequencies_hz, self.intensities
        if not th:
            raise FilicError("a haptic map needs at least one force threshold")
        if len(fr) != len(th) or len(it) != len(th):
            raise FilicError(f"a haptic map needs one frequency and one intensity per threshold ({len(th)}), "
                             f"got {len(fr)} and {len(it)}")
        if not all(math.isfinite(t) and t > 0 for t in th) or any(b <= a for a, b in pairwise(th)):
            raise FilicError(f"haptic thresholds must be positive and strictly increasing, got {list(th)}")
        if not all(math.isfinite(f) and f > 0 for f in fr) or any(b <= a for a, b in pairwise(fr)):
            raise FilicError(f"haptic frequencies must be positive and strictly increasing, got {list(fr)}")
        if not all(0.0 <= i <= 1.0 for i in it):
            raise FilicError(f"haptic intensities must lie in [0, 1], got {list(it)}")
        if not (math.isfinite(self.hysteresis_n) and 0.0 <= self.hysteresis_n < th[0]):
            raise FilicError(f"haptic hysteresis must be in [0, {th[0]:g}) N, got {self.hysteresis_n}")

    @property
    def n_levels(self) -> int:
        """Number of vibrating levels (level 0, silent, not counted)."""
        return len(self.thresholds_n)

    def level(self, force_n: float, previous: int | None = None) -> int:
        """The level (0 silent .. n_levels) for a force magnitude |f| (N).

        Without ``previous``: the number of thresholds <= |f|. With it, the level rises at a threshold but
        falls only ``hysteresis_n`` below it. A non-finite force gives 0 (no trustworthy estimate: silence).
        """
        f = abs(float(force_n))
        if not math.isfinite(f):
            return 0
        th = self.thresholds_n
        lvl = 0 if previous is None else min(max(int(previous), 0), len(th))
        while lvl < len(th) and f >= th[lvl]:
            lvl += 1
        band = 0.0 if previous is None else self.hysteresis_n
        while lvl > 0 and f < th[lvl - 1] - band:
            lvl -= 1
        return lvl

    def frequency_hz(self, level: int) -> float:
        """Pulse frequency (Hz) of a level; 0 for level 0."""
        return 0.0 if level <= 0 else self.frequencies_hz[min(level, self.n_levels) - 1]

    def intensity(self, level: int) -> float:
        """Vibration intensity (0..1) of a level; 0 for level 0."""
        return 0.0 if level <= 0 else self.intensities[min(level, self.n_levels) - 1]


@runtime_checkable
class HapticDevice(Protocol):
    """Something that vibrates: ``play`` a level until told otherwise, ``stop``, ``update`` every outer tick."""

    def play(self, level: int, frequency_hz: float, intensity: float) -> None:
        """Vibrate in pulses of ``frequency_hz`` (Hz) at ``intensity`` (0..1) until the next play/stop."""
        ...

    def stop(self) -> None:
        """Stop vibrating."""
        ...

    def update(self, t: float) -> None:
        """Advance a pulse pattern to time ``t`` (s, monotonic); called once per outer tick."""
        ...


@dataclass
class FakeHapticDevice:
    """Records every call: ``calls`` holds ("play", level, frequency_hz, intensity), ("stop",), ("update", t)."""

    calls: list[tuple[Any, ...]] = field(default_factory=list)
    level: int = 0  # what it is playing now (0: silent)

    def play(self, level: int, frequency_hz: float, intensity: float) -> None:
        self.calls.append(("play", level, frequency_hz, intensity))
        self.level = level

    def stop(self) -> None:
        self.calls.append(("stop",))
        self.level = 0

    def update(self, t: float) -> None:
        self.calls.append(("update", t))

    def plays(self) -> list[tuple[Any, ...]]:
        """Only the play and stop calls, in order."""
        return [c for c in self.calls if c[0] != "update"]


class NullHapticDevice:
    """No feedback (``--haptics none``)."""

    def play(self, level: int, frequency_hz: float, intensity: float) -> None:
        pass

    def stop(self) -> None:
        pass

    def update(self, t: float) -> None:
        pass


def open_joystick(index: int = 0) -> Any:
    """The pygame joystick ``index`` (initialised); one-line FilicError when none is connected."""
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - pygame is a dependency
        raise FilicError("joystick devices need pygame (pip install pygame)") from exc
    if not pygame.display.get_init():
        try:  # joystick events are pumped through the video subsystem (any driver, offscreen included)
            pygame.display.init()
        except pygame.error as exc:
            raise FilicError(f"cannot start pygame's event system for the joystick: {exc}") from exc
    pygame.joystick.init()
    count = pygame.joystick.get_count()
    if count == 0:
        raise FilicError("no joystick/gamepad connected (pygame sees none); plug one in or teleoperate with the "
                         "keyboard")
    if not 0 <= index < count:
        raise FilicError(f"joystick index {index} out of range: {count} connected")
    joy = pygame.joystick.Joystick(index)
    joy.init()
    return joy


class PygameRumble:
    """A game controller's rumble motors, pulsed at the level's frequency (50 % duty by default).

    ``update(t)`` decides on/off from the pulse phase (t - start of the level) * f; each "on" sends
    ``rumble(intensity, intensity, on_ms)`` so the motors stop by themselves if the loop stalls. ``joystick``
    is anything with pygame's ``rumble(low, high, duration_ms) -> bool`` and ``stop_rumble()`` (the
    ``GamepadDevice``'s joystick can be shared); None opens joystick ``index``.
    """

    def __init__(self, joystick: Any | None = None, index: int = 0, duty: float = 0.5,
                 min_on_ms: int = 45) -> None:
        if not 0.0 < duty <= 1.0:
            raise FilicError(f"rumble duty must be in (0, 1], got {duty}")
        self.joystick = joystick if joystick is not None else open_joystick(index)
        if not self.joystick.rumble(0.0, 0.0, 1):
            name = getattr(self.joystick, "get_name", lambda: "the joystick")()
            raise FilicError(f"{name} has no rumble support (SDL refused a rumble); use --haptics none")
        self.duty = duty
        self.min_on_ms = min_on_ms
        self.level = 0
        self.frequency_hz = 0.0
        self.intensity = 0.0
        self.on = False
        self._t0: float | None = None  # start of the present level's pulse train (s)

    def play(self, level: int, frequency_hz: float, intensity: float) -> None:
        if level != self.level or frequency_hz != self.frequency_hz or intensity != self.intensity:
            self._t0 = None  # restart the pulse train at the next update
            self.on = False
        self.level, self.frequency_hz, self.intensity = level, frequency_hz, intensity
        if level <= 0 or intensity <= 0 or frequency_hz <= 0:
            self.stop()

    def stop(self) -> None:
        self.level, self.frequency_hz, self.intensity = 0, 0.0, 0.0
        self._t0 = None
        if self.on:
            self.joystick.stop_rumble()
        self.on = False

    def update(self, t: float) -> None:
        if self.level <= 0:
            return
        if self._t0 is None:
            self._t0 = t
        phase = ((t - self._t0) * self.frequency_hz + 1e-9) % 1.0  # 1e-9: ticks landing on an edge round up
        want = phase < self.duty
        if want and not self.on:
            on_ms = max(self.min_on_ms, round(1000.0 * self.duty / self.frequency_hz))
            self.joystick.rumble(self.intensity, self.intensity, on_ms)
        elif not want and self.on:
            self.joystick.stop_rumble()
        self.on = want


def make_haptic_device(name: str, joystick: Any | None = None) -> HapticDevice:
    """``"rumble"`` (PygameRumble), ``"none"`` (NullHapticDevice) or ``"fake"`` (FakeHapticDevice)."""
    if name == "rumble":
        return PygameRumble(joystick)
    if name == "none":
        return NullHapticDevice()
    if name == "fake":
        return FakeHapticDevice()
    raise FilicError(f"unknown haptic device {name!r} (known: rumble, none, fake)")
