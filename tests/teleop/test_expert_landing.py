"""The scripted expert's gentle landing (``ExpertConfig(landing_speed=...)``, ``filic collect --expert-set``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from filic.errors import FilicError
from filic.eval.landing import landing
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M
from filic.teleop.expert import OUTER_DT, ExpertConfig, ScriptedExpert, expert_config

HOLE = np.array([0.36, 0.0])


def _descent_targets(config: ExpertConfig) -> np.ndarray:
    """The command heights (m) of a single-shot expert whose arm tracks every target, until it inserts."""
    task = SimpleNamespace(hole_xy=HOLE.copy(), block_top=BLOCK_TOP_M, hole_bottom=np.array([*HOLE, HOLE_BOTTOM_M]))
    expert = ScriptedExpert(task, corrective=False, rng=np.random.default_rng(3), config=config)
    tip, heights = np.array([0.30, 0.0, 0.10]), []
    for _ in range(400):
        target = expert.act(tip, np.zeros(6))
        if expert.phase == "descend":
            heights.append(target[2])
        if expert.phase == "insert":
            return np.array(heights)
        tip = target.copy()
    raise AssertionError(f"the expert never inserted (phase {expert.phase})")


def test_the_command_slows_to_the_landing_speed_over_the_face_only() -> None:
    default = _descent_targets(ExpertConfig())
    gentle = _descent_targets(ExpertConfig(landing_speed=0.005, landing_height_m=0.003))
    band = (gentle[:-1] > BLOCK_TOP_M - 0.001) & (gentle[:-1] <= BLOCK_TOP_M + 0.003)
    drops = -np.diff(gentle)
    assert band.sum() >= 5
    np.testing.assert_allclose(drops[band], 0.005 * OUTER_DT, rtol=1e-6)
    assert np.all(drops[~band] > 0.015 * OUTER_DT)  # the rest of the descent at 2 cm/s (the last step: what's left)
    assert np.all(-np.diff(default) > 0.015 * OUTER_DT - 1e-12)
    assert len(gentle) - len(default) >= 0.6 * band.sum()  # the slower band costs ticks


def test_expert_settings_are_checked_in_one_line() -> None:
    assert expert_config("spiral", {"landing_speed": 0.005}).landing_speed == 0.005
    assert expert_config(overrides={"corrective_aim_error_m": [0.001, 0.002]}).corrective_aim_error_m == (0.001, 0.002)
    for overrides, words in (({"landing_sped": 0.005}, "no setting 'landing_sped'"),
                             ({"landing_speed": "slow"}, "takes a number"),
                             ({"landing_speed": True}, "takes a number"),
                             ({"corrective_aim_error_m": [0.001]}, "a list of 2 numbers"),
                             ({"search": "spiral"}, "--expert-search"),
                             ({"landing_speed": 0.05}, "landing_speed must be in"),
                             ({"landing_speed": 0.0}, "landing_speed must be in"),
                             ({"descend_speed": float("nan")}, "takes a number"),
                             ({"descend_speed": -0.01}, "speeds must be positive"),
                             ({"landing_height_m": 0.5}, "landing_height_m must be in")):
        with pytest.raises(FilicError, match=words):
            expert_config("direct", overrides)


def _landing_speed(env: PegInHoleEnv, seed: int, config: ExpertConfig) -> float:
    """The peg's speed (mm/s) just before it first touches, a corrective episode without DART noise."""
    obs, _ = env.reset(seed=seed)
    expert = ScriptedExpert(env.task, corrective=True, rng=np.random.default_rng(seed), config=config)
    heights, forces = [float(obs["observation.state"][2])], [0.0]
    for _ in range(150):
        obs, *_ = env.step(expert.act(obs["observation.state"], obs["observation.wrench"]))
        heights.append(float(obs["observation.state"][2]))
        forces.append(float(np.linalg.norm(obs["observation.wrench_true"][:3])))
        if expert.phase == "search":
            break
    speed = landing(heights, forces)["speed_mm_s"]
    assert speed is not None, "the peg never touched"
    return speed


def test_the_peg_lands_gently_in_the_simulated_loop() -> None:
    env = PegInHoleEnv(EnvConfig(render=False, friction_compensation=1.0))
    try:
        plain = _landing_speed(env, 4, ExpertConfig())
        gentle = _landing_speed(env, 4, ExpertConfig(landing_speed=0.005))
    finally:
        env.close()
    assert plain > 12.0 and gentle < 9.0, (plain, gentle)
