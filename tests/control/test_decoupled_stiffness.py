"""Compliance decoupling: a joint stiffness matrix whose TCP force-to-translation compliance has no cross terms,
checked on the matrix and on the simulated loop (a push along z moves the tip along z only)."""

from __future__ import annotations

import numpy as np
import pytest

from filic.control.impedance import decoupled_stiffness
from filic.control.runtime import ControlLoop, LoopConfig
from filic.errors import FilicError
from filic.estimation.twin import DigitalTwin
from filic.robots.config import RobotConfig
from filic.sim.plant import Plant

PRESS_Q = np.array([0.0, -1.606, 1.063, -1.571, 1.028, 0.0])  # the AIRBOT Play over the peg-in-hole block (rad)


def _jacobian(robot: RobotConfig, q: np.ndarray) -> np.ndarray:
    twin = DigitalTwin(robot)
    twin.sync(q, np.zeros(robot.n_joints))
    return twin.jacobian()


@pytest.mark.parametrize("arm", ["airbot", "arm7"])
def test_the_force_to_translation_compliance_is_the_springs_diagonal(arm, request) -> None:
    robot: RobotConfig = request.getfixturevalue(arm)
    q = PRESS_Q if arm == "airbot" else robot.home_q_rad
    jac = _jacobian(robot, q)
    kp = np.asarray(robot.control.kp_nm_per_rad, dtype=float)
    springs = (jac[:3] / kp) @ jac[:3].T
    cross = springs - np.diag(np.diag(springs))
    assert np.abs(cross).max() > 0.05 * springs.max()  # the diagonal springs couple the axes here
    stiffness = decoupled_stiffness(jac, kp)
    compliance = jac[:3] @ np.linalg.solve(stiffness, jac[:3].T)
    np.testing.assert_allclose(compliance, np.diag(np.diag(springs)), atol=1e-9 * springs.max())
    np.testing.assert_allclose(stiffness, stiffness.T, atol=1e-9 * kp.max())
    assert np.linalg.eigvalsh(stiffness).min() > 0


def test_decoupled_stiffness_needs_positive_springs(airbot) -> None:
    with pytest.raises(FilicError, match="positive stiffness on every joint"):
        decoupled_stiffness(_jacobian(airbot, PRESS_Q), np.array([200.0, 200, 200, 40, 40, 0]))


def _tip_moves_under_a_push(airbot: RobotConfig, decoupling: bool) -> np.ndarray:
    """Hold the press pose on an ideal plant, push the TCP up with 5 N (environment on robot): the tip's motion (m)."""
    plant = Plant(airbot, profile="ideal")
    plant.set_joint_state(PRESS_Q)
    loop = ControlLoop(airbot, plant, LoopConfig(tare_ticks=0, compliance_decoupling=decoupling))
    obs = loop.start()
    body = plant.model.site_bodyid[plant.tcp_site]
    for _ in range(5):
        loop.step_outer(obs.ee_pos)
    before, _ = plant.tcp_pose()
    push = np.array([0.0, 0.0, 5.0])
    for _ in range(25):  # the push at the TCP: the force at the body's centre of mass plus its moment
        arm = plant.data.site_xpos[plant.tcp_site] - plant.data.xipos[body]
        plant.data.xfrc_applied[body] = [*push, *np.cross(arm, push)]
        loop.step_outer(obs.ee_pos)
    after, _ = plant.tcp_pose()
    return after - before


def test_a_push_along_z_moves_the_tip_along_z_only(airbot) -> None:
    joint = _tip_moves_under_a_push(airbot, decoupling=False)
    decoupled = _tip_moves_under_a_push(airbot, decoupling=True)
    assert joint[0] > 0.0015  # the joint springs: more than 1.5 mm along +x for 5 N up
    assert np.linalg.norm(decoupled[:2]) < 0.0002  # decoupled: under 0.2 mm sideways
    assert decoupled[2] == pytest.approx(joint[2], rel=0.1)  # as far along z as the joint springs give


def test_near_a_singularity_the_loop_falls_back_to_the_joint_springs(airbot, monkeypatch) -> None:
    jac = _jacobian(airbot, PRESS_Q)
    flat = jac.copy()
    flat[2] = flat[0]  # z moves exactly as x: the translation rows lose rank
    with pytest.raises(FilicError, match="near a singularity"):
        decoupled_stiffness(flat, np.asarray(airbot.control.kp_nm_per_rad))

    def singular(jacobian: np.ndarray, kp: np.ndarray) -> np.ndarray:
        return decoupled_stiffness(flat, kp)

    import filic.control.runtime as runtime

    monkeypatch.setattr(runtime, "decoupled_stiffness", singular)
    plant = Plant(airbot, profile="ideal")
    plant.set_joint_state(PRESS_Q)
    loop = ControlLoop(airbot, plant, LoopConfig(tare_ticks=0, compliance_decoupling=True))
    obs = loop.step_outer(loop.start().ee_pos)
    assert obs.holding is None and loop.last_command is not None
    np.testing.assert_array_equal(loop.last_command.kp, loop.gains.kp)
    assert [e.name for e in loop.safety.events] == ["decoupling_singular"]


def test_decoupling_with_a_joint_spring_off_is_refused_at_start(airbot) -> None:
    """A zero K would make every tick's decoupled stiffness fail; the loop says so once, when it is built."""
    plant = Plant(airbot, profile="ideal")
    config = LoopConfig(compliance_decoupling=True, kp_nm_per_rad=(200.0, 200.0, 200.0, 40.0, 40.0, 0.0))
    with pytest.raises(FilicError, match="compliance decoupling needs a positive stiffness"):
        ControlLoop(airbot, plant, config)
