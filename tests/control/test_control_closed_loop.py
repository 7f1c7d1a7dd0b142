"""Short closed-loop runs: free-space tracking, contact force vs the joint-stiffness prediction, a 7-DoF arm."""

from __future__ import annotations

import numpy as np
import pytest

from filic.control.ik import IKSolver
from filic.control.runtime import ControlLoop, LoopConfig
from filic.control.targets import CartesianTarget, ScriptedTrajectory, line_path
from filic.sim.plant import Plant


def _track(loop: ControlLoop, plant: Plant, path, seconds: float) -> np.ndarray:
    """Drive the path; |true TCP - path| (m) at every host tick."""
    src = ScriptedTrajectory(path)
    t0 = loop.t
    obs = loop.observation()
    errors = []
    for _ in range(round(seconds * 25)):
        loop.submit_target(src.next_target(obs))
        for _ in range(10):
            loop.host_tick()
            errors.append(np.linalg.norm(plant.tcp_pose()[0] - path(loop.t - t0)))
        obs = loop.observation()
    return np.asarray(errors)


def test_free_space_tracking_on_the_default_plant(airbot):
    plant = Plant(airbot, profile="default")
    loop = ControlLoop(airbot, plant)
    home = loop.start().ee_pos
    path = line_path(home, home + np.array([0.0, 0.04, 0.0]), 0.05)  # 4 cm at 5 cm/s
    err = _track(loop, plant, path, 1.0)
    assert np.sqrt(np.mean(err**2)) < 2e-3
    assert err.max() < 3e-3
    assert not loop.safety.events  # nothing tripped on a plain move


def test_robot_gains_track_worse_without_velocity_feedforward(airbot):
    # the paper's v_hat = 0 with the driver gains lags behind (documented in filic.control.tuning)
    results = {}
    for gains in ("robot", "tuned"):
        plant = Plant(airbot, profile="ideal")
        loop = ControlLoop(airbot, plant, LoopConfig(gains=gains))
        home = loop.start().ee_pos
        err = _track(loop, plant, line_path(home, home + np.array([0.0, 0.04, 0.0]), 0.05), 0.8)
        results[gains] = float(np.sqrt(np.mean(err**2)))
    assert results["tuned"] < results["robot"]


def test_contact_force_matches_the_joint_stiffness_prediction(airbot):
    plant = Plant(airbot, profile="default", scene=airbot.mjcf.parent / "scene.xml")
    ik = IKSolver(airbot)
    home, _ = ik.forward(airbot.home_q_rad)
    above = np.array([home[0], home[1], 0.004])
    q_above = ik.solve_static(CartesianTarget(above), airbot.home_q_rad).q
    plant.set_joint_state(q_above)  # start just above the desk (z = 0)
    loop = ControlLoop(airbot, plant)
    loop.start()
    depth = 0.01
    path = line_path(above, np.array([home[0], home[1], -depth]), 0.02)
    src = ScriptedTrajectory(path)
    obs = loop.observation()
    fz = []
    for _ in range(round(1.3 * 25)):
        loop.submit_target(src.next_target(obs))
        for _ in range(10):
            loop.host_tick()
            fz.append(plant.true_wrench()[2])
        obs = loop.observation()
    steady = -np.asarray(fz[-60:])  # N, downward push on the desk
    # prediction: K_x = (J K^-1 J^T)^-1 at the contact pose (the TCP is the peg tip), times the 1 cm
    loop.twin.sync(plant.q_true, np.zeros(6))
    jac = loop.twin.jacobian()
    k_x = np.linalg.inv((jac / loop.gains.kp) @ jac.T)
    predicted = k_x[2, 2] * depth
    assert abs(steady.mean() - predicted) < 0.1 * predicted
    assert steady.std() < 0.05 * predicted  # steady, no chatter
    assert -obs.wrench[2] == pytest.approx(steady.mean(), rel=0.15)  # the estimate sees it too


def test_a_seven_joint_arm_runs_the_same_loop(arm7):
    plant = Plant(arm7, profile="ideal")
    loop = ControlLoop(arm7, plant, LoopConfig(tare_ticks=0))
    home = loop.start().ee_pos
    path = line_path(home, home + np.array([0.03, 0.03, -0.02]), 0.05)
    err = _track(loop, plant, path, 1.6)  # 1.04 s of path, then settling
    assert err[-25:].max() < 1e-3  # settled on the end point
    assert np.sqrt(np.mean(err**2)) < 3e-3


def test_the_loop_tells_the_observer_of_each_commands_torque_step(airbot):
    """A fast move (0.25 m/s) on an exact twin, nothing touching: the momentum observer in the loop reads almost no
    force. Each command steps the motors' torque (the set-point is held between commands); told of the steps it reads
    a fraction of what it reads without them."""
    rms = {}
    for told in (True, False):
        plant = Plant(airbot, profile="ideal")
        loop = ControlLoop(airbot, plant, LoopConfig(estimator="momentum_observer"))
        if not told:
            loop.estimator.command_step = lambda delta: None  # type: ignore[method-assign]
        home = loop.start().ee_pos
        src = ScriptedTrajectory(line_path(home, home + np.array([0.0, 0.15, 0.0]), 0.25))
        forces = []
        obs = loop.observation()
        for _ in range(round(0.6 * 25)):
            loop.submit_target(src.next_target(obs))
            for _ in range(10):
                loop.host_tick()
                forces.append(np.linalg.norm(loop.wrench[:3]))
            obs = loop.observation()
        rms[told] = float(np.sqrt(np.mean(np.square(forces))))
    assert rms[True] < 0.5, rms
    assert rms[False] > 3 * rms[True], rms
