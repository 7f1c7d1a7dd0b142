"""Fault injection: a RobotInterface wrapper around a simulated robot that corrupts what ``read`` returns.

Faults are scheduled by read index (the host loop reads once per 250 Hz tick):

- ``nan``: joint ``joint``'s position and velocity read NaN;
- ``frozen``: every reading repeats the one taken at the start of the fault (a stuck driver or bus);
- ``spike``: joint ``joint``'s torque reads ``magnitude`` Nm too high (an outlier in the current reading);
- ``lost``: ``read`` raises ``StaleReading`` (a lost motor reply, as a driver without cached state reports it);
- ``stale_flag``: ``read`` returns the previous reading and ``stale[joint]`` is True (the way
  ``filic.hardware.robot.HardwareRobot`` reports a lost reply).

Every command sent is kept (``sent``) so a test can check that none was non-finite.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from filic.control.safety import StaleReading
from filic.errors import FilicError
from filic.robots.interface import JointState, MitCommand

FaultKind = Literal["nan", "frozen", "spike", "lost", "stale_flag"]
FAULT_KINDS = ("nan", "frozen", "spike", "lost", "stale_flag")


@dataclass(frozen=True)
class Injection:
    """One scheduled fault: ``kind`` from read ``start`` for ``count`` reads, on ``joint`` (0-based)."""

    kind: FaultKind
    start: int
    count: int = 1
    joint: int = 0
    magnitude: float = 0.0

    def covers(self, index: int) -> bool:
        return self.start <= index < self.start + self.count


class FaultyRobot:
    """Wraps a simulated robot (``Plant``): same interface, with scheduled reading faults."""

    def __init__(self, robot: Any) -> None:
        self.inner = robot
        self.injections: list[Injection] = []
        self.reads = 0  # read() calls so far
        self.sent: list[MitCommand] = []
        self.stale = np.zeros(robot.n_joints, dtype=bool)
        self._last: JointState | None = None
        self._frozen: JointState | None = None

    def inject(self, kind: FaultKind, start: int, count: int = 1, joint: int = 0, magnitude: float = 0.0) -> None:
        """Schedule a fault (read indices are absolute: ``reads`` counts from construction)."""
        if kind not in FAULT_KINDS:
            raise FilicError(f"unknown fault kind {kind!r} (known: {', '.join(FAULT_KINDS)})")
        self.injections.append(Injection(kind, start, count, joint, magnitude))

    # -- RobotInterface --------------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return int(self.inner.n_joints)

    def enable(self) -> None:
        self.inner.enable()

    def disable(self) -> None:
        self.inner.disable()

    def send(self, command: MitCommand) -> None:
        self.sent.append(command)
        self.inner.send(command)

    def read(self) -> JointState:
        index = self.reads
        self.reads += 1
        self.stale[:] = False
        active = [f for f in self.injections if f.covers(index)]
        state = self.inner.read()
        kinds = {f.kind for f in active}
        if "frozen" not in kinds:
            self._frozen = None
        for fault in active:
            if fault.kind == "lost":
                raise StaleReading((fault.joint,))
            if fault.kind == "stale_flag" and self._last is not None:
                self.stale[fault.joint] = True
                state = JointState(self._last.q.copy(), self._last.v.copy(), self._last.tau.copy(), self._last.t)
            if fault.kind == "frozen":
                if self._frozen is None:
                    self._frozen = self._last if self._last is not None else state
                frozen = self._frozen
                state = JointState(frozen.q.copy(), frozen.v.copy(), frozen.tau.copy(), frozen.t)
            if fault.kind == "nan":
                q, v = state.q.copy(), state.v.copy()
                q[fault.joint] = np.nan
                v[fault.joint] = np.nan
                state = JointState(q, v, state.tau.copy(), state.t)
            if fault.kind == "spike":
                tau = state.tau.copy()
                tau[fault.joint] += fault.magnitude
                state = JointState(state.q.copy(), state.v.copy(), tau, state.t)
        if not kinds & {"nan", "spike"}:
            self._last = state
        return state

    # -- simulation pass-through -----------------------------------------------------------------------
    @property
    def timestep(self) -> float:
        return float(self.inner.timestep)

    def step(self, n: int = 1) -> None:
        self.inner.step(n)

    def true_wrench(self) -> np.ndarray:
        return np.asarray(self.inner.true_wrench())

    def track_true_wrench(self, on: bool = True) -> None:
        self.inner.track_true_wrench(on)

    def true_wrench_window(self) -> tuple[np.ndarray, float] | None:
        return self.inner.true_wrench_window()  # type: ignore[no-any-return]

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = self.inner.tcp_pose()
        return np.asarray(pos), np.asarray(rot)

    @property
    def q_true(self) -> np.ndarray:
        return np.asarray(self.inner.q_true)
