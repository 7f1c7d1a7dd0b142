"""The inner loop's joint-space impedance law (paper eq. 7) in the MIT-mode motor's own terms.

    tau_cmd = B (v_hat - v) + K (q_hat - q) + tau_hat

K (Nm/rad) and B (Nm s/rad) are fixed per joint; v_hat is 0 by default (the paper's choice); tau_hat is the
feed-forward (gravity + Coriolis). The motor computes the law itself at 2 kHz from one MIT command
(q_des = q_hat, v_des = v_hat, kp = K, kd = B, tau_ff = tau_hat), so the host only builds the command.

``cartesian_stiffness`` gives the TCP stiffness the joint springs produce, K_x = (J K^-1 J^T)^-1 (6 x 6,
world frame at the TCP, N/m, N/rad and mixed terms): what a contact at the TCP feels. Diagonal joint springs
couple the TCP's axes: over the peg-in-hole block the AIRBOT Play's tip moves 0.54 mm along +x for each newton
it is pushed up, so a 4.4 N press leaves it 1.7 mm off its target sideways, against a hole clearance of 0.5 mm.
``decoupled_stiffness`` is a joint stiffness matrix whose force-to-translation compliance is diagonal
(``LoopConfig(compliance_decoupling=True)``: its diagonal is the motors' kp, the cross terms go into tau_ff).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from filic.errors import FilicError
from filic.robots.config import RobotConfig
from filic.robots.interface import MitCommand


@dataclass(frozen=True)
class ImpedanceGains:
    """Per-joint stiffness K (Nm/rad) and damping B (Nm s/rad), config joint order."""

    kp: np.ndarray
    kd: np.ndarray

    @staticmethod
    def from_robot(robot: RobotConfig, kp: np.ndarray | Sequence[float] | None = None,
                   kd: np.ndarray | Sequence[float] | None = None) -> ImpedanceGains:
        """The robot config's gains, with optional per-joint overrides; checked against the motors' range."""
        n = robot.n_joints
        kp_arr = np.array(robot.control.kp_nm_per_rad if kp is None else kp, dtype=float).reshape(-1)
        kd_arr = np.array(robot.control.kd_nm_s_per_rad if kd is None else kd, dtype=float).reshape(-1)
        for name, arr in (("kp", kp_arr), ("kd", kd_arr)):
            if arr.shape != (n,):
                raise FilicError(f"impedance {name} has {arr.size} entries, the robot has {n} joints")
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise FilicError(f"impedance {name} must be finite and non-negative, got {arr.tolist()}")
        if robot.motors is not None:
            for name, arr, top in (("kp", kp_arr, robot.motors.kp_max), ("kd", kd_arr, robot.motors.kd_max)):
                bad = np.flatnonzero(arr > top)
                if bad.size:
                    i = int(bad[0])
                    raise FilicError(
                        f"impedance {name} = {arr[i]:g} on joint {i + 1} ({robot.joints[i]}) is above the motor's "
                        f"range 0..{top:g}"
                    )
        kp_arr.setflags(write=False)  # shared by every command: read-only
        kd_arr.setflags(write=False)
        return ImpedanceGains(kp=kp_arr, kd=kd_arr)


class ImpedanceLaw:
    """Builds the MIT command of eq. 7 and evaluates the law (for checks and analysis)."""

    def __init__(self, gains: ImpedanceGains) -> None:
        self.gains = gains
        self._zero = np.zeros(len(gains.kp))

    def command(self, q_hat: np.ndarray, tau_hat: np.ndarray, v_hat: np.ndarray | None = None,
                t: float = 0.0, kp: np.ndarray | None = None) -> MitCommand:
        """MIT command: q_des = q_hat (rad), v_des = v_hat (rad/s, default 0), kp = K (or ``kp``, Nm/rad), kd = B,
        tau_ff = tau_hat."""
        return MitCommand(
            q_des=np.array(q_hat, dtype=float),
            v_des=self._zero.copy() if v_hat is None else np.array(v_hat, dtype=float),
            kp=self.gains.kp if kp is None else kp,  # the gains' array: read-only, shared
            kd=self.gains.kd,
            tau_ff=np.array(tau_hat, dtype=float),
            t=t,
        )

    def torque(self, q_hat: np.ndarray, q: np.ndarray, v: np.ndarray, tau_hat: np.ndarray,
               v_hat: np.ndarray | None = None) -> np.ndarray:
        """tau_cmd = B (v_hat - v) + K (q_hat - q) + tau_hat (Nm), before any motor clamp."""
        v_hat_arr = self._zero if v_hat is None else v_hat
        return self.gains.kd * (v_hat_arr - v) + self.gains.kp * (q_hat - q) + tau_hat


def cartesian_stiffness(jacobian: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """K_x = (J K^-1 J^T)^-1 (6 x 6) from the TCP Jacobian (6, n; linear rows first, world) and the joint
    stiffness K: per joint (n,), or a joint stiffness matrix (n, n) such as ``decoupled_stiffness``'s.

    Needs every K > 0 (a positive definite matrix) and a full-rank J (6 <= n, away from singularities).
    """
    kp = np.asarray(kp, dtype=float)
    if kp.ndim == 2:
        compliance = jacobian @ np.linalg.solve(kp, jacobian.T)
        return np.linalg.inv(compliance)
    if np.any(kp <= 0):
        raise FilicError("Cartesian stiffness needs a positive stiffness on every joint")
    compliance = (jacobian / kp) @ jacobian.T
    return np.linalg.inv(compliance)


def decoupled_stiffness(jacobian: np.ndarray, kp: np.ndarray) -> np.ndarray:
    """Joint stiffness matrix K_q (n x n, Nm/rad, symmetric positive definite) whose TCP force-to-translation
    compliance J_v K_q^-1 J_v^T is D = diag(C), the diagonal of the joint springs' C = J_v K^-1 J_v^T (3 x 3, m/N).

    A pure force along world x, y or z at the TCP then moves the tip along that axis only, as far as the diagonal
    springs K (n,) would. K_q = K + J_v^T (D^-1 - C^-1) J_v: the joint springs plus, through J_v, the decoupled
    minus the springs' translational stiffness at the TCP. Equivalently K_q^-1 = K^-1 + K^-1 J_v^T C^-1 (D - C)
    C^-1 J_v K^-1, which changes the joint compliance only within the three directions that move the tip and
    stays positive definite because D is. ``jacobian``: the TCP Jacobian (6, n; linear rows first, world).
    Needs every K > 0 and J_v of rank 3 (FilicError near a singularity of the tip's translation).
    """
    kp = np.asarray(kp, dtype=float)
    if np.any(kp <= 0):
        raise FilicError("decoupled stiffness needs a positive stiffness on every joint")
    linear = np.asarray(jacobian, dtype=float)[:3]
    compliance = (linear / kp) @ linear.T
    diagonal = np.diag(compliance)
    # det C / prod(diag C) is 1 for uncoupled axes and 0 where the translation rows lose rank (Hadamard)
    if not np.linalg.det(compliance) > 1e-9 * np.prod(diagonal):
        raise FilicError("decoupled stiffness: the TCP Jacobian is near a singularity (its translation rows lose rank)")
    change = np.diag(1.0 / diagonal) - np.linalg.inv(compliance)
    stiffness = linear.T @ change @ linear
    stiffness[np.diag_indices(len(kp))] += kp
    return stiffness
