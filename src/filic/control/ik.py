"""Inverse kinematics of the outer-loop target (25 Hz) and its interpolation to the host rate (250 Hz).

``IKSolver`` maps a TCP target (m, world; optional orientation) to joint angles q_hat (rad) with ``mink``
differential IK: a FrameTask on the robot config's TCP site, a posture task towards the home pose (the
regulariser that picks one solution of a redundant arm), joint limits shrunk by the config's margin
(ConfigurationLimit) and the config's joint velocity limits (VelocityLimit). Each ``solve`` runs a few QP
iterations warm-started from the previous solution, over one outer period: joint motion per solve is
therefore bounded by velocity limit x period.

Orientation modes: ``fixed`` holds the orientation captured at ``reset`` (the paper's x, y, z targets),
``target`` follows the target's quaternion (full 6-DoF; falls back to fixed when a target has none),
``free`` ignores orientation.

Unreachable targets never give NaN: the solver returns the nearest pose it reaches (least-squares sense)
and ``reachable=False``, set when the error is above the reach tolerance and the solver has stalled (the
last iteration no longer reduced the error). A target still being approached under the velocity limit is
reachable but not yet ``converged``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mink
import mujoco
import numpy as np
import qpsolvers

from filic.control.targets import CartesianTarget
from filic.errors import FilicError
from filic.robots.config import RobotConfig
from filic.robots.model import joint_indices, load_model, name_to_id

OrientationMode = Literal["fixed", "target", "free"]
ORIENTATION_MODES = ("fixed", "target", "free")


@dataclass(frozen=True)
class IKConfig:
    """Costs, tolerances and iteration budget of the differential IK (units in the names)."""

    orientation: OrientationMode = "fixed"
    iterations: int = 6  # QP iterations per solve (one solve per outer tick)
    position_cost: float = 1.0  # per m
    orientation_cost: float = 0.3  # per rad
    posture_cost: float = 1e-3  # per rad, towards home_q_rad
    lm_damping: float = 1.0  # FrameTask Levenberg-Marquardt damping (scales with the squared error)
    damping: float = 1e-8  # global QP damping
    converge_tolerance_m: float = 5e-5  # early exit
    converge_tolerance_rad: float = 5e-4
    reach_tolerance_m: float = 1e-3  # above this (and stalled) the target is unreachable
    reach_tolerance_rad: float = 0.02
    solver: str | None = None  # qpsolvers backend; None = "daqp" if installed, else the first available

    def validate(self) -> IKConfig:
        """FilicError on a bad setting."""
        if self.orientation not in ORIENTATION_MODES:
            known = ", ".join(ORIENTATION_MODES)
            raise FilicError(f"IK orientation mode {self.orientation!r} unknown (known: {known})")
        if self.iterations < 1:
            raise FilicError(f"IK iterations must be at least 1, got {self.iterations}")
        for name in ("position_cost", "orientation_cost", "posture_cost", "reach_tolerance_m",
                     "reach_tolerance_rad", "converge_tolerance_m", "converge_tolerance_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise FilicError(f"IK {name} must be finite and non-negative, got {value}")
        return self


@dataclass(frozen=True)
class IKResult:
    """One IK solve: joint angles q (rad, config order) and how well they reach the target."""

    q: np.ndarray
    reachable: bool
    converged: bool
    position_error_m: float
    orientation_error_rad: float
    iterations: int
    position: np.ndarray  # m, world: the TCP at q
    rotation: np.ndarray  # world from TCP at q


def pick_solver(preferred: str | None = None) -> str:
    """The qpsolvers backend to use: ``preferred`` if installed, else daqp, else the first installed one."""
    available = list(qpsolvers.available_solvers)
    if not available:
        raise FilicError("no QP solver is installed for the IK (pip install daqp)")
    if preferred is not None:
        if preferred not in available:
            raise FilicError(f"QP solver {preferred!r} is not installed (installed: {', '.join(available)})")
        return preferred
    return "daqp" if "daqp" in available else available[0]


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """Angle (rad) of the rotation between two rotation matrices."""
    c = (float(np.trace(r_a.T @ r_b)) - 1.0) * 0.5
    return math.acos(max(-1.0, min(1.0, c)))


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def mat_to_quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0."""
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.asarray(rot, dtype=float).reshape(9))
    return out if out[0] >= 0 else -out


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """The unit quaternion (w, x, y, z) a fraction ``s`` (0..1) of the shorter way from ``q0`` to ``q1``."""
    a, b = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    dot = float(a @ b)
    if dot < 0:
        b, dot = -b, -dot
    if dot > 0.9995:  # nearly the same: the chord is the arc
        out = a + s * (b - a)
    else:
        theta = math.acos(dot)
        out = (math.sin((1 - s) * theta) * a + math.sin(s * theta) * b) / math.sin(theta)
    return out / np.linalg.norm(out)


class IKSolver:
    """Differential IK of one arm (any serial arm described by a RobotConfig) on its nominal model."""

    def __init__(self, robot: RobotConfig, config: IKConfig | None = None, mjcf: str | Path | None = None,
                 joint_limit_margin_rad: float | None = None) -> None:
        self.robot = robot
        self.config = (config or IKConfig()).validate()
        self.model = load_model(mjcf if mjcf is not None else robot.mjcf)
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        n = robot.n_joints
        self.n = n
        self.qadr, self.vadr = joint_indices(self.model, robot.joints)
        if self.model.nq != n or self.model.nv != n:
            raise FilicError(
                f"the IK model has {self.model.nv} degrees of freedom but the robot config names {n} joints"
            )
        self.site = name_to_id(self.model, mujoco.mjtObj.mjOBJ_SITE, robot.tcp_site, "site")
        margin = robot.control.joint_limit_margin_rad if joint_limit_margin_rad is None else joint_limit_margin_rad
        self.margin = float(margin)
        jids = [self.model.joint(j).id for j in robot.joints]
        limited = self.model.jnt_limited[jids].astype(bool)
        rng = self.model.jnt_range[jids]
        self.lower = np.where(limited, rng[:, 0] + self.margin, -np.inf)
        self.upper = np.where(limited, rng[:, 1] - self.margin, np.inf)
        if np.any(self.lower > self.upper):
            raise FilicError(f"joint-limit margin {self.margin} rad leaves no range on some joint")
        self.solver = pick_solver(self.config.solver)
        self._cfg = mink.Configuration(self.model)
        cfg = self.config
        self._frame = mink.FrameTask(robot.tcp_site, "site", position_cost=cfg.position_cost,
                                     orientation_cost=0.0 if cfg.orientation == "free" else cfg.orientation_cost,
                                     lm_damping=cfg.lm_damping)
        self._posture = mink.PostureTask(self.model, cost=cfg.posture_cost)
        home = self._full(self.clip(robot.home_q_rad if robot.home_q_rad.shape == (n,) else np.zeros(n)))
        self._posture.set_target(home)
        velocity = {j: float(v) for j, v in zip(robot.joints, robot.control.velocity_limit_rad_s)}
        self._limits: list[mink.Limit] = [
            mink.ConfigurationLimit(self.model, min_distance_from_limits=self.margin),
            mink.VelocityLimit(self.model, velocity),
        ]
        self._tasks = [self._frame, self._posture]
        self.reference_rotation = np.eye(3)
        self._reference_wxyz = np.array([1.0, 0.0, 0.0, 0.0])
        self.reset(home[self.qadr])

    # -- helpers ---------------------------------------------------------------------------------------
    def _full(self, q: np.ndarray) -> np.ndarray:
        full = np.zeros(self.model.nq)
        full[self.qadr] = q
        return full

    def clip(self, q: np.ndarray) -> np.ndarray:
        """q (rad) clipped into the joint limits shrunk by the margin."""
        return np.clip(np.asarray(q, dtype=float), self.lower, self.upper)

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (m, world) and rotation (world from TCP) at q."""
        self._cfg.update(self._full(q))
        d = self._cfg.data
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()

    def reset(self, q: np.ndarray) -> None:
        """Capture the orientation held in ``fixed`` mode: the TCP's at q."""
        _, rot = self.forward(self.clip(q))
        self.hold_rotation(rot)

    def hold_rotation(self, rot: np.ndarray) -> None:
        """The orientation held in ``fixed`` mode from now on (rotation matrix, world from TCP)."""
        self.reference_rotation = np.array(rot, dtype=float).reshape(3, 3)
        self._reference_wxyz = mat_to_quat(self.reference_rotation)

    def target_rotation(self, target: CartesianTarget) -> np.ndarray:
        """The orientation the IK aims at for ``target`` in the configured mode."""
        if self.config.orientation == "target" and target.orientation is not None:
            return quat_to_mat(target.orientation)
        return self.reference_rotation

    def _errors(self, pos: np.ndarray, rot: np.ndarray) -> tuple[float, float]:
        d = self._cfg.data
        e_pos = float(np.linalg.norm(pos - d.site_xpos[self.site]))
        if self.config.orientation == "free":
            return e_pos, 0.0
        return e_pos, rotation_angle(rot, d.site_xmat[self.site].reshape(3, 3))

    # -- solve -----------------------------------------------------------------------------------------
    def solve(self, target: CartesianTarget, q_seed: np.ndarray, horizon_s: float = 0.04,
              iterations: int | None = None) -> IKResult:
        """Joint angles reaching ``target`` from ``q_seed`` within ``horizon_s`` of joint-velocity budget.

        Non-finite targets or seeds are a FilicError here; the runtime's safety layer filters them first.
        """
        if not target.is_finite():
            raise FilicError("IK target is not finite")
        q_seed = np.asarray(q_seed, dtype=float)
        if q_seed.shape != (self.n,) or not np.all(np.isfinite(q_seed)):
            raise FilicError(f"IK seed must be {self.n} finite joint angles")
        cfg = self.config
        n_iter = cfg.iterations if iterations is None else iterations
        dt = horizon_s / n_iter
        rot = self.target_rotation(target)
        pos = np.asarray(target.position, dtype=float)
        wxyz = self._reference_wxyz if rot is self.reference_rotation else mat_to_quat(rot)
        self._frame.set_target(mink.SE3(wxyz_xyz=np.concatenate([wxyz, pos])))
        conf = self._cfg
        conf.update(self._full(self.clip(q_seed)))
        e_pos, e_rot = self._errors(pos, rot)
        converged = e_pos <= cfg.converge_tolerance_m and e_rot <= cfg.converge_tolerance_rad
        stalled = False
        done = 0
        while not converged and done < n_iter:
            before = e_pos + 0.1 * e_rot  # m, 0.1 m per rad
            try:
                vel = mink.solve_ik(conf, self._tasks, dt, self.solver, damping=cfg.damping, limits=self._limits)
            except mink.NoSolutionFound:
                stalled = True
                break
            if not np.all(np.isfinite(vel)):
                stalled = True
                break
            conf.integrate_inplace(vel, dt)
            done += 1
            e_pos, e_rot = self._errors(pos, rot)
            after = e_pos + 0.1 * e_rot
            converged = e_pos <= cfg.converge_tolerance_m and e_rot <= cfg.converge_tolerance_rad
            stalled = (before - after) < max(1e-5, 0.01 * before)
            if stalled:
                break
        q_raw = conf.q[self.qadr]
        q = self.clip(q_raw)
        if np.array_equal(q, q_raw):
            d = conf.data
            position, rotation = d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()
        else:
            position, rotation = self.forward(q)
        within = e_pos <= cfg.reach_tolerance_m and e_rot <= cfg.reach_tolerance_rad
        reachable = within or not stalled
        return IKResult(q=q, reachable=bool(reachable), converged=bool(converged), position_error_m=e_pos,
                        orientation_error_rad=e_rot, iterations=done, position=position, rotation=rotation)

    def solve_static(self, target: CartesianTarget, q_seed: np.ndarray, max_iterations: int = 200) -> IKResult:
        """Solve to convergence (or stall) with no velocity budget in practice: offline use and tests."""
        result = self.solve(target, q_seed, horizon_s=max_iterations * 1.0, iterations=max_iterations)
        return result


class JointInterpolator:
    """Linear interpolation of q_hat (rad) from one IK solution to the next over ``ticks`` host ticks.

    ``sample(k)`` for k = 1..ticks gives the set-point of host tick k: the last one is exactly the new solution.
    """

    def __init__(self, q: np.ndarray, ticks: int) -> None:
        if ticks < 1:
            raise FilicError(f"interpolation needs at least one tick, got {ticks}")
        self.ticks = ticks
        self.q_from = np.array(q, dtype=float)
        self.q_to = self.q_from.copy()
        self.rate_rad_per_tick = np.zeros_like(self.q_from)  # joint step per host tick (rad)

    def retarget(self, q_from: np.ndarray, q_to: np.ndarray) -> None:
        """Start a new segment."""
        self.q_from = np.array(q_from, dtype=float)
        self.q_to = np.array(q_to, dtype=float)
        self.rate_rad_per_tick = (self.q_to - self.q_from) / self.ticks

    def sample(self, k: int) -> np.ndarray:
        """Set-point at host tick k of the segment (1..ticks; clipped)."""
        if k >= self.ticks:
            return self.q_to.copy()
        return self.q_from + max(k, 0) * self.rate_rad_per_tick
