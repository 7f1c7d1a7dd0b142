"""Gymnasium-style peg-in-hole environment driving the full dual loop at 25 Hz.

``step(action)``: the action is the commanded TCP target position (m, world, 3,) for the next 40 ms; the inner
loop (IK -> impedance at 2 kHz -> plant) runs 10 host ticks; the observation comes back at 25 Hz.

Observation keys are the dataset's (``filic.data``): ``observation.state`` (TCP position, m),
``observation.effort`` (measured joint torque, Nm), ``observation.wrench`` (estimated, robot-on-environment at
the TCP, world frame), ``observation.wrench_true`` (plant ground truth, the mean over the step's 80 physics
steps: analysis only, never a policy input; ``info["true_force_peak_n"]`` is the largest true |F| at any of
them), ``observation.joint_pos``/``observation.joint_vel``, ``observation.images.eye_arm``/``eye_side`` (uint8 HxWx3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from filic.control.ik import IKSolver
from filic.control.runtime import ControlLoop, LoopConfig, Observation
from filic.control.targets import CartesianTarget
from filic.data.protocol import MAX_TARE_SETTLE_S
from filic.errors import FilicError
from filic.estimation.calibration import EstimatorCalibration, calibrate_plant
from filic.robots.config import TOOL_BODY, RobotConfig
from filic.sim.cameras import CameraRig
from filic.sim.plant import Plant
from filic.sim.tasks.peg_in_hole import PegInHoleConfig, PegInHoleTask, add_peg_in_hole

CAMERAS = ("eye_arm", "eye_side")


@dataclass(frozen=True)
class EnvConfig:
    """Environment settings: plant profile, estimator, image size (H, W), task geometry."""

    robot: str = "airbot_play"
    profile: str = "default"
    estimator: str = "inverse_dynamics"
    image_hw: tuple[int, int] = (96, 128)
    camera_supersample: int = 2  # samples per pixel and axis, averaged (sim/cameras.py); 1 = point sampling
    render: bool = True
    calibrate: bool = True  # calibrate the estimator on the plant (torque scale + friction) at start-up
    friction_compensation: float = 0.0  # inner-loop Coulomb feed-forward, fraction of the identified level
    wrist_fovy_deg: float | None = None  # the wrist camera's vertical field of view (deg); None: the robot file's
    estimator_stiction: bool = False  # the estimator's static friction band (filic.estimation.estimators)
    compliance_decoupling: bool = False  # the inner loop's decoupled joint stiffness (LoopConfig)
    tare_load: bool = False  # the estimator's load tare at the tool (LoopConfig.tare_load_body)
    tare_settle_s: float | None = None  # hold the start pose this long (s) before the tare; None: LoopConfig's
    load_feedforward: bool = False  # the inner loop also holds the identified load (LoopConfig; needs tare_load)
    task: PegInHoleConfig = field(default_factory=PegInHoleConfig)


def wrist_fovy_of_robot(robot: str = "airbot_play") -> float:
    """The vertical field of view (deg) of the wrist camera ``eye_arm`` in the robot file of ``robot``."""
    model = mujoco.MjModel.from_xml_path(str(RobotConfig.load(robot).mjcf))
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "eye_arm")
    if cam < 0:
        raise FilicError(f"robot {robot!r} has no wrist camera eye_arm")
    return float(model.cam_fovy[cam])


def start_joints(robot: RobotConfig, start_tcp_m: tuple[float, ...] | np.ndarray) -> np.ndarray:
    """The joints (rad) an episode starts at: the TCP at ``start_tcp_m`` (m, world) with the home pose's tool
    orientation (IK from the robot's home pose); FilicError when out of reach."""
    ik = IKSolver(robot)
    ik.reset(robot.home_q_rad)
    start = ik.solve_static(CartesianTarget(np.asarray(start_tcp_m, dtype=float)), robot.home_q_rad)
    if not start.reachable:
        raise FilicError(f"start pose {list(start_tcp_m)} is out of reach")
    return start.q


def loop_config_of(config: EnvConfig, calibration: EstimatorCalibration | None = None) -> LoopConfig:
    """The inner loop of an environment's settings: its estimator, decoupling, load tare and feed-forward, the hold
    before the tare (``tare_settle_s`` in host ticks), the friction feed-forward and the stiction band (both need
    ``calibration``, the estimator's calibration: ``LoopConfig.validate`` refuses them without it)."""
    settle = None if config.tare_settle_s is None else max(1, round(config.tare_settle_s * LoopConfig.host_hz))
    return LoopConfig(estimator=config.estimator, calibration=calibration,
                      friction_compensation=config.friction_compensation,
                      estimator_stiction=config.estimator_stiction,
                      compliance_decoupling=config.compliance_decoupling,
                      tare_load_body=TOOL_BODY if config.tare_load else None,
                      settle_ticks=settle, load_feedforward=config.load_feedforward)


def loop_observation(obs: Observation) -> dict[str, np.ndarray]:
    """The dataset's non-image observation keys (float32) of one loop observation (the module's docstring);
    ``observation.wrench_true`` is zeros where the loop had no ground truth."""
    return {
        "observation.state": obs.ee_pos.astype(np.float32),
        "observation.effort": obs.tau.astype(np.float32),
        "observation.wrench": obs.wrench.astype(np.float32),
        "observation.wrench_true": (obs.true_wrench if obs.true_wrench is not None else np.zeros(6)).astype(
            np.float32),
        "observation.joint_pos": obs.q.astype(np.float32),
        "observation.joint_vel": obs.v.astype(np.float32),
    }


class PegInHoleEnv(gym.Env):
    """The paper's simulated peg-in-hole, one policy step = 40 ms of the dual loop."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, config: EnvConfig = EnvConfig()) -> None:
        if config.tare_settle_s is not None and not 0.0 <= config.tare_settle_s <= MAX_TARE_SETTLE_S:
            raise FilicError(f"the hold before the tare must be 0 to {MAX_TARE_SETTLE_S:g} s, got "
                             f"{config.tare_settle_s:g} s")
        if config.wrist_fovy_deg is not None and not 1.0 <= config.wrist_fovy_deg <= 170.0:
            raise FilicError(f"the wrist camera's field of view must be 1 to 170 deg, got {config.wrist_fovy_deg:g}")
        self.cfg = config
        self.robot = RobotConfig.load(config.robot)
        self.plant = Plant(self.robot, profile=config.profile, scene=self.robot.mjcf.parent / "scene.xml",
                           edit_spec=lambda spec: add_peg_in_hole(spec, config.task))
        self.task = PegInHoleTask(self.plant.model, config.task)
        self.q_start = start_joints(self.robot, config.task.start_tcp_m)
        self.calibration = calibrate_plant(self.robot, config.profile) if config.calibrate else None
        self._wrist_cam = mujoco.mj_name2id(self.plant.model, mujoco.mjtObj.mjOBJ_CAMERA, "eye_arm")
        if config.wrist_fovy_deg is not None:
            self.plant.model.cam_fovy[self._wrist_cam] = config.wrist_fovy_deg
        h, w = config.image_hw
        self.cameras = (CameraRig(self.plant.model, CAMERAS, h, w, config.camera_supersample) if config.render
                        else None)
        self.loop: ControlLoop | None = None
        self.steps = 0
        self._rng = np.random.default_rng(0)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float64)
        self.observation_space = gym.spaces.Dict({
            "observation.state": gym.spaces.Box(-2.0, 2.0, shape=(3,), dtype=np.float64),
            "observation.wrench": gym.spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float64),
        })

    @property
    def wrist_fovy_deg(self) -> float:
        """The wrist camera's vertical field of view (deg) this environment renders with."""
        return float(self.plant.model.cam_fovy[self._wrist_cam])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        hole = self.reset_task(seed)
        self.loop = ControlLoop(self.robot, self.plant, self.loop_config())
        obs = self.loop.start()
        self.steps = 0
        return self._observe(obs), {"hole_xy": hole, "block_top_m": self.task.block_top,
                                    "payload_kg": self.task.payload_kg, "tare_load_kg": self.loop.estimator.load_kg,
                                    "success": False}

    def reset_task(self, seed: int | None) -> np.ndarray:
        """The episode's draws without its loop: the plant reset and reseeded, the task's hole (and block, payload)
        drawn from ``seed``, the arm at the start pose at rest; the hole's centre (m, world x y)."""
        self._rng = np.random.default_rng(seed)
        mujoco.mj_resetData(self.plant.model, self.plant.data)
        self.plant.reseed(0 if seed is None else seed)
        hole = self.task.reset(self._rng)
        self.plant.set_joint_state(self.q_start)
        return hole

    def loop_config(self) -> LoopConfig:
        """The inner loop this environment runs (estimator, calibration, decoupling, load tare and feed-forward)."""
        return loop_config_of(self.cfg, self.calibration)

    def step(self, action):
        if self.loop is None:
            raise FilicError("call reset() before step()")
        obs = self.loop.step_outer(np.asarray(action, dtype=float))
        self.steps += 1
        tcp, _ = self.plant.tcp_pose()
        success = self.task.success(tcp)
        truncated = self.steps >= self.cfg.task.max_steps and not success
        info = {"success": success, "tcp_true": tcp, "holding": obs.holding, "hole_xy": self.task.hole_xy.copy(),
                "block_top_m": self.task.block_top, "true_force_peak_n": obs.true_force_peak}
        return self._observe(obs), float(success), success, truncated, info

    def _observe(self, obs: Observation) -> dict[str, np.ndarray]:
        out = loop_observation(obs)
        if self.cameras is not None:
            for name, frame in self.cameras.render(self.plant.data).items():
                out[f"observation.images.{name}"] = frame
        self.last_obs = obs
        return out

    def render(self):
        if self.cameras is None:
            return None
        return self.cameras.render(self.plant.data)["eye_side"]

    def close(self) -> None:
        if self.cameras is not None:
            self.cameras.close()
            self.cameras = None
