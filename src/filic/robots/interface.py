"""One robot interface for the simulated plant and for hardware (MIT-mode motors on a CAN bus).

Units: rad, rad/s, Nm, seconds. Arrays have one entry per joint, in the robot config's joint order.
Measured torque ``tau`` is what a motor-current reading gives (current / current_per_nm): the torque the
motor believes it produces. It is NOT the true joint torque (friction, torque-constant errors).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from filic.errors import FilicError


@dataclass
class JointState:
    """Joint readings at time ``t`` (s): position q (rad), velocity v (rad/s), measured torque tau (Nm)."""

    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    t: float = 0.0

    def validate(self, n_joints: int) -> JointState:
        """Raise FilicError on wrong joint counts or non-finite readings; return self."""
        for name in ("q", "v", "tau"):
            arr = getattr(self, name)
            if np.shape(arr) != (n_joints,):
                raise FilicError(f"joint state {name} has shape {np.shape(arr)}, expected ({n_joints},)")
            if not np.all(np.isfinite(arr)):
                bad = [i + 1 for i in np.flatnonzero(~np.isfinite(arr))]
                raise FilicError(f"joint state {name} is not finite on joint(s) {bad}")
        return self


@dataclass
class MitCommand:
    """An MIT-mode motor command per joint: tau = kp (q_des - q) + kd (v_des - v) + tau_ff.

    q_des (rad), v_des (rad/s), kp (Nm/rad), kd (Nm s/rad), tau_ff (Nm).
    """

    q_des: np.ndarray
    v_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau_ff: np.ndarray
    t: float = field(default=0.0)

    def law(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The torque (Nm) the motor law gives at state (q, v), before the motor's torque clamp."""
        return self.kp * (self.q_des - q) + self.kd * (self.v_des - v) + self.tau_ff

    def torque_step(self, previous: MitCommand | None, q: np.ndarray, v: np.ndarray,
                    limit_nm: np.ndarray) -> np.ndarray:
        """How much (Nm, per joint) the motors' torque jumps when this command replaces ``previous`` at state
        (q, v): both laws clamped at ``limit_nm``. The set-point is held between commands, so a moving target
        makes the torque a sawtooth: it steps at every command (kp times the target's advance) and falls back as
        the joint follows. Zeros without a previous command."""
        if previous is None:
            return np.zeros(len(self.q_des))
        return np.clip(self.law(q, v), -limit_nm, limit_nm) - np.clip(previous.law(q, v), -limit_nm, limit_nm)

    def validate(self, n_joints: int) -> MitCommand:
        """Raise FilicError on wrong joint counts or non-finite values; return self."""
        fields = (self.q_des, self.v_des, self.kp, self.kd, self.tau_ff)
        if all(np.shape(a) == (n_joints,) for a in fields):  # fast path of the 250 Hz host tick
            stacked = np.concatenate(fields)
            if np.isfinite(stacked).all() and (stacked[2 * n_joints : 4 * n_joints] >= 0).all():
                return self
        for name in ("q_des", "v_des", "kp", "kd", "tau_ff"):
            arr = getattr(self, name)
            if np.shape(arr) != (n_joints,):
                raise FilicError(f"MIT command {name} has shape {np.shape(arr)}, expected ({n_joints},)")
            if not np.all(np.isfinite(arr)):
                raise FilicError(f"MIT command {name} is not finite")
        if np.any(self.kp < 0) or np.any(self.kd < 0):
            raise FilicError("MIT command gains must be non-negative")
        return self

    @staticmethod
    def hold(q: np.ndarray, kp: np.ndarray, kd: np.ndarray, tau_ff: np.ndarray | None = None) -> MitCommand:
        """Hold position q with the given gains and feed-forward (zero if None)."""
        n = len(q)
        return MitCommand(
            q_des=np.array(q, dtype=float),
            v_des=np.zeros(n),
            kp=np.array(kp, dtype=float),
            kd=np.array(kd, dtype=float),
            tau_ff=np.zeros(n) if tau_ff is None else np.array(tau_ff, dtype=float),
        )


@runtime_checkable
class RobotInterface(Protocol):
    """What the host loop (250 Hz) needs from a robot, simulated or real."""

    @property
    def n_joints(self) -> int: ...

    def enable(self) -> None:
        """Enter motor (MIT) mode."""

    def disable(self) -> None:
        """Exit motor mode (motors go limp or brake, as the hardware does)."""

    def read(self) -> JointState:
        """The newest joint readings."""
        ...

    def send(self, command: MitCommand) -> None:
        """Send one MIT command to every motor; it stays in force until the next one."""
