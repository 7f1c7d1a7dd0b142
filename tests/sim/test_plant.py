import numpy as np
import pytest

from filic.errors import FilicError
from filic.estimation.twin import DigitalTwin
from filic.robots.config import RobotConfig
from filic.robots.interface import MitCommand
from filic.sim.plant import GRAVITY, Payload, Plant
from filic.sim.profiles import MismatchProfile


@pytest.fixture(scope="module")
def robot():
    return RobotConfig.load("airbot_play")


def test_mit_law_runs_in_the_physics_step(robot):
    """With the arm clamped still, the motor torque equals kp (q_des - q) + kd (v_des - v) + tau_ff."""
    plant = Plant(robot, profile="ideal")
    plant.enable()
    q = plant.q_true
    cmd = MitCommand(
        q_des=q + 0.01,
        v_des=np.full(6, 0.1),
        kp=np.full(6, 50.0),
        kd=np.full(6, 2.0),
        tau_ff=np.linspace(-1, 1, 6),
    )
    plant.send(cmd)
    plant.step(1)
    expected = np.clip(cmd.law(plant.data.qpos[plant.qadr], plant.data.qvel[plant.vadr]), -8, 8)
    # one step later the law was evaluated at the state before the step: compare at the current state
    mujoco_force = plant.data.actuator_force[plant.act]
    assert np.all(np.abs(mujoco_force - expected) < 0.6)  # state moved a little during the step
    # exact check: recompute the actuator force at the current state
    import mujoco

    mujoco.mj_forward(plant.model, plant.data)
    law = cmd.law(plant.data.qpos[plant.qadr], plant.data.qvel[plant.vadr])
    np.testing.assert_allclose(
        plant.data.actuator_force[plant.act],
        np.clip(law, -robot.control.torque_limit_nm, robot.control.torque_limit_nm),
        atol=1e-9,
    )


def test_torque_constant_error_and_measurement(robot):
    """The joint receives (1 + e) * law; the motor reports the law (its current reading)."""
    prof = MismatchProfile(name="kt", torque_constant_error=(0.0, 0.1, 0.0, 0.0, 0.0, 0.0))
    plant = Plant(robot, profile=prof)
    plant.enable()
    cmd = MitCommand.hold(plant.q_true, np.zeros(6), np.zeros(6), np.array([0, 2.0, 0, 0, 0, 0]))
    plant.send(cmd)
    import mujoco

    mujoco.mj_forward(plant.model, plant.data)
    assert plant.data.qfrc_actuator[plant.vadr[1]] == pytest.approx(2.2)
    assert plant.read().tau[1] == pytest.approx(2.0)


def test_torque_clamped_at_motor_limit(robot):
    plant = Plant(robot, profile="ideal")
    plant.enable()
    plant.send(MitCommand.hold(plant.q_true, np.zeros(6), np.zeros(6), np.full(6, 100.0)))
    import mujoco

    mujoco.mj_forward(plant.model, plant.data)
    np.testing.assert_allclose(plant.read().tau, robot.control.torque_limit_nm)


def test_default_profile_readings_are_quantised_and_noisy(robot):
    plant = Plant(robot, profile="default", seed=1)
    plant.enable()
    a, b = plant.read(), plant.read()
    quantum = plant.profile.position_quantum_rad
    np.testing.assert_allclose(a.q / quantum, np.round(a.q / quantum), atol=1e-6)
    assert not np.allclose(a.tau, b.tau)  # fresh noise each reading
    # the twin is nominal: the plant's link masses differ
    twin = DigitalTwin(robot)
    assert not np.allclose(plant.model.body_mass[: twin.model.nbody], twin.model.body_mass)


def test_hanging_payload_truth_reads_plus_mg(robot):
    """Sign convention: a mass hanging from the tool is held up by the robot, f_z = +m g."""
    plant = Plant(robot, profile="ideal", payloads=[Payload(1.5)])
    _settle(plant, robot)
    truth = plant.true_wrench()
    np.testing.assert_allclose(truth[:3], [0, 0, 1.5 * GRAVITY], atol=0.02)  # residual sway of the PD hold
    np.testing.assert_allclose(truth[3:], 0.0, atol=2e-3)  # centre of mass at the TCP


def test_offset_payload_truth_torque(robot):
    plant = Plant(robot, profile="ideal", payloads=[Payload(1.0, offset_m=(0.05, 0.0, 0.0))])
    _settle(plant, robot)
    _, rot = plant.tcp_pose()
    arm = rot @ np.array([0.05, 0.0, 0.0])
    expected_torque = np.cross(arm, [0.0, 0.0, GRAVITY])  # robot exerts +m g at the COM
    np.testing.assert_allclose(plant.true_wrench()[3:], expected_torque, atol=2e-3)


def _settle(plant, robot, seconds=3.0):
    from filic.estimation.hold import JointHold

    hold = JointHold(plant, DigitalTwin(robot), robot.home_q_rad)
    for _ in range(int(seconds * 250)):
        hold.tick()


def test_bad_input(robot):
    plant = Plant(robot, profile="ideal")
    with pytest.raises(FilicError, match="not enabled"):
        plant.send(MitCommand.hold(np.zeros(6), np.zeros(6), np.zeros(6)))
    plant.enable()
    with pytest.raises(FilicError, match="shape"):
        plant.send(MitCommand.hold(np.zeros(5), np.zeros(5), np.zeros(5)))
    bad = MitCommand.hold(np.zeros(6), np.zeros(6), np.zeros(6))
    bad.tau_ff[2] = np.nan
    with pytest.raises(FilicError, match="not finite"):
        plant.send(bad)
    with pytest.raises(FilicError, match="unknown plant profile"):
        Plant(robot, profile="nope")
    with pytest.raises(FilicError, match="payload mass"):
        Plant(robot, payloads=[Payload(-1.0)])


def test_true_wrench_window_is_the_mean_and_peak_of_every_physics_step(robot):
    """A force pulse on the tool for 20 of 80 physics steps: the window's mean is the mean of the 80 steps' true
    wrenches, its peak the largest of them."""
    import mujoco

    plant = Plant(robot, profile="ideal", payloads=[Payload(1.0, offset_m=(0.05, 0.0, 0.0))])
    _settle(plant, robot)
    tool = plant.model.site_bodyid[plant.tcp_site]
    plant.track_true_wrench()
    per_step = []
    for k in range(80):
        plant.data.xfrc_applied[tool, :3] = [0.0, 5.0, 0.0] if k < 20 else 0.0
        plant.step(1)
        per_step.append(plant.true_wrench())
    window = plant.true_wrench_window()
    assert window is not None
    mean, peak = window
    np.testing.assert_allclose(mean, np.mean(per_step, axis=0), atol=1e-9)
    assert mean[1] < -0.5  # the robot pushes back on what pushes it (less the payload's inertia)
    assert peak == pytest.approx(max(np.linalg.norm(w[:3]) for w in per_step), rel=1e-9)
    assert plant.true_wrench_window() is None  # the window starts again, empty
    plant.track_true_wrench(False)
    plant.step(8)
    assert plant.true_wrench_window() is None
    mujoco.mj_resetData(plant.model, plant.data)
