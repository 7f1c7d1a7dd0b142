"""The dual-loop runtime: exact 25/250/2000 Hz tick counts, observations, clocks, one-line errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest

from filic.control.injection import FaultyRobot
from filic.control.runtime import ControlLoop, LoopConfig
from filic.control.targets import CartesianTarget, ScriptedTrajectory, as_target, line_path
from filic.errors import FilicError
from filic.robots.config import RobotConfig
from filic.robots.interface import JointState, MitCommand
from filic.sim.plant import Plant


class KinematicRobot:
    """A stand-in for hardware: no step(), joints jump to q_des; torque = tau_ff. Records enable/send."""

    def __init__(self, n: int, q0: np.ndarray) -> None:
        self._n = n
        self.q = np.array(q0, dtype=float)
        self.tau = np.zeros(n)
        self.enabled = 0
        self.sent = 0

    @property
    def n_joints(self) -> int:
        return self._n

    def enable(self) -> None:
        self.enabled += 1

    def disable(self) -> None:
        pass

    def read(self) -> JointState:
        return JointState(self.q.copy(), np.zeros(self._n), self.tau.copy())

    def send(self, command: MitCommand) -> None:
        self.sent += 1
        self.q = command.q_des.copy()
        self.tau = command.tau_ff.copy()


def test_tick_counts_are_exact(airbot):
    plant = Plant(airbot, profile="ideal")
    robot = FaultyRobot(plant)
    loop = ControlLoop(airbot, robot, LoopConfig(tare_ticks=25))
    assert (loop.ticks_per_outer, loop.steps_per_host) == (10, 8)  # 25 Hz : 250 Hz : 2 kHz
    loop.start()
    start_ticks = 2 + 25  # settle + tare, at the host rate
    assert plant.data.time == pytest.approx(start_ticks * 8 * 0.0005, abs=1e-12)
    home = loop.observation().ee_pos
    n_outer = 37
    for k in range(n_outer):
        obs = loop.step_outer(home + np.array([0.0, 0.0005 * k, 0.0]))
        assert obs.t == (k + 1) * 10 / 250
    assert loop.tick == 10 * n_outer
    assert loop.physics_steps == 80 * n_outer
    assert plant.data.time == pytest.approx((start_ticks + 10 * n_outer) * 8 * 0.0005, abs=1e-12)
    assert len(loop.outer_ns) == n_outer  # one IK per outer tick
    assert robot.reads == 1 + start_ticks + 10 * n_outer  # the reading at enable, then one per host tick
    assert len(robot.sent) == start_ticks + 10 * n_outer  # one command per host tick


def test_host_ticks_and_outer_steps_interleave(airbot):
    loop = ControlLoop(airbot, Plant(airbot, profile="ideal"), LoopConfig(tare_ticks=0))
    loop.start()
    loop.host_tick()
    with pytest.raises(FilicError, match="boundary"):
        loop.step_outer()
    for _ in range(9):
        loop.host_tick()
    loop.step_outer()
    assert loop.tick == 20


def test_observation_contents(airbot):
    plant = Plant(airbot, profile="ideal")
    loop = ControlLoop(airbot, plant, LoopConfig(tare_ticks=0))
    obs = loop.start()
    obs = loop.step_outer(obs.ee_pos)
    pos, rot = plant.tcp_pose()
    assert obs.q.shape == obs.v.shape == obs.tau.shape == obs.q_hat.shape == (6,)
    np.testing.assert_allclose(obs.ee_pos, pos, atol=1e-9)  # ideal readings: the twin's FK is exact
    assert np.linalg.norm(obs.ee_quat) == pytest.approx(1.0)
    assert obs.wrench.shape == (6,) and obs.true_wrench is not None and obs.true_wrench.shape == (6,)
    assert obs.reachable and obs.holding is None
    np.testing.assert_allclose(pos, [0.32, 0.0, 0.20], atol=1e-4)  # the home pose of the robot file
    assert rot[2, 2] == pytest.approx(-1.0, abs=1e-6)  # tool pointing down


def test_observation_truth_is_the_outer_ticks_mean_and_peak(airbot):
    """The observation's true wrench is the mean of the outer tick's 80 physics steps, its peak their largest |F|:
    a push on the tool during the first 10 steps of a tick reads an eighth of it in the mean, all of it as peak."""
    plant = Plant(airbot, profile="ideal")
    loop = ControlLoop(airbot, plant, LoopConfig(tare_ticks=0))
    obs = loop.start()
    tool = plant.model.site_bodyid[plant.tcp_site]
    steps = {"n": 0}
    inner_step = plant.step

    def step(n: int = 1) -> None:
        for _ in range(n):
            plant.data.xfrc_applied[tool, :3] = [0.0, 0.0, -4.0] if steps["n"] < 10 else 0.0
            steps["n"] += 1
            inner_step(1)

    plant.step = step  # type: ignore[method-assign]
    obs = loop.step_outer(obs.ee_pos)
    assert steps["n"] == 80 and obs.true_wrench is not None and obs.true_force_peak is not None
    assert obs.true_wrench[2] == pytest.approx(4.0 / 8, rel=0.02)  # the robot holds the push: +f_z on the world
    assert obs.true_force_peak == pytest.approx(4.0, rel=0.02)
    assert np.linalg.norm(plant.true_wrench()[:3]) < 1e-9  # the last step alone reads nothing


def test_wall_clock_mode_on_a_robot_without_physics(airbot):
    robot = KinematicRobot(6, airbot.home_q_rad)
    loop = ControlLoop(airbot, robot, LoopConfig(tare_ticks=0))
    assert loop.mode == "wall" and loop.steps_per_host == 0
    obs = loop.start()
    assert obs.true_wrench is None and obs.true_force_peak is None  # no ground truth on hardware
    target = obs.ee_pos + np.array([0.0, 0.005, 0.0])
    for _ in range(3):
        obs = loop.step_outer(target)
    stats = loop.jitter()
    assert stats.ticks == 30
    assert np.isfinite(stats.period_error_us_median)
    assert stats.period_error_us_max >= stats.period_error_us_p99 >= stats.period_error_us_median >= 0
    assert loop.t == 30 / 250
    np.testing.assert_allclose(obs.ee_pos, target, atol=1e-3)  # the kinematic robot follows q_hat


def test_run_with_a_target_source(airbot):
    loop = ControlLoop(airbot, Plant(airbot, profile="ideal"), LoopConfig(tare_ticks=0))
    home = loop.start().ee_pos
    seen = []
    obs = loop.run(ScriptedTrajectory(lambda t: home + np.array([0.0, 0.05 * t, 0.0])), 0.4, on_outer=seen.append)
    assert len(obs) == len(seen) == 10
    # the last command was asked for at t = 0.36 s: the path one outer period later, 0.40 s
    assert obs[-1].target[1] == pytest.approx(home[1] + 0.05 * 0.40, abs=1e-12)


# -- bad input: one-line FilicError before anything moves ----------------------------------------------
def test_mismatched_joint_count_between_robot_and_config(airbot):
    robot = KinematicRobot(5, np.zeros(5))
    with pytest.raises(FilicError, match="5 joints"):
        ControlLoop(airbot, robot)
    assert robot.enabled == 0 and robot.sent == 0


def test_mismatched_joint_count_between_config_and_model(arm7_raw):
    raw = arm7_raw(joints=[f"j{i}" for i in range(1, 7)], actuators=[f"a{i}" for i in range(1, 7)],
                    home_q_rad=[0.0] * 6)
    ctl = dict(raw["control"])  # type: ignore[arg-type]
    for key in ("kp_nm_per_rad", "kd_nm_s_per_rad", "torque_limit_nm", "velocity_limit_rad_s"):
        ctl[key] = ctl[key][:6]
    raw["control"] = ctl
    raw["motors"] = {"ids": list(range(1, 7))}
    robot_cfg = RobotConfig.from_dict(raw)
    robot = KinematicRobot(6, np.zeros(6))
    with pytest.raises(FilicError, match="degrees of freedom"):
        ControlLoop(robot_cfg, robot)
    assert robot.enabled == 0


@pytest.mark.parametrize(("change", "message"), [
    ({"tcp_site": "no_such_site"}, "unknown site"),
    ({"joints": ["j1", "j2", "j3", "j4", "j5", "j6", "jX"]}, "unknown joint"),
])
def test_unknown_names(arm7_raw, change, message):
    robot_cfg = RobotConfig.from_dict(arm7_raw(**change))
    robot = KinematicRobot(7, np.zeros(7))
    with pytest.raises(FilicError, match=message):
        ControlLoop(robot_cfg, robot)
    assert robot.enabled == 0


def test_gains_out_of_the_motor_range(airbot):
    robot = KinematicRobot(6, airbot.home_q_rad)
    with pytest.raises(FilicError, match="motor's range"):
        ControlLoop(airbot, robot, LoopConfig(kp_nm_per_rad=(100, 100, 100, 20, 20, 501)))
    with pytest.raises(FilicError, match="motor's range"):
        ControlLoop(airbot, robot, LoopConfig(kd_nm_s_per_rad=(3, 3, 3, 1, 1, 5.5)))
    assert robot.enabled == 0 and robot.sent == 0


def test_rates_must_divide(airbot):
    robot = KinematicRobot(6, airbot.home_q_rad)
    with pytest.raises(FilicError, match="whole number"):
        ControlLoop(airbot, robot, LoopConfig(host_hz=240.0))
    with pytest.raises(FilicError, match="estimator"):
        ControlLoop(airbot, robot, LoopConfig(estimator="magic"))

    def slow_physics(spec):
        spec.option.timestep = 0.001

    with pytest.raises(FilicError, match="timestep"):
        ControlLoop(airbot, Plant(airbot, profile="ideal", edit_spec=slow_physics))
    with pytest.raises(FilicError, match="sim clock"):
        ControlLoop(airbot, robot, LoopConfig(clock="sim"))


def test_targets_parse_and_line_path():
    assert as_target([0.1, 0.2, 0.3]).orientation is None
    t7 = as_target(np.array([0.1, 0.2, 0.3, 2.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(t7.orientation, [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(FilicError):
        as_target([0.1, 0.2])
    assert not CartesianTarget(np.array([0.0, np.inf, 0.0])).is_finite()
    path = line_path(np.zeros(3), np.array([0.1, 0.0, 0.0]), 0.05, ramp_s=0.1)
    assert np.array_equal(path(-1.0), np.zeros(3))
    np.testing.assert_allclose(path(2.1), [0.1, 0.0, 0.0])  # 0.1 m at 5 cm/s with 0.1 s ramps: 2.1 s
    np.testing.assert_allclose(path(1.0)[0] - path(0.5)[0], 0.025)  # cruise at exactly 5 cm/s


def test_full_pose_targets_in_target_mode(airbot):
    from filic.control.ik import IKConfig, quat_to_mat, rotation_angle

    plant = Plant(airbot, profile="ideal")
    loop = ControlLoop(airbot, plant, LoopConfig(tare_ticks=0, ik=IKConfig(orientation="target")))
    obs = loop.start()
    w, x, y, z = obs.ee_quat
    half = np.radians(15.0) / 2  # 15 degrees about world z, applied on the left
    rz = np.array([np.cos(half), 0.0, 0.0, np.sin(half)])
    goal = np.array([
        rz[0] * w - rz[3] * z, rz[0] * x - rz[3] * y, rz[0] * y + rz[3] * x, rz[0] * z + rz[3] * w,
    ])
    target = np.concatenate([obs.ee_pos, goal])
    for _ in range(25):
        obs = loop.step_outer(target)
    assert rotation_angle(plant.tcp_pose()[1], quat_to_mat(goal)) < np.radians(0.5)
    assert np.linalg.norm(plant.tcp_pose()[0] - target[:3]) < 1e-3


class _FailingRobot(KinematicRobot):
    def send(self, command: MitCommand) -> None:
        super().send(command)
        if self.sent > 40:
            raise FilicError("joint 2 did not answer 3 commands in a row")

    def disable(self) -> None:
        self.disabled = True


def test_a_driver_error_disables_the_motors(airbot):
    robot = _FailingRobot(6, airbot.home_q_rad)
    loop = ControlLoop(airbot, robot, LoopConfig(tare_ticks=0, clock="wall"))
    loop.start()
    with pytest.raises(FilicError, match="did not answer"):
        for _ in range(10):
            loop.step_outer()
    assert robot.disabled and not loop.started


def test_a_tare_asked_for_mid_run_zeroes_a_steady_push_and_a_refused_one_keeps_the_last() -> None:
    """``request_tare``: the estimator tares again on the next host ticks' readings (between two episodes of a
    session); a tare that finds an impossible load keeps the previous one and says why."""
    import mujoco

    from filic.robots.config import TOOL_BODY

    config = RobotConfig.load("airbot_play")
    plant = Plant(config, profile="default")
    loop = ControlLoop(config, plant, LoopConfig(tare_load_body=TOOL_BODY))
    obs = loop.start()
    hold = obs.ee_pos.copy()
    tool = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, TOOL_BODY)
    plant.data.xfrc_applied[tool, :3] = [0.0, 0.0, -10.0]  # a steady 10 N down at the tool's centre of mass
    for _ in range(25):
        loop.step_outer(hold)
    assert loop.wrench[2] > 8.0  # read as a press (robot on environment)
    loop.request_tare()
    assert loop.tare_pending
    for _ in range(4):  # 25 host ticks of readings
        loop.step_outer(hold)
    assert not loop.tare_pending and loop.retares == 1 and loop.tare_error is None
    assert abs(loop.estimator.load_kg - 10.0 / 9.81) < 0.15  # the push taken for a load of about 1 kg
    loop.step_outer(hold)
    assert abs(loop.wrench[2]) < 1.0
    bias, load = loop.estimator.bias.copy(), loop.estimator.load_kg
    plant.data.xfrc_applied[tool, :3] = [0.0, 0.0, -100.0]  # 10 kg: more than a tare may take
    for _ in range(25):
        loop.step_outer(hold)
    loop.request_tare()
    for _ in range(4):
        loop.step_outer(hold)
    assert loop.retares == 1 and loop.tare_error is not None and "kg" in loop.tare_error
    assert loop.estimator.load_kg == load and np.array_equal(loop.estimator.bias, bias)
    with pytest.raises(FilicError, match="at least one reading"):
        loop.request_tare(0)
