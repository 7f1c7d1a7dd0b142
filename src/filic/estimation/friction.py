"""Joint friction model (Coulomb + viscous), identified by least squares from free-motion data.

The motors must supply ``tau_f(v) = f_c tanh(v / v_eps) + b v`` (Nm) on top of what the rigid-body model
needs; the estimators add it to the model torque so that it does not read as an external wrench.
At rest (|v| << v_eps) the model predicts no friction: static friction is indeterminate, anywhere in
+-F_c (``static_band``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from filic.errors import FilicError


@dataclass
class FrictionModel:
    """Per-joint Coulomb level ``coulomb_nm`` (Nm) and viscous coefficient ``viscous_nm_s_per_rad``."""

    coulomb_nm: np.ndarray
    viscous_nm_s_per_rad: np.ndarray
    v_eps_rad_s: float = 0.02

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction torque (Nm) the motors spend at joint velocity v (rad/s)."""
        return self.coulomb_nm * np.tanh(v / self.v_eps_rad_s) + self.viscous_nm_s_per_rad * v

    def static_band(self, v: np.ndarray) -> np.ndarray:
        """Per joint, how much torque (Nm, >= 0) friction may be holding at velocity v (rad/s) beyond what
        ``torque`` predicts: the full Coulomb level at rest, fading to 0 once the joint slides (|v| >> v_eps)."""
        return self.coulomb_nm * (1.0 - np.abs(np.tanh(v / self.v_eps_rad_s)))

    @staticmethod
    def identify(
        v: np.ndarray, residual: np.ndarray, v_eps_rad_s: float = 0.02, v_min: float = 0.05
    ) -> FrictionModel:
        """Least squares per joint from free-motion samples: v (N, n) rad/s, residual tau_obs - tau_model (N, n).

        Samples slower than ``v_min`` are ignored (stiction is not modelled). Coefficients are clipped at zero.
        """
        v = np.asarray(v, dtype=float)
        residual = np.asarray(residual, dtype=float)
        if v.shape != residual.shape or v.ndim != 2:
            raise FilicError(
                f"friction identification needs matching (N, n) arrays, got {v.shape} and {residual.shape}"
            )
        n = v.shape[1]
        coulomb, viscous = np.zeros(n), np.zeros(n)
        for j in range(n):
            moving = np.abs(v[:, j]) > v_min
            if moving.sum() < 10:
                continue
            A = np.stack([np.tanh(v[moving, j] / v_eps_rad_s), v[moving, j]], axis=1)
            (fc, b), *_ = np.linalg.lstsq(A, residual[moving, j], rcond=None)
            coulomb[j], viscous[j] = max(fc, 0.0), max(b, 0.0)
        return FrictionModel(coulomb, viscous, v_eps_rad_s)
