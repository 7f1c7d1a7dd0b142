"""Coulomb-friction feed-forward of the inner loop (beyond the paper): tau_fc = c F_c tanh((q_hat - q) / w).

Under joint Coulomb friction F_c (Nm) a joint spring K (Nm/rad) moves the joint only once its error
q_hat - q exceeds F_c / K: a deadband of 2.4 mrad at the AIRBOT Play's shoulder (0.47 Nm over 200 Nm/rad),
about 1 mm at the peg tip. A set-point that leads the arm by less does nothing, and a policy whose command
leads by less than that stalls. This term adds the identified Coulomb level (``filic.estimation.friction``,
never the plant's own value) in the direction the spring pulls, so that the deadband shrinks to about the
width ``w`` = ``band`` F_c / K per joint. ``fraction`` c < 1 under-compensates, as is usual, so that a joint
at rest is not pushed into a limit cycle by a model error. Joints with no identified friction get nothing.

Sign: tau_fc (Nm, config joint order) acts like the spring, towards q_hat; it is part of the MIT command's
tau_ff, so the motors' torque readings include it as they include the spring's torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from filic.errors import FilicError
from filic.estimation.friction import FrictionModel


@dataclass(frozen=True)
class FrictionCompensation:
    """Per-joint level ``level_nm`` (Nm, c F_c) and tanh width ``width_rad`` (rad) of the feed-forward."""

    level_nm: np.ndarray
    width_rad: np.ndarray

    @staticmethod
    def from_friction(friction: FrictionModel, kp_nm_per_rad: np.ndarray, fraction: float,
                      band: float = 0.5) -> FrictionCompensation:
        """The term for an identified friction model and the loop's joint stiffness K."""
        if not (np.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise FilicError(f"friction compensation must be a fraction in 0..1 of the Coulomb level, got {fraction}")
        if not (np.isfinite(band) and band > 0.0):
            raise FilicError(f"friction compensation band must be positive, got {band}")
        coulomb = np.asarray(friction.coulomb_nm, dtype=float)
        kp = np.asarray(kp_nm_per_rad, dtype=float)
        if coulomb.shape != kp.shape:
            raise FilicError(f"the friction model has {coulomb.size} joints, the gains {kp.size}")
        level = fraction * coulomb
        # a joint without stiffness or friction gets no term (width 1 rad keeps the division finite)
        width = np.where((kp > 0) & (coulomb > 0), band * coulomb / np.where(kp > 0, kp, 1.0), 1.0)
        level = np.where(kp > 0, level, 0.0)
        level.setflags(write=False)
        width.setflags(write=False)
        return FrictionCompensation(level, width)

    def torque(self, q_hat: np.ndarray, q: np.ndarray) -> np.ndarray:
        """tau_fc (Nm) at set-point q_hat and measured q (rad)."""
        return self.level_nm * np.tanh((q_hat - q) / self.width_rad)
