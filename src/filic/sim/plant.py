"""The plant: the "real robot" in simulation, with MIT-mode motors whose law runs inside the physics step.

The plant is the robot's MJCF (or a scene that includes it) with a mismatch profile applied
(``filic.sim.profiles``). It implements ``filic.robots.interface.RobotInterface``:

- ``send(MitCommand)`` sets each motor's law ``tau = kp (q_des - q) + kd (v_des - v) + tau_ff``. MuJoCo
  evaluates it at every physics step (0.5 ms, 2 kHz) as an affine actuator (force = ctrl - kp q - kd v, clamped
  at the motor torque limit), the way MIT-mode firmware runs it; Python only runs at the host rate.
- ``read()`` gives joint readings as the motors report them: quantised, noisy, and the torque is what the motor
  believes it produces (its current reading), not the torque at the joint.

Ground truth (``true_wrench``, ``wrist_ft``) comes from the plant alone and is never an estimator input.
A contact force flickers from one 0.5 ms physics step to the next (a box on a box loses and regains contact, a
jerked peg bounces): measured on an expert's search, the peg touched the face in 27-66 % of the steps, and the
last step's force of a 40 ms frame was uncorrelated with the frame's mean (r = -0.2 to 0.7). So one step's
``true_wrench`` is no 25 Hz signal: ``track_true_wrench`` makes every physics step count, and
``true_wrench_window`` gives the mean over the steps since its last call and their peak force.
Sign convention of every wrench in FILIC: the wrench the robot EXERTS ON its environment, force (N) and torque
(Nm) about the TCP point, in the world frame unless a ``_tcp`` name says the TCP frame. A mass m hanging from
the tool therefore reads f_z = +m g (the robot holds it up); pressing the tool down on a table reads f_z < 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from filic.errors import FilicError
from filic.robots.config import RobotConfig
from filic.robots.interface import JointState, MitCommand
from filic.robots.model import actuator_indices, compile_spec, joint_indices, load_spec, name_to_id
from filic.sim.profiles import MismatchProfile, get_profile

GRAVITY = 9.81  # m/s^2, used for every payload figure in FILIC (the paper's Fig. 4 uses 9.81)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs several times more at this size, once a physics step)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class Payload:
    """A rigid mass bolted to the tool: centre of mass at the TCP plus ``offset_m`` (TCP frame, m)."""

    mass_kg: float
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.025


def _apply_profile(spec: mujoco.MjSpec, robot: RobotConfig, profile: MismatchProfile) -> None:
    n = robot.n_joints
    friction = profile.per_joint(profile.frictionloss_nm, n, "frictionloss_nm")
    damping = profile.per_joint(profile.damping_nm_s_per_rad, n, "damping_nm_s_per_rad")
    mass_err = profile.per_joint(profile.link_mass_error, n, "link_mass_error")
    for i, name in enumerate(robot.joints):
        joint = spec.joint(name)
        if joint is None:
            raise FilicError(f"unknown joint {name!r} in {robot.mjcf.name}")
        joint.frictionloss = float(friction[i])
        joint.damping = [float(damping[i]), 0.0, 0.0]  # linear term (MuJoCo 4 takes a polynomial)
        if mass_err[i] != 0.0:
            body = joint.parent
            scale = 1.0 + float(mass_err[i])
            body.mass = body.mass * scale
            body.inertia = np.asarray(body.inertia) * scale


def _add_payloads(spec: mujoco.MjSpec, robot: RobotConfig, payloads: Sequence[Payload]) -> list[str]:
    site = spec.site(robot.tcp_site)
    if site is None:
        raise FilicError(f"unknown TCP site {robot.tcp_site!r} in {robot.mjcf.name}")
    parent = site.parent
    names = []
    for k, load in enumerate(payloads):
        if not (np.isfinite(load.mass_kg) and load.mass_kg > 0):
            raise FilicError(f"payload mass must be positive and finite, got {load.mass_kg}")
        quat = np.asarray(site.quat, dtype=float)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat / np.linalg.norm(quat))
        com = np.asarray(site.pos, dtype=float) + rot.reshape(3, 3) @ np.asarray(load.offset_m, dtype=float)
        name = f"payload{k}"
        body = parent.add_body(name=name, pos=com)
        inertia = 0.4 * load.mass_kg * load.radius_m**2
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[load.radius_m, 0, 0],
            contype=0,
            conaffinity=0,
            density=0.0,
            rgba=[0.35, 0.35, 0.4, 1.0],
        )
        body.mass = load.mass_kg
        body.inertia = [inertia, inertia, inertia]
        body.ipos = [0.0, 0.0, 0.0]
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        body.explicitinertial = True
        names.append(name)
    return names


class Plant:
    """The simulated robot. One ``step()`` is one physics step of ``model.opt.timestep`` seconds."""

    def __init__(
        self,
        robot: RobotConfig,
        profile: str | MismatchProfile = "default",
        scene: str | Path | None = None,
        payloads: Sequence[Payload] = (),
        seed: int = 0,
        edit_spec: Callable[[mujoco.MjSpec], None] | None = None,
    ) -> None:
        self.robot = robot
        self.profile = get_profile(profile) if isinstance(profile, str) else profile
        spec = load_spec(scene if scene is not None else robot.mjcf)
        _apply_profile(spec, robot, self.profile)
        self.payload_names = _add_payloads(spec, robot, payloads)
        if edit_spec is not None:
            edit_spec(spec)
        self.spec = spec
        self.model = compile_spec(spec, f"plant of {robot.name}")
        self.data = mujoco.MjData(self.model)
        n = robot.n_joints
        self.qadr, self.vadr = joint_indices(self.model, robot.joints)
        self.act = actuator_indices(self.model, robot.actuators)
        if len(self.act) != n:
            raise FilicError(f"robot config names {len(self.act)} actuators for {n} joints")
        self.tcp_site = name_to_id(self.model, mujoco.mjtObj.mjOBJ_SITE, robot.tcp_site, "site")
        p = self.profile
        self._kt = 1.0 + p.per_joint(p.torque_constant_error, n, "torque_constant_error")
        self._torque_noise = p.per_joint(p.torque_noise_std_nm, n, "torque_noise_std_nm")
        self._torque_quantum = p.per_joint(p.torque_quantum_nm, n, "torque_quantum_nm")
        self.model.actuator_gainprm[self.act, 0] = self._kt
        self.model.actuator_forcerange[self.act] = np.outer(
            self._kt * robot.control.torque_limit_nm, [-1.0, 1.0]
        )
        self.model.actuator_forcelimited[self.act] = 1
        self._rng = np.random.default_rng(seed)
        self._enabled = False
        self._command: MitCommand | None = None
        robot_root = self.model.body_rootid[
            self.model.jnt_bodyid[name_to_id(self.model, mujoco.mjtObj.mjOBJ_JOINT, robot.joints[0], "joint")]
        ]
        payload_ids = [
            name_to_id(self.model, mujoco.mjtObj.mjOBJ_BODY, nm, "body") for nm in self.payload_names
        ]
        self._payload_ids = np.array(payload_ids, dtype=int)
        in_payload = np.zeros(self.model.nbody, dtype=bool)
        for b in range(self.model.nbody):
            a = b
            while a > 0:
                if a in payload_ids:
                    in_payload[b] = True
                    break
                a = self.model.body_parentid[a]
        self._robot_bodies = np.flatnonzero((self.model.body_rootid == robot_root) & ~in_payload)
        self._robot_bodies = self._robot_bodies[self._robot_bodies > 0]
        self._root = int(robot_root)
        self._ft_force = self._ft_torque = -1
        if robot.ft_site is not None:
            self._ft_force = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, "wrist_force")
            self._ft_torque = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, "wrist_torque")
        self._tracking = False
        self._window_sum = np.zeros(6)  # sum over the window's physics steps of the true wrench (force, torque)
        self._window_steps = 0
        self._window_peak = 0.0
        self.set_joint_state(robot.home_q_rad)

    # -- RobotInterface -------------------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return self.robot.n_joints

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        """Physics step (s): the motor-law period."""
        return float(self.model.opt.timestep)

    def enable(self) -> None:
        """Enter motor mode, holding the present position with the config gains and no feed-forward."""
        self._enabled = True
        q = self.data.qpos[self.qadr].copy()
        self.send(MitCommand.hold(q, self.robot.control.kp_nm_per_rad, self.robot.control.kd_nm_s_per_rad))

    def disable(self) -> None:
        """Exit motor mode: zero torque."""
        self._enabled = False
        self.data.ctrl[self.act] = 0.0
        self.model.actuator_biasprm[self.act, 1:3] = 0.0
        self._command = None

    def send(self, command: MitCommand) -> None:
        """Load an MIT command into the motors (validated: joint count, finite values, gains >= 0)."""
        command.validate(self.n_joints)
        if not self._enabled:
            raise FilicError("motors are not enabled (call enable() first)")
        kt = self._kt
        # force = gain * ctrl + bias = kt * (tau_ff + kp q_des + kd v_des - kp q - kd v), gain = kt
        self.data.ctrl[self.act] = command.tau_ff + command.kp * command.q_des + command.kd * command.v_des
        self.model.actuator_biasprm[self.act, 1] = -kt * command.kp
        self.model.actuator_biasprm[self.act, 2] = -kt * command.kd
        self._command = command

    def read(self) -> JointState:
        """Joint readings as the motors report them (quantised, noisy; torque from the current reading)."""
        p = self.profile
        q = self.data.qpos[self.qadr].copy()
        v = self.data.qvel[self.vadr].copy()
        tau = self.data.actuator_force[self.act] / self._kt
        if p.velocity_noise_std_rad_s > 0:
            v = v + self._rng.normal(0.0, p.velocity_noise_std_rad_s, v.shape)
        if np.any(self._torque_noise > 0):
            tau = tau + self._rng.normal(0.0, 1.0, tau.shape) * self._torque_noise
        if p.position_quantum_rad > 0:
            q = np.round(q / p.position_quantum_rad) * p.position_quantum_rad
        if p.velocity_quantum_rad_s > 0:
            v = np.round(v / p.velocity_quantum_rad_s) * p.velocity_quantum_rad_s
        if np.any(self._torque_quantum > 0):
            quantum = np.where(self._torque_quantum > 0, self._torque_quantum, 1.0)
            tau = np.where(self._torque_quantum > 0, np.round(tau / quantum) * quantum, tau)
        return JointState(q=q, v=v, tau=tau, t=self.time)

    # -- simulation -----------------------------------------------------------------------------------
    def reseed(self, seed: int) -> None:
        """Restart the measurement-noise sequence (episodes then repeat whatever ran before them)."""
        self._rng = np.random.default_rng(seed)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps with the motor command in force (each counted in the true-wrench window
        while ``track_true_wrench`` is on)."""
        if not self._tracking:
            mujoco.mj_step(self.model, self.data, nstep=n)
            return
        m, d = self.model, self.data
        always = len(self._payload_ids) > 0 or bool(d.xfrc_applied.any())  # else only contacts load the robot
        for _ in range(n):
            mujoco.mj_step(m, d)
            self._window_steps += 1
            if not always and d.ncon == 0:
                continue  # nothing touches the robot: a zero wrench
            force, torque = self._true_force_and_torque()
            self._window_sum[:3] += force
            self._window_sum[3:] += torque
            self._window_peak = max(self._window_peak, float(np.sqrt(force @ force)))

    def set_joint_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Teleport the arm (simulation only): positions (rad) and velocities (rad/s)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,):
            raise FilicError(f"expected {self.n_joints} joint positions, got shape {q.shape}")
        self.data.qpos[self.qadr] = q
        self.data.qvel[self.vadr] = 0.0 if v is None else v
        mujoco.mj_forward(self.model, self.data)

    @property
    def q_true(self) -> np.ndarray:
        """Exact joint positions (rad): simulation truth, for analysis only."""
        return self.data.qpos[self.qadr].copy()

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """True TCP position (m, world) and rotation matrix (world from TCP)."""
        return self.data.site_xpos[self.tcp_site].copy(), self.data.site_xmat[self.tcp_site].reshape(
            3, 3
        ).copy()

    def _true_force_and_torque(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot's force on its environment (N, world) and its torque (Nm) about the TCP, at the present
        physics step."""
        m, d = self.model, self.data
        mujoco.mj_rnePostConstraint(m, d)
        total = -d.cfrc_ext[self._robot_bodies].sum(axis=0)  # on the environment = minus on the robot
        if len(self._payload_ids):
            total = total + d.cfrc_int[self._payload_ids].sum(axis=0)
        force, torque_c = total[3:], total[:3]  # the torque about the robot's centre of mass (subtree_com)
        return force, torque_c + _cross(d.subtree_com[self._root] - d.site_xpos[self.tcp_site], force)

    def true_wrench(self) -> np.ndarray:
        """Ground-truth wrench (6,) the robot exerts on its environment at the TCP, world frame, at this physics
        step (``true_wrench_window`` for a mean over many).

        Sums the contact (and applied) forces on the robot's bodies and the interaction forces of payloads,
        referred to the TCP point. Runs MuJoCo's post-constraint pass; call it at analysis rates only.
        """
        force, torque_tcp = self._true_force_and_torque()
        return np.concatenate([force, torque_tcp])

    def track_true_wrench(self, on: bool = True) -> None:
        """Count every physics step's true wrench in the window of ``true_wrench_window`` (measured: 16-21 us a
        step in contact against 6-7 us, 6.7-7.2 us in free air against 4.3-5.1 us); the window starts empty."""
        self._tracking = on
        self.true_wrench_window()

    def true_wrench_window(self) -> tuple[np.ndarray, float] | None:
        """The mean true wrench (6,; N, Nm about the TCP, world frame, robot on environment) over the physics
        steps since the last call, and the largest true force norm (N) at any of them; the window then
        starts again. None when no step was counted (tracking off, or no step since the last call)."""
        if not self._window_steps:
            return None
        wrench = self._window_sum / self._window_steps
        peak = self._window_peak
        self._window_sum = np.zeros(6)
        self._window_steps, self._window_peak = 0, 0.0
        return wrench, peak

    def contact_active(self) -> bool:
        """Whether any robot body touches anything."""
        d = self.data
        for i in range(d.ncon):
            b1 = self.model.geom_bodyid[d.contact[i].geom1]
            b2 = self.model.geom_bodyid[d.contact[i].geom2]
            if b1 in self._robot_bodies or b2 in self._robot_bodies:
                return True
        return False

    def wrist_ft(self) -> np.ndarray:
        """The simulated wrist F/T sensor (6,): force and torque the tool exerts on the flange, sensor frame.

        Includes the tool's own weight and inertia, as a real wrist sensor does.
        """
        if self._ft_force < 0:
            raise FilicError(f"robot {self.robot.name} has no wrist F/T sensor")
        adr_f = self.model.sensor_adr[self._ft_force]
        adr_t = self.model.sensor_adr[self._ft_torque]
        return np.concatenate(
            [self.data.sensordata[adr_f : adr_f + 3], self.data.sensordata[adr_t : adr_t + 3]]
        )
