"""The inner loop's Coulomb feed-forward: its law, its errors, and that it shrinks the friction deadband."""

from __future__ import annotations

import numpy as np
import pytest

from filic.control.bench import deadband
from filic.control.friction_compensation import FrictionCompensation
from filic.control.runtime import LoopConfig
from filic.errors import FilicError
from filic.estimation.calibration import calibrate_plant
from filic.estimation.friction import FrictionModel
from filic.robots.config import RobotConfig
from filic.sim.env import EnvConfig, PegInHoleEnv


def test_law_pulls_towards_the_set_point_and_saturates_at_the_level() -> None:
    friction = FrictionModel(np.array([0.4, 0.2, 0.0]), np.zeros(3))
    kp = np.array([200.0, 40.0, 40.0])
    fc = FrictionCompensation.from_friction(friction, kp, fraction=0.8, band=0.5)
    np.testing.assert_allclose(fc.level_nm, [0.32, 0.16, 0.0])
    np.testing.assert_allclose(fc.width_rad[:2], [0.5 * 0.4 / 200, 0.5 * 0.2 / 40])
    q = np.zeros(3)
    far = fc.torque(np.array([0.1, -0.1, 0.1]), q)
    np.testing.assert_allclose(far, [0.32, -0.16, 0.0], atol=1e-9)  # the sign of q_hat - q, at the level
    assert np.all(fc.torque(q, q) == 0.0)
    one_width = fc.torque(fc.width_rad * np.array([1, 1, 0]), q)
    np.testing.assert_allclose(one_width[:2], fc.level_nm[:2] * np.tanh(1.0))


@pytest.mark.parametrize("fraction, band", [(-0.1, 0.5), (1.5, 0.5), (float("nan"), 0.5), (0.5, 0.0)])
def test_bad_settings_are_refused(fraction: float, band: float) -> None:
    friction = FrictionModel(np.array([0.4]), np.zeros(1))
    with pytest.raises(FilicError, match="friction compensation"):
        FrictionCompensation.from_friction(friction, np.array([100.0]), fraction, band)


def test_loop_needs_a_calibration_for_it() -> None:
    with pytest.raises(FilicError, match="needs an estimator calibration"):
        LoopConfig(friction_compensation=0.5).validate()
    with pytest.raises(FilicError, match="stiction band needs"):
        LoopConfig(estimator_stiction=True).validate()
    with pytest.raises(FilicError, match=r"in 0\.\.1"):
        LoopConfig(friction_compensation=2.0).validate()


def test_feed_forward_shrinks_the_deadband_on_the_plant() -> None:
    """On the default plant (friction up to 0.47 Nm, which the twin lacks) a target re-led 0.3 mm below the tip
    leaves the arm standing without the term (friction holds the springs) and moves it with the term."""
    robot = RobotConfig.load("airbot_play")
    calibration = calibrate_plant(robot, "default")
    sink = {c: deadband(robot, "default", LoopConfig(calibration=calibration, friction_compensation=c),
                        leads_mm=(0.3,))["sink_mm_per_tick"][0] for c in (0.0, 1.0)}
    assert sink[0.0] < 0.05 * 0.3 and sink[1.0] > 0.3 * 0.3


def test_env_runs_the_term_in_the_mit_command() -> None:
    env = PegInHoleEnv(EnvConfig(render=False, friction_compensation=1.0))
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        obs, *_ = env.step(obs["observation.state"] - np.array([0.0, 0.0, 0.001]))
    loop = env.loop
    assert loop is not None and loop.friction_ff is not None and loop.last_command is not None
    # the term rides in the MIT command's tau_ff, on top of the twin's gravity + Coriolis
    extra = loop.last_command.tau_ff - loop.feedforward.tau
    np.testing.assert_allclose(extra, loop.friction_ff.torque(loop.last_command.q_des, loop.state.q), atol=1e-9)
    assert np.any(np.abs(extra) > 0.05)


def test_env_turns_the_estimators_stiction_band_on() -> None:
    env = PegInHoleEnv(EnvConfig(render=False, estimator_stiction=True))
    env.reset(seed=0)
    assert env.loop is not None and env.loop.estimator.stiction and env.loop.estimator.friction is not None
