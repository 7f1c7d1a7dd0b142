"""HardwareRobot end to end against simulated motors on a virtual CAN bus, and its checks before motion."""

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from filic.errors import FilicError
from filic.hardware.bus import MotorBus
from filic.hardware.mit_codec import Special, parse_special
from filic.hardware.robot import HardwareRobot
from filic.robots.config import RobotConfig
from filic.robots.interface import MitCommand, RobotInterface

MakeRig = Callable[..., Any]  # the make_rig fixture of conftest.py
N = 6
P_STEP = 25 / 65535  # position quantisation (rad) on +-12.5 rad


def hold(q: float = 0.0, kp: float = 20.0, kd: float = 1.0, tau_ff: float = 0.0) -> MitCommand:
    return MitCommand.hold(np.full(N, q), np.full(N, kp), np.full(N, kd), np.full(N, tau_ff))


def test_enable_send_read_tracks_the_target(make_rig: MakeRig) -> None:
    p0 = {i: 0.1 * i for i in range(1, 7)}
    rig = make_rig(p0_rad=p0)
    robot = rig.robot
    assert isinstance(rig.robot, RobotInterface)
    robot.enable()
    np.testing.assert_allclose(robot.read().q, list(p0.values()), atol=P_STEP)
    target = np.array([0.3, -0.5, 1.0, -1.5, 1.2, 0.0])
    command = MitCommand.hold(target, np.full(N, 20.0), np.full(N, 0.9))
    for _ in range(120):  # 0.48 s simulated; J = 0.01 kg m^2: w = 45 rad/s, damping ratio 1.0
        robot.send(command)
    state = robot.read()
    np.testing.assert_allclose(state.q, target, atol=5e-3)
    np.testing.assert_allclose(state.v, 0.0, atol=0.05)
    assert state.t > 0 and not robot.stale.any()
    robot.disable()
    assert not robot.enabled
    assert all(not m.enabled for m in rig.bank.motors.values())


def test_feed_forward_torque_reads_back_as_joint_torque(make_rig: MakeRig) -> None:
    rig = make_rig()
    rig.robot.enable()
    tau = np.array([1.0, -2.0, 3.0, 0.5, -1.0, 1.5])
    command = MitCommand(np.zeros(N), np.zeros(N), np.zeros(N), np.zeros(N), tau)
    for _ in range(5):
        rig.robot.send(command)
    state = rig.robot.read()
    np.testing.assert_allclose(state.tau, tau, atol=0.02)  # current / current_per_nm, two 12-bit steps
    # J = 0.01 kg m^2, 5 commands of 4 ms: v = tau / J * 0.02 s, within a torque step
    # (0.009 Nm -> 0.018 rad/s) and a velocity step (0.022 rad/s)
    np.testing.assert_allclose(state.v, tau / 0.01 * 0.02, atol=0.045)


def test_lost_reply_then_silent_motor(make_rig: MakeRig) -> None:
    rig = make_rig()
    robot = rig.robot
    robot.enable()
    rig.bank.drop_replies(4)
    robot.send(hold())
    assert robot.stale.tolist() == [False, False, False, True, False, False]
    assert robot.read().q.shape == (N,)  # the stale joint keeps its newest reading
    robot.send(hold())
    assert not robot.stale.any() and robot.lost_replies[3] == 1
    rig.bank.set_silent(2)
    robot.send(hold())
    robot.send(hold())
    assert robot.stale[1] and robot.lost_replies[1] == 2
    with pytest.raises(
        FilicError, match=r"joint 2 \(joint2, motor id 2\) did not answer 3 commands in a row"
    ):
        robot.send(hold())


def test_motor_that_never_answers_fails_enable_and_rests_the_others(make_rig: MakeRig) -> None:
    rig = make_rig()
    rig.bank.set_silent(3)
    with pytest.raises(FilicError, match=r"motor id 3\) did not answer enter-motor-mode within 500 ms"):
        rig.robot.enable()
    assert not rig.robot.enabled
    kinds = [parse_special(bytes(m.data)) for m in rig.sent()]
    assert kinds == [Special.ENTER] * N + [Special.EXIT] * N
    assert not rig.bank.motors[1].enabled
    with pytest.raises(FilicError, match="before enable"):
        rig.robot.send(hold())


def test_reply_from_unknown_motor_id(make_rig: MakeRig) -> None:
    rig = make_rig(reply_ids={6: 9})
    with pytest.raises(FilicError, match=r"first byte 0x19: Damiao id 9.*not in robot config 'airbot_play'"):
        rig.robot.enable()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("q_des", np.nan, "q_des is not finite"),
        ("tau_ff", np.inf, "tau_ff is not finite"),
        ("kd", np.nan, "kd is not finite"),
        (
            "kp",
            600.0,
            r"kp = 600 Nm/rad on joint 3 \(joint3, motor id 3\) is outside the motor's range 0..500",
        ),
        ("kd", 5.5, "kd = 5.5 Nm s/rad on joint 3 .* range 0..5"),
        ("kp", -1.0, "non-negative"),
        ("q_des", 13.0, r"q_des = 13 rad on joint 3 .* range -12.5..12.5"),
        ("v_des", 31.0, r"v_des = 31 rad/s on joint 3 .* range -45..45"),
    ],
)
def test_bad_command_never_reaches_the_bus(make_rig: MakeRig, field: str, value: float, message: str) -> None:
    rig = make_rig()
    rig.robot.enable()
    rig.sent()
    command = hold()
    getattr(command, field)[2] = value
    if field == "v_des":  # joint 4's motor (DM4310) has +-30 rad/s: 31 rad/s is only bad there
        getattr(command, field)[2] = 10.0
        getattr(command, field)[3] = value
        message = r"v_des = 31 rad/s on joint 4 .* range -30..30"
    with pytest.raises(FilicError, match=message):
        rig.robot.send(command)
    assert rig.sent() == []
    assert all(m.commands == 0 for m in rig.bank.motors.values())


def test_feed_forward_beyond_the_torque_range_saturates(make_rig: MakeRig) -> None:
    rig = make_rig()
    rig.robot.enable()
    rig.robot.send(hold(kp=0.0, kd=0.0, tau_ff=25.0))
    assert rig.robot.tau_ff_clamps == 1
    np.testing.assert_allclose(rig.robot.read().tau, [18, 18, 18, 10, 10, 10], atol=0.02)


def test_mismatched_joint_counts(make_rig: MakeRig, airbot: RobotConfig, channel: str) -> None:
    rig = make_rig()
    rig.robot.enable()
    short = MitCommand.hold(np.zeros(5), np.ones(5), np.ones(5))
    with pytest.raises(FilicError, match=r"q_des has shape \(5,\), expected \(6,\)"):
        rig.robot.send(short)
    assert airbot.motors is not None
    five = dataclasses.replace(
        airbot.motors,
        ids=(1, 2, 3, 4, 5),
        models=airbot.motors.models[:5],
        current_per_nm=airbot.motors.current_per_nm[:5],
        p_range_rad=airbot.motors.p_range_rad[:5],
        v_range_rad_s=airbot.motors.v_range_rad_s[:5],
        t_range_nm=airbot.motors.t_range_nm[:5],
    )
    with MotorBus(five, channel, "virtual") as bus:
        with pytest.raises(FilicError, match="6 joints but the bus drives 5 motors"):
            HardwareRobot(airbot, bus)
        with pytest.raises(FilicError, match="6 joints but 5 motor ids"):
            HardwareRobot(dataclasses.replace(airbot, motors=five), bus)
    swapped = dataclasses.replace(airbot.motors, ids=(2, 1, 3, 4, 5, 6))
    with MotorBus(swapped, channel, "virtual") as bus:
        with pytest.raises(FilicError, match=r"bus motor ids \[2, 1, 3, 4, 5, 6\] differ"):
            HardwareRobot(airbot, bus)
    with pytest.raises(FilicError, match="no \\[motors\\] section"):
        HardwareRobot.open(dataclasses.replace(airbot, motors=None), channel, "virtual")


def test_read_before_enable_is_a_clear_error(make_rig: MakeRig) -> None:
    with pytest.raises(FilicError, match="call enable\\(\\) first"):
        make_rig().robot.read()


def test_enable_survives_renderer_garbage_left_by_earlier_work(make_rig: MakeRig,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Renderers left in reference cycles (an environment held by a traceback, say) must be freed before the
    simulated motors start, not by a collection on their thread: there a renderer's GL context cannot be made
    current, and freeing one stalls the replies (0.1 s for a small one, about 0.7 s for a peg-in-hole environment's;
    a full CI run lost motors 2 to 6 this way).
    SimMotorBank.start() collects first; the young-generation collection forced on the bank's thread then finds
    nothing to free. (A full collection there costs 70 ms or more with torch loaded, which is why the rig's
    timeouts are 0.5 s; forcing one would test the heap's size, not the fix.)"""
    import gc

    import mujoco

    from filic.hardware import sim_motor
    from filic.sim.cameras import CameraRig

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><camera name='c'/></worldbody></mujoco>")
    handle = sim_motor.SimMotor.handle
    collected: list[int] = []

    def handle_collecting_once(self: sim_motor.SimMotor, data: bytes, reply_id: int | None = None) -> bytes:
        if self.spec.motor_id == 2 and not collected:  # an allocation on the bank's thread starts a collection
            collected.append(gc.collect(0))  # of the young objects, where the cycles below wait
        return handle(self, data, reply_id)

    monkeypatch.setattr(sim_motor.SimMotor, "handle", handle_collecting_once)
    gc.disable()  # no automatic collection on this thread before the rig starts: the garbage waits for the bank
    try:
        for _ in range(8):  # about 0.1 s each to free from the wrong thread: past the rig's 0.5 s timeout in all
            cycle: dict[str, Any] = {"cameras": CameraRig(model, ["c"], 16, 16, supersample=1)}
            cycle["self"] = cycle
            del cycle
        rig = make_rig()
        rig.robot.enable()
    finally:
        gc.enable()
    assert collected and not rig.robot.stale.any()
