"""Torque-constant calibration with one known mass: per-joint scale on the measured torque.

Motor torque constants are off on some joints (AIRBOT Play: joints 2 and 3), so the measured torque is
``tau_true / (1 + e)``: the error grows with the load and no tare removes it. Hang a known mass at the TCP at a
few poses; at each pose the difference between loaded and unloaded readings must equal the model's difference
``tau_model(q_loaded) + J^T F_known - tau_model(q_unloaded)`` (F_known = +m g on world z: the robot holds the
mass up). Least squares per joint gives the scale s_j with ``tau_corrected = s_j * tau_measured``. Pose-dependent
offsets (link-mass errors, friction) cancel in the difference; the tare handles them afterwards.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from filic.errors import FilicError
from filic.estimation.estimators import MomentumObserver, WrenchEstimator
from filic.estimation.friction import FrictionModel
from filic.estimation.hold import HOST_RATE_HZ, JointHold
from filic.estimation.twin import DigitalTwin
from filic.outputs import write_json
from filic.robots.config import RobotConfig
from filic.robots.interface import JointState
from filic.sim.plant import GRAVITY, Payload, Plant


def fit_torque_scale(
    tau_loaded: np.ndarray,
    tau_unloaded: np.ndarray,
    expected_delta: np.ndarray,
    min_excitation_nm: float = 1.0,
) -> np.ndarray:
    """Per-joint scale s (n,) from (P, n) arrays: expected_delta ~= s * (tau_loaded - tau_unloaded).

    Joints whose readings barely change with the load (below ``min_excitation_nm`` rms) keep s = 1.
    """
    measured = np.asarray(tau_loaded) - np.asarray(tau_unloaded)
    expected = np.asarray(expected_delta)
    if measured.shape != expected.shape or measured.ndim != 2:
        raise FilicError(f"calibration arrays disagree in shape: {measured.shape} vs {expected.shape}")
    scale = np.ones(measured.shape[1])
    for j in range(measured.shape[1]):
        x = measured[:, j]
        if np.sqrt(np.mean(x**2)) >= min_excitation_nm:
            scale[j] = float(x @ expected[:, j] / (x @ x))
    return scale


def _mean_reading(
    plant: Plant, q0: np.ndarray, settle_s: float, average_s: float
) -> tuple[np.ndarray, np.ndarray]:
    hold = JointHold(plant, DigitalTwin(plant.robot), q0)
    taus, qs = [], []
    for tick in range(round((settle_s + average_s) * HOST_RATE_HZ)):
        hold.tick()
        if tick >= settle_s * HOST_RATE_HZ:
            s = plant.read()
            taus.append(s.tau)
            qs.append(s.q)
    return np.mean(taus, axis=0), np.mean(qs, axis=0)


def expected_load_delta(twin: DigitalTwin, q_unloaded: np.ndarray, q_loaded: np.ndarray, mass_kg: float) -> np.ndarray:
    """The joint torques (Nm) a mass at the TCP adds by the model: ``g(q_loaded) + J(q_loaded)^T F - g(q_unloaded)``,
    F = +m g on world z (the robot holds it up); the pose sags a little under the load, hence two poses."""
    g0 = twin.gravity(q_unloaded)
    g1 = twin.gravity(q_loaded)  # syncs the twin to q_loaded: the Jacobian below is the loaded pose's
    wrench = np.array([0.0, 0.0, mass_kg * GRAVITY, 0.0, 0.0, 0.0])
    return np.asarray(g1 + twin.jacobian().T @ wrench - g0)


def calibrate_torque_scale(
    robot: RobotConfig,
    profile: str,
    poses: Sequence[np.ndarray],
    mass_kg: float = 1.0,
    settle_s: float = 3.0,
    average_s: float = 1.0,
    seed: int = 0,
) -> np.ndarray:
    """Run the known-mass calibration on the plant at ``poses``; returns the per-joint torque scale."""
    twin = DigitalTwin(robot)
    loaded, unloaded, expected = [], [], []
    for i, q0 in enumerate(poses):
        tau0, q_un = _mean_reading(Plant(robot, profile=profile, seed=seed + 2 * i), q0, settle_s, average_s)
        plant = Plant(robot, profile=profile, payloads=[Payload(mass_kg)], seed=seed + 2 * i + 1)
        tau1, q_lo = _mean_reading(plant, q0, settle_s, average_s)
        expected.append(expected_load_delta(twin, q_un, q_lo, mass_kg))
        loaded.append(tau1)
        unloaded.append(tau0)
    return fit_torque_scale(np.array(loaded), np.array(unloaded), np.array(expected))


def identify_friction(robot: RobotConfig, profile: str, seconds: float = 8.0, torque_scale: np.ndarray | None = None,
                      seed: int = 0) -> FrictionModel:
    """Identify joint Coulomb + viscous friction from free motion of the plant (nothing touches it).

    Every joint follows its own sinusoid about home (different frequencies, so velocities of both signs and
    many magnitudes occur); the residual of the momentum observer (external torque with no contact = friction
    plus model error) is fitted per joint by least squares (``FrictionModel.identify``).
    """
    plant = Plant(robot, profile=profile, seed=seed)
    twin = DigitalTwin(robot)
    hold = JointHold(plant, twin, robot.home_q_rad)
    observer = MomentumObserver(DigitalTwin(robot))
    if torque_scale is not None:
        observer.torque_scale = np.asarray(torque_scale, dtype=float)
    def step(q: np.ndarray, v: np.ndarray) -> tuple[JointState, np.ndarray]:
        hold.tick(q_target=q, v_target=v)
        return plant.read(), hold.torque_step

    v, residual = free_motion_residuals(step, FrictionExcitation(robot, twin), observer, seconds)
    return FrictionModel.identify(v, residual)


def free_motion_residuals(step: Callable[[np.ndarray, np.ndarray], tuple[JointState, np.ndarray]],
                          excitation: FrictionExcitation, observer: WrenchEstimator, seconds: float,
                          on_tick: Callable[[], None] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Run ``excitation`` for ``seconds`` at the host rate and feed the observer: (v rad/s, residual Nm) arrays
    (N, n) after the warm-up, for ``FrictionModel.identify``. ``step(q_target, v_target)`` runs one period and
    returns the reading after it and the torque step (Nm) its command made (``MitCommand.torque_step``), which the
    observer needs: a target that moves makes the torque a sawtooth. Shared by the plant-side and the bus-side
    calibration."""
    vs, residuals = [], []
    for tick in range(round(seconds * HOST_RATE_HZ)):
        t = tick / HOST_RATE_HZ
        state, torque_step = step(*excitation.target(t))
        observer.command_step(torque_step)  # the period just run started from the stepped torque
        observer.update(state)
        if t > excitation.warmup_s:
            vs.append(state.v)
            residuals.append(observer.residual.copy())
        if on_tick is not None:
            on_tick()
    return np.array(vs), np.array(residuals)


class FrictionExcitation:
    """The free motion friction is identified from: every joint on its own sinusoid about home (frequencies 0.35 +
    0.11 j Hz, so velocities of both signs and many magnitudes occur; amplitude up to 0.5 rad, 0.1 rad inside the
    joint's range), faded in over the first second; samples count after ``warmup_s``."""

    warmup_s = 1.5

    def __init__(self, robot: RobotConfig, twin: DigitalTwin) -> None:
        lo, hi = twin.model.jnt_range[:, 0], twin.model.jnt_range[:, 1]
        room = np.minimum(robot.home_q_rad - lo, hi - robot.home_q_rad) - 0.1
        self.home = robot.home_q_rad.copy()
        self.amplitude_rad = np.clip(room, 0.05, 0.5)
        self.omega_rad_s = 2 * np.pi * (0.35 + 0.11 * np.arange(robot.n_joints))

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q rad, v rad/s) at ``t`` s from the start of the motion."""
        ramp = min(1.0, t / 1.0)
        amp, w = ramp * self.amplitude_rad, self.omega_rad_s
        return self.home + amp * np.sin(w * t), amp * w * np.cos(w * t)


@dataclass
class EstimatorCalibration:
    """What a calibration gives the estimators: torque-constant scale and friction model, per joint."""

    torque_scale: np.ndarray
    friction: FrictionModel

    def apply(self, estimator: WrenchEstimator) -> WrenchEstimator:
        estimator.torque_scale = np.asarray(self.torque_scale, dtype=float).copy()
        estimator.friction = self.friction
        return estimator

    def to_json(self, path: str | Path) -> None:
        write_json(path, {
            "torque_scale": self.torque_scale.tolist(),
            "coulomb_nm": self.friction.coulomb_nm.tolist(),
            "viscous_nm_s_per_rad": self.friction.viscous_nm_s_per_rad.tolist(),
            "v_eps_rad_s": self.friction.v_eps_rad_s,
        })

    @staticmethod
    def from_json(path: str | Path, n_joints: int) -> EstimatorCalibration:
        try:
            raw = json.loads(Path(path).read_text())
            scale = np.asarray(raw["torque_scale"], dtype=float)
            fc = np.asarray(raw["coulomb_nm"], dtype=float)
            b = np.asarray(raw["viscous_nm_s_per_rad"], dtype=float)
            eps = float(raw.get("v_eps_rad_s", 0.02))
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise FilicError(f"unreadable calibration file {path}: {exc}") from exc
        for name, arr in (("torque_scale", scale), ("coulomb_nm", fc), ("viscous_nm_s_per_rad", b)):
            if arr.shape != (n_joints,) or not np.all(np.isfinite(arr)):
                raise FilicError(f"calibration {name} must be {n_joints} finite numbers, got {arr.tolist()}")
        return EstimatorCalibration(scale, FrictionModel(fc, b, eps))


def calibrate_plant(robot: RobotConfig, profile: str, seed: int = 0, poses: int = 4) -> EstimatorCalibration:
    """Full calibration on the plant: known-mass torque scale, then friction from free motion."""
    from filic.estimation.experiments import static_poses

    cal_poses = static_poses(robot, poses + 1, seed + 1000)[1:]
    scale = calibrate_torque_scale(robot, profile, cal_poses, mass_kg=1.5, seed=seed + 5000)
    friction = identify_friction(robot, profile, torque_scale=scale, seed=seed + 6000)
    return EstimatorCalibration(scale, friction)
