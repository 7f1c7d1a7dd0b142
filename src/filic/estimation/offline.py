"""Offline (vectorised) wrench estimation: relabel a recorded trajectory in one pass.

Same maths and sign as ``filic.estimation.estimators`` (robot-on-environment wrench at the TCP, world frame),
computed for N samples at once with ``SerialChainDynamics`` (batched kinematics + Newton-Euler) and a batched
SVD. ``inverse_dynamics`` is per sample; ``momentum_observer`` is a first-order recursion in time, run as an
IIR filter (scipy.signal.lfilter) along the time axis.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from filic.errors import FilicError
from filic.estimation.batch_dynamics import SerialChainDynamics
from filic.estimation.pinv import solve_transpose_batch
from filic.estimation.twin import DigitalTwin
from filic.robots.config import RobotConfig


class OfflineEstimator:
    """Batched estimator for one robot: ``relabel(q, v, tau, t)`` -> wrenches (N, 6)."""

    def __init__(
        self, robot: RobotConfig, torque_scale: np.ndarray | None = None, bias: np.ndarray | None = None
    ) -> None:
        twin = DigitalTwin(robot)
        self.n = robot.n_joints
        self.dynamics = SerialChainDynamics(twin.model, robot.joints, robot.tcp_site)
        self.torque_scale = np.ones(self.n) if torque_scale is None else np.asarray(torque_scale, float)
        self.bias = np.zeros(self.n) if bias is None else np.asarray(bias, float)

    def _check(self, **arrays: np.ndarray) -> int:
        length = None
        for name, arr in arrays.items():
            if arr.ndim != 2 or arr.shape[1] != self.n:
                raise FilicError(f"{name} has shape {arr.shape}, expected (N, {self.n})")
            if not np.all(np.isfinite(arr)):
                rows = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
                raise FilicError(f"{name} is not finite at {len(rows)} sample(s), first at index {rows[0]}")
            if length is not None and arr.shape[0] != length:
                raise FilicError("q, v and tau must have the same number of samples")
            length = arr.shape[0]
        return int(length or 0)

    def relabel(
        self,
        q: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray,
        t: np.ndarray | None = None,
        method: str = "inverse_dynamics",
        gain: float = 60.0,
        torque_step: np.ndarray | None = None,
    ) -> np.ndarray:
        """Wrenches (N, 6) for readings q (rad), v (rad/s), tau (Nm), times t (s, needed by the observer).

        ``torque_step`` (N, n, Nm; the observer only): the motors' torque step at the command sent after each
        reading (``MitCommand.torque_step``, ``WrenchEstimator.command_step``); zeros if not given."""
        q, v, tau = (np.asarray(x, dtype=float) for x in (q, v, tau))
        steps = np.zeros_like(q) if torque_step is None else np.asarray(torque_step, dtype=float)
        self._check(q=q, v=v, tau=tau, torque_step=steps)
        bias, jac = self.dynamics.bias_and_jacobian(q, v)
        tau = tau * self.torque_scale
        if method == "inverse_dynamics":
            residual = tau - bias
        elif method == "momentum_observer":
            if t is None or len(t) != len(q):
                raise FilicError("the momentum observer needs one timestamp per sample")
            residual = self._momentum_residual(q, v, tau, bias, np.asarray(t, dtype=float), gain,
                                               steps * self.torque_scale)
        else:
            raise FilicError(f"unknown offline method {method!r} (inverse_dynamics, momentum_observer)")
        return solve_transpose_batch(jac, residual - self.bias)

    def _momentum_residual(self, q, v, tau, bias, t, gain, steps) -> np.ndarray:
        """The observer of ``estimators.MomentumObserver`` (trapezoidal), as an IIR filter along time."""
        mass = self.dynamics.mass_matrix(q)
        p = np.einsum("nij,nj->ni", mass, v)
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise FilicError("timestamps must increase strictly")
        drive = tau - bias
        v_mid = 0.5 * (v[1:] + v[:-1])
        u = (
            0.5 * (drive[1:] + drive[:-1] + steps[:-1])
            + np.einsum("nij,nj->ni", np.diff(mass, axis=0), v_mid) / dt[:, None]
        )
        x = np.diff(p, axis=0) / dt[:, None] - u
        alpha = np.exp(-gain * dt)
        r0 = -drive[0]
        if np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
            a = float(alpha[0])
            r_rest, _ = lfilter([1.0 - a], [1.0, -a], x, axis=0, zi=(a * r0)[None, :])
        else:  # irregular sampling: the same recursion, one step at a time
            r_rest = np.empty_like(x)
            r = r0
            for k in range(len(x)):
                r = alpha[k] * r + (1.0 - alpha[k]) * x[k]
                r_rest[k] = r
        return -np.vstack([r0[None, :], r_rest])
