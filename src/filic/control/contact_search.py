"""Contact search: a spiral of the TCP target while the tool is pressed and stuck (beyond the paper).

A peg that lands a fraction of a millimetre beside a hole rests on its rim; friction holds it there, and a
policy that cannot tell the miss's direction (at 96x128 pixels a pixel is about a millimetre) commands no lateral
lead, so it stays until the episode ends (measured: every failure of every Table II variant, ``docs/experiments.md``).
Industrial assembly breaks such stalls with a search motion under compliance; this is the simplest: while the
estimated press is at least ``press_n`` and the tip has not gone down by ``descent_m`` over the last
``window_ticks`` outer ticks, the target is offset (m, world x/y) along an Archimedean spiral around the policy's
target: one turn every ``period_ticks`` ticks, the radius starting at ``amplitude_m`` and growing by as much a
turn, up to ``max_factor`` times it. The compliant inner loop turns the offset into a lateral push that overcomes
the friction and drags the peg around its resting point, so that it drops into a hole within about the radius
minus the friction deadband. It reads only what a sensorless robot has: the estimated wrench (robot on
environment, world frame, so a press is f_z < 0) and the measured TCP position; no task geometry.

It is an execution layer around any policy, off unless asked for (``filic eval --contact-search-mm``): with it,
every variant gets the same force-triggered search, so it is not part of the Table II comparison of policies.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from filic.errors import FilicError


@dataclass(frozen=True)
class ContactSearchConfig:
    """Spiral start radius and growth per turn (m), its largest radius (times the start), its period (outer
    ticks), the trigger press (N) and the stall test (ticks, m)."""

    amplitude_m: float = 0.0015
    max_factor: float = 3.0
    period_ticks: int = 25
    press_n: float = 3.0
    window_ticks: int = 5
    descent_m: float = 0.0002

    def validate(self) -> ContactSearchConfig:
        """Raise FilicError on values that cannot work; return self."""
        if not 0.0 < self.amplitude_m <= 0.01:
            raise FilicError(f"the contact search amplitude must be in (0, 10] mm, got {1000 * self.amplitude_m:g} mm")
        if (self.period_ticks < 4 or self.window_ticks < 1 or self.press_n <= 0.0 or self.descent_m <= 0.0
                or self.max_factor < 1.0):
            raise FilicError("contact search: period_ticks >= 4, window_ticks >= 1, press_n > 0, descent_m > 0 and "
                             "max_factor >= 1")
        return self

    @classmethod
    def from_mm(cls, amplitude_mm: float) -> ContactSearchConfig:
        """The default search with this start radius (mm, a ``--contact-search-mm`` value), validated."""
        return cls(amplitude_m=amplitude_mm / 1000).validate()


def spiral_offset(ticks: int, config: ContactSearchConfig = ContactSearchConfig(),
                  start_angle: float = 0.0) -> np.ndarray:
    """The search's x/y offset (m, world) ``ticks`` outer ticks into it: an Archimedean spiral, one turn every
    ``period_ticks`` (counter-clockwise seen from above), the radius ``amplitude_m`` at the start, growing by as
    much a turn, up to ``max_factor`` times it; its first offset points ``start_angle`` (rad) from world +x.
    Shared by ``ContactSearch`` and the scripted expert's blind search (``ExpertConfig.search``)."""
    turns = ticks / config.period_ticks
    radius = config.amplitude_m * min(1.0 + turns, config.max_factor)
    angle = 2.0 * np.pi * turns + start_angle
    return radius * np.array([np.cos(angle), np.sin(angle)])


class ContactSearch:
    """``apply(target, tip, wrench)`` -> the target (m, world), offset along a spiral while pressed and stalled."""

    def __init__(self, config: ContactSearchConfig = ContactSearchConfig()) -> None:
        self.cfg = config.validate()
        self.reset()

    def reset(self) -> None:
        """Forget the tip's history and the spiral's phase (a new episode)."""
        self._heights: deque[float] = deque(maxlen=self.cfg.window_ticks + 1)
        self.active_ticks = 0  # how many ticks the search has offset the target (this episode): the spiral's phase

    def stalled_under_press(self, tip: np.ndarray, wrench: np.ndarray) -> bool:
        """Whether the estimated press is at least ``press_n`` and the tip has not gone down by ``descent_m`` over
        the last ``window_ticks`` ticks; call once per tick."""
        self._heights.append(float(tip[2]))
        if len(self._heights) <= self.cfg.window_ticks:
            return False
        return -float(wrench[2]) >= self.cfg.press_n and self._heights[0] - self._heights[-1] < self.cfg.descent_m

    def apply(self, target: np.ndarray, tip: np.ndarray, wrench: np.ndarray) -> np.ndarray:
        """The target to execute this tick (m, world, (3,)) given the policy's ``target``, the measured TCP
        position ``tip`` (m, world) and the estimated wrench (6,) (N, Nm, robot on environment, world frame)."""
        target = np.array(target, dtype=float)
        if not self.stalled_under_press(tip, wrench):
            return target
        target[:2] += spiral_offset(self.active_ticks, self.cfg)
        self.active_ticks += 1
        return target
