"""Sensorless wrench estimators: joint-torque residual from the twin, mapped to the TCP (paper eq. 6).

    F_ext = pinv(J(q)^T) (tau_obs - tau_model)

``tau_obs`` is the measured joint torque (motor current / current_per_nm), ``tau_model`` what the twin says
the arm needs for its own motion. The residual ``tau_obs - tau_model`` is the torque the motors spend on the
environment, so F_ext is the wrench the robot EXERTS ON its environment at the TCP (world frame, force N
first, then torque Nm about the TCP point): a mass m hanging from the tool reads f_z = +m g, pressing down on
a table reads f_z < 0. This is the paper's sign; ``wrench_tcp`` gives it in the TCP frame.

Methods (``make_estimator(name, twin)``):
- ``inverse_dynamics``: quasi-static, qacc = 0 as in the authors' code: tau_model = g(q) + C(q, v) v.
- ``inverse_dynamics_accel``: adds M(q) a with a from low-pass-filtered velocity differences.
- ``momentum_observer``: generalised momentum observer (De Luca); needs no acceleration; first-order
  response to the external torque with gain ``gain`` (1/s). It integrates the torque over each host period, so
  the loop tells it of each command's torque step (``command_step``): the motors hold their set-point between
  commands, and the torque of a moving arm is a sawtooth.

All take an optional ``FrictionModel`` (joint Coulomb + viscous, added to tau_model) and a tare: a joint-space
bias measured while nothing touches the robot and subtracted from every later residual.

``track_load(body)`` (beyond the paper) makes the tare a load tare: the mean residual at rest r is split into
the gravity torque of a point mass at ``body``'s centre of mass, m a(q) with a(q) = -J_com(q)^T g (least squares,
m in kg, negative where the twin's tool is the heavier), and a joint bias r - m a(q0). Both are subtracted
afterwards, the load's torque at the present pose: a gripper holding an object the twin does not know reads no
force wherever the arm moves, where a fixed joint bias is right only at the tare's pose. At the tare's pose the two
agree. The readings must be at rest: an arm still sagging under a load its feed-forward does not know reads short
of it (``filic.control.runtime.LOAD_SETTLE_S``, the loop's default hold before a load tare). Measured in
docs/experiments.md (thirty-sixth session).

``stiction = True`` (beyond the paper; needs the friction model) treats the part of each joint's residual that
friction could be holding as unknown: at rest a joint spring's torque of up to F_c can be held by friction
rather than by a contact, so the residual is shrunk towards 0 by ``FrictionModel.static_band(v)`` (F_c at
rest, 0 once sliding). A free arm at rest then reads no force; the price is that a contact at rest loses up
to F_c per joint of its torque (measured in ``filic estimator dynamic`` and ``static-load``).

``period_mean = True`` (beyond the paper; the single-reading estimators) replaces each torque reading by the
torque's mean over the host period that ends with it: half the sum of the reading and of the previous reading plus
the previous command's torque step (``command_step``), the trapezoid that the momentum observer integrates. A
moving arm's torque is a sawtooth (the motors hold each set-point for a period), and a reading taken just before
the next command is its bottom, about kp T v / 2 below the mean that moves the arm; in contact the torque does not
fall back, and the mean is the reading. It costs half a host period (2 ms) of delay. Measured in
docs/experiments.md (forty-fifth session).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from filic.errors import FilicError
from filic.estimation.friction import FrictionModel
from filic.estimation.pinv import solve_transpose
from filic.estimation.twin import DigitalTwin
from filic.robots.interface import JointState

METHODS = ("inverse_dynamics", "inverse_dynamics_accel", "momentum_observer")
MAX_TARE_LOAD_KG = 5.0  # a load tare reading more than this (kg) refuses: something touches the tool


class WrenchEstimator:
    """Base: twin sync, residual -> wrench. Subclasses define ``_model_residual``."""

    method = "base"
    integrates_torque = False  # True: the estimator integrates the torque over each period itself

    def __init__(self, twin: DigitalTwin, friction: FrictionModel | None = None, rate_hz: float = 250.0):
        self.twin = twin
        self.n = twin.n
        self.friction = friction
        self.rate_hz = rate_hz
        self.bias = np.zeros(self.n)  # joint-space tare (Nm), subtracted from the residual
        self.torque_scale = np.ones(
            self.n
        )  # calibrated torque-constant correction, tau = scale * tau_measured
        m = twin.model
        self._m, self._d = m, twin.data
        self._jac = np.zeros((6, m.nv))
        self._tau_model = np.zeros(m.nv)
        self._site = twin.tcp_site
        self._direct = twin._identity_order
        self.wrench = np.zeros(6)
        self.residual = np.zeros(self.n)
        self.stiction = False  # shrink residuals by the friction's static band (see the module docstring)
        self.period_mean = False  # read the torque's mean over the host period (see the module docstring)
        self._tooth_top: np.ndarray | None = None  # the previous reading plus its command's step (Nm, scaled)
        self._taring = False
        self.load_kg = 0.0  # the load tare's point mass at the load body's centre of mass (kg; 0 without)
        self._load_body = -1  # twin body id of the load (track_load), -1: a joint-space tare only
        self._load_jac = np.zeros((3, m.nv))
        self._load_torque = np.zeros(m.nv)
        # the identified load's gravity torque at the last estimate's pose (Nm, joint order; zeros without a load):
        # what the inner loop adds to its feed-forward to hold the load (LoopConfig.load_feedforward)
        self.load_torque_nm = np.zeros(self.n)
        self._up = -m.opt.gravity.copy()  # m/s^2, world: what holds a mass up against gravity

    def reset(self) -> None:
        """Forget filter state (not the tare)."""
        self._tooth_top = None

    def command_step(self, delta_tau_nm: np.ndarray) -> None:
        """The motors' torque stepped by ``delta_tau_nm`` (Nm, as the motors measure it) right after the last
        reading: a new MIT command took effect (``MitCommand.torque_step``). The set-point is held between commands,
        so the torque of a moving arm is a sawtooth: it steps at each command and falls back as the joint follows.
        The momentum observer integrates the torque over each host period, so it starts the period from the stepped
        value rather than from the reading before the step. Estimators of one reading use it with ``period_mean``
        and ignore it without (half a step added to the next reading made free motion better and contact worse:
        docs/experiments.md, forty-fourth session)."""
        if self._tooth_top is not None:
            self._tooth_top = self._tooth_top + np.asarray(delta_tau_nm, dtype=float) * self.torque_scale

    def _period_torque(self, tau: np.ndarray) -> np.ndarray:
        """The torque (Nm, scaled) that the residual uses: the reading, or with ``period_mean`` its period's mean."""
        if not self.period_mean or self.integrates_torque:
            return tau
        top = self._tooth_top
        self._tooth_top = np.array(tau, dtype=float) if np.isfinite(tau).all() else None  # a bad reading: restart
        return tau if top is None else 0.5 * (tau + top)

    # -- hot path ------------------------------------------------------------------------------------
    def _sync(self, q: np.ndarray, v: np.ndarray) -> None:
        self.twin.sync(q, v)
        mujoco.mj_jacSite(self._m, self._d, self._jac[:3], self._jac[3:], self._site)

    def _model_residual(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
        raise NotImplementedError

    def update_arrays(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float = 0.0) -> np.ndarray:
        """One estimate from raw readings (rad, rad/s, Nm at time t s): the wrench (6,), world frame.

        A non-finite reading raises FilicError; it never becomes a wrench.
        """
        self._sync(q, v)
        residual = self._model_residual(q, v, self._period_torque(tau * self.torque_scale), t)
        if self.friction is not None:
            residual = residual - self.friction.torque(v)
        if self.load_kg != 0.0:
            self.load_torque_nm = self._load_torque_per_kg() * self.load_kg
            residual = residual - self.load_torque_nm
        residual = residual - self.bias
        if self.stiction and self.friction is not None and not self._taring:
            band = self.friction.static_band(v)
            residual = np.sign(residual) * np.maximum(np.abs(residual) - band, 0.0)
        jac = self._jac if self._direct else self._jac[:, self.twin.vadr]
        try:
            wrench = solve_transpose(jac, residual)
        except FilicError:  # the SVD did not converge: non-finite readings
            self._raise_non_finite(q, v, tau)
            raise
        if not math.isfinite(wrench.sum()):
            self._raise_non_finite(q, v, tau)
        self.residual = residual
        self.wrench = wrench
        return wrench

    def update(self, state: JointState) -> np.ndarray:
        """One estimate from a JointState (validated): the wrench (6,), world frame, at the TCP."""
        state.validate(self.n)
        return self.update_arrays(state.q, state.v, state.tau, state.t)

    def _raise_non_finite(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        for name, arr in (("position", q), ("velocity", v), ("torque", tau)):
            if np.shape(arr) != (self.n,):
                raise FilicError(f"joint {name} reading has shape {np.shape(arr)}, expected ({self.n},)")
            if not np.all(np.isfinite(arr)):
                raise FilicError(
                    f"non-finite joint {name} reading on joint(s) {list(np.flatnonzero(~np.isfinite(arr)) + 1)}"
                )
        raise FilicError("wrench estimate is not finite (singular Jacobian?)")

    # -- frames and tare -----------------------------------------------------------------------------
    def wrench_tcp(self) -> np.ndarray:
        """The last estimate in the TCP frame (force N, torque Nm about the TCP)."""
        rot = self._d.site_xmat[self._site].reshape(3, 3)
        return np.concatenate([rot.T @ self.wrench[:3], rot.T @ self.wrench[3:]])

    def track_load(self, body: str) -> None:
        """Make every later tare a load tare at the centre of mass of the twin's body ``body`` (module docstring)."""
        found = mujoco.mj_name2id(self._m, mujoco.mjtObj.mjOBJ_BODY, body)
        if found < 0:
            raise FilicError(f"a load tare needs the body {body!r} in the twin's model; it has none")
        self._load_body = found

    def _load_torque_per_kg(self) -> np.ndarray:
        """a(q) = -J_com(q)^T g (Nm/kg): the joint torque that holds 1 kg at the load body's centre of mass (a
        buffer, overwritten by the next call)."""
        mujoco.mj_jacBodyCom(self._m, self._d, self._load_jac, None, self._load_body)
        a = np.dot(self._up, self._load_jac, out=self._load_torque)
        return a if self._direct else a[self.twin.vadr]

    def tare(self, states: list[JointState]) -> np.ndarray:
        """Zero the estimator on readings taken with nothing touching the tool; returns the joint bias (Nm).

        With ``track_load`` it also identifies ``load_kg`` (module docstring); FilicError if that exceeds
        ``MAX_TARE_LOAD_KG`` either way (something touches the tool, or the wrong body).
        """
        if not states:
            raise FilicError("tare needs at least one reading")
        self.bias = np.zeros(self.n)
        self.load_kg = 0.0
        self.load_torque_nm = np.zeros(self.n)
        self.reset()
        residuals, per_kg = [], []
        self._taring = True  # the bias is the whole residual at rest, before any stiction band
        try:
            for s in states:
                self.update(s)
                residuals.append(self.residual.copy())
                if self._load_body >= 0:
                    per_kg.append(self._load_torque_per_kg().copy())  # a view of a buffer: copied
        finally:
            self._taring = False
        bias = np.mean(residuals, axis=0)
        if per_kg:
            a = np.mean(per_kg, axis=0)
            load = float(a @ bias / (a @ a)) if a @ a > 0 else 0.0
            if not abs(load) <= MAX_TARE_LOAD_KG:
                raise FilicError(f"the load tare reads {load:.2f} kg on the tool (limit {MAX_TARE_LOAD_KG:g} kg): is "
                                 "something touching it?")
            self.load_kg = load
            bias = bias - load * a
        self.bias = bias
        self.reset()
        return self.bias


class InverseDynamicsEstimator(WrenchEstimator):
    """Paper eq. 6, quasi-static: tau_model = g(q) + C(q, v) v (qacc = 0, as the authors' code)."""

    method = "inverse_dynamics"

    def _model_residual(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
        mujoco.mj_rne(self._m, self._d, 0, self._tau_model)
        model = self._tau_model if self._direct else self._tau_model[self.twin.vadr]
        return tau - model


class AccelInverseDynamicsEstimator(WrenchEstimator):
    """Eq. 6 with inertia: tau_model = M(q) a + g + C v, a = low-passed finite difference of v."""

    method = "inverse_dynamics_accel"

    def __init__(
        self,
        twin: DigitalTwin,
        friction: FrictionModel | None = None,
        rate_hz: float = 250.0,
        cutoff_hz: float = 15.0,
    ):
        super().__init__(twin, friction, rate_hz)
        self.cutoff_hz = cutoff_hz
        self._acc = np.zeros(self.n)
        self._prev_v: np.ndarray | None = None
        self._prev_t = 0.0
        self._ma = np.zeros(twin.model.nv)

    def reset(self) -> None:
        super().reset()
        self._acc = np.zeros(self.n)
        self._prev_v = None

    def _model_residual(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
        dt = t - self._prev_t if self._prev_v is not None and t > self._prev_t else 1.0 / self.rate_hz
        if self._prev_v is not None:
            raw = (v - self._prev_v) / dt
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt)
            self._acc = self._acc + alpha * (raw - self._acc)
        self._prev_v = np.array(v, dtype=float)
        self._prev_t = t
        m, d = self._m, self._d
        mujoco.mj_rne(m, d, 0, self._tau_model)
        mujoco.mj_crb(m, d)
        acc = np.zeros(m.nv)
        acc[self.twin.vadr] = self._acc
        mujoco.mj_mulM(m, d, self._ma, acc)
        model = (self._tau_model + self._ma)[self.twin.vadr]
        return tau - model


class MomentumObserver(WrenchEstimator):
    """Generalised momentum observer (De Luca et al.), discrete, exact first-order response.

    p = M(q) v;  r_k = a r_{k-1} + (1 - a) [ (p_k - p_{k-1}) / dt - <tau + C^T v - g> ],  a = exp(-K dt),
    <.> the trapezoidal mean over the host period, with C^T v - g = dM/dt v - (C v + g).
    r tracks tau_ext (environment on robot); the residual in the paper's sign is -r. No joint acceleration needed.
    """

    method = "momentum_observer"
    integrates_torque = True

    def __init__(
        self,
        twin: DigitalTwin,
        friction: FrictionModel | None = None,
        rate_hz: float = 250.0,
        gain: float = 60.0,
    ):
        super().__init__(twin, friction, rate_hz)
        self.gain = gain
        self._r = np.zeros(self.n)
        self._prev_p: np.ndarray | None = None
        self._prev_M: np.ndarray | None = None
        self._prev_t = 0.0
        self._M = np.zeros((twin.model.nv, twin.model.nv))
        self._prev_drive = np.zeros(self.n)
        self._prev_v = np.zeros(self.n)

    def reset(self) -> None:
        super().reset()
        self._r = np.zeros(self.n)
        self._prev_p = None
        self._prev_M = None

    def command_step(self, delta_tau_nm: np.ndarray) -> None:
        self._prev_drive = self._prev_drive + np.asarray(delta_tau_nm, dtype=float) * self.torque_scale

    def _model_residual(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, t: float) -> np.ndarray:
        m, d = self._m, self._d
        mujoco.mj_rne(m, d, 0, self._tau_model)
        mujoco.mj_crb(m, d)
        mujoco.mj_fullM(m, d, self._M)
        idx = self.twin.vadr
        M = self._M[np.ix_(idx, idx)]
        drive = tau - self._tau_model[idx]  # tau - (C v + g)
        p = M @ v
        if self._prev_p is None or self._prev_M is None:
            # start at rest equilibrium: the first residual is the quasi-static one
            self._r = -drive
        else:
            dt = t - self._prev_t if t > self._prev_t else 1.0 / self.rate_hz
            # trapezoidal integral over the host period of tau + C^T v - g = tau - (C v + g) + dM/dt v
            u = 0.5 * (drive + self._prev_drive) + (M - self._prev_M) @ (0.5 * (v + self._prev_v)) / dt
            a = math.exp(-self.gain * dt)
            self._r = a * self._r + (1.0 - a) * ((p - self._prev_p) / dt - u)
        self._prev_p, self._prev_M, self._prev_t = p, M, t
        self._prev_drive, self._prev_v = drive, np.array(v, dtype=float)
        return -self._r


_CLASSES: dict[str, type[WrenchEstimator]] = {
    cls.method: cls for cls in (InverseDynamicsEstimator, AccelInverseDynamicsEstimator, MomentumObserver)
}
assert tuple(_CLASSES) == METHODS
# the methods that read one torque per period, which ``period_mean`` applies to
SINGLE_READING_METHODS = tuple(m for m, cls in _CLASSES.items() if not cls.integrates_torque)


def make_estimator(
    method: str, twin: DigitalTwin, friction: FrictionModel | None = None, rate_hz: float = 250.0
) -> WrenchEstimator:
    """Build an estimator by name (one of ``METHODS``)."""
    if method not in _CLASSES:
        raise FilicError(f"unknown estimator method {method!r} (known: {', '.join(METHODS)})")
    return _CLASSES[method](twin, friction, rate_hz)
