"""The tool's per-episode payload (``PegInHoleConfig.payload_kg``, ``filic collect --payload-g``): the plant carries
it, the digital twin does not, and only the estimator's tare at the episode's start takes it out of the wrench."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from filic.control.runtime import LOAD_SETTLE_S, LoopConfig
from filic.errors import FilicError
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.sim.tasks.peg_in_hole import PegInHoleConfig, PegInHoleTask, add_peg_in_hole


@pytest.fixture(scope="module")
def envs():
    bare = PegInHoleEnv(EnvConfig(render=False))
    loaded = PegInHoleEnv(EnvConfig(render=False, task=PegInHoleConfig(payload_kg=0.4)))
    yield bare, loaded
    bare.close()
    loaded.close()


def test_the_plant_carries_the_payload_and_only_the_wrench_is_tared(envs) -> None:
    bare, loaded = envs
    tool = mujoco.mj_name2id(loaded.plant.model, mujoco.mjtObj.mjOBJ_BODY, "tool")
    draws = []
    for seed in range(20):
        _, info = loaded.reset(seed=seed)
        draws.append(info["payload_kg"])
        assert loaded.plant.model.body_mass[tool] == pytest.approx(bare.plant.model.body_mass[tool] + draws[-1])
    assert 0.0 <= min(draws) and max(draws) <= 0.4 and len(set(draws)) == 20
    seed = int(np.argmax(draws))  # the heaviest of the twenty
    heavy = draws[seed]
    obs_bare, info_bare = bare.reset(seed=seed)
    obs_heavy, info_heavy = loaded.reset(seed=seed)
    np.testing.assert_array_equal(info_bare["hole_xy"], info_heavy["hole_xy"])  # the payload is drawn last
    assert info_bare["payload_kg"] == 0.0
    twin = loaded.loop.twin.model
    assert twin.body_mass[mujoco.mj_name2id(twin, mujoco.mjtObj.mjOBJ_BODY, "tool")] == pytest.approx(
        bare.plant.model.body_mass[tool])  # the twin never hears of it
    # held at the start for 0.4 s: the joints hold the extra weight, a vertical force of about m g at the tool;
    # the estimate, tared at the episode's start, takes most of it out (the tare comes two ticks in, while the arm
    # still sags and rings under the load the feed-forward does not know, which leaves a part, mostly in x)
    hold = obs_bare["observation.state"][:3].astype(float).copy()
    for _ in range(10):
        obs_bare, *_ = bare.step(hold)
        obs_heavy, *_ = loaded.step(hold)
    shift = obs_heavy["observation.effort"] - obs_bare["observation.effort"]
    twin_of_loop = loaded.loop.twin
    twin_of_loop.sync(obs_heavy["observation.joint_pos"].astype(float), np.zeros(twin_of_loop.n))
    weight_torque = twin_of_loop.jacobian()[:3].T @ np.array([0.0, 0.0, heavy * 9.81])  # the tool points down
    assert np.abs(shift).max() > 0.5 and np.abs(shift).max() == pytest.approx(np.abs(weight_torque).max(), rel=0.25)
    gap = obs_heavy["observation.wrench"][:3] - obs_bare["observation.wrench"][:3]
    assert abs(gap[2]) < 0.2 * heavy * 9.81 and np.linalg.norm(gap) < 0.6 * heavy * 9.81


def test_no_payload_draws_the_same_episodes_and_bad_payloads_are_refused() -> None:
    spec = mujoco.MjSpec()
    add_peg_in_hole(spec)
    model = spec.compile()  # the block alone: no tool body
    bare = PegInHoleTask(model)
    a = bare.reset(np.random.default_rng(3))
    assert bare.payload_kg == 0.0
    with pytest.raises(FilicError, match="tool body"):
        PegInHoleTask(model, PegInHoleConfig(payload_kg=0.1))
    with pytest.raises(FilicError, match=r"0\.\.1000 g"):
        PegInHoleTask(model, PegInHoleConfig(payload_kg=1.5))
    np.testing.assert_array_equal(a, PegInHoleTask(model).reset(np.random.default_rng(3)))


def test_the_load_tare_follows_the_payload_where_the_joint_tare_does_not() -> None:
    """``EnvConfig(tare_load=True)``: after the arm has come to rest under the load (LOAD_SETTLE_S), the estimator
    identifies the payload at the tare (exactly on the ideal plant; on the default one the twin's link-mass errors
    come with it) and, after a move through free air, its estimate stays nearer the plant's truth (no contact: 0)
    than the fixed joint tare's, on the same episode."""
    task = PegInHoleConfig(payload_kg=0.8)
    _, info = PegInHoleEnv(EnvConfig(profile="ideal", render=False, tare_load=True, task=task)).reset(seed=4)
    assert info["tare_load_kg"] == pytest.approx(info["payload_kg"], rel=0.03)
    joint, load = (PegInHoleEnv(EnvConfig(render=False, tare_load=t, task=task)) for t in (False, True))
    errors, seed = [], 4  # a heavy draw (0.78 kg)
    for env in (joint, load):
        obs, info = env.reset(seed=seed)
        start = obs["observation.state"][:3].astype(float).copy()
        goal = start + np.array([-0.06, 0.08, 0.08])
        for k in range(50):
            obs, *_ = env.step(start + (goal - start) * min(1.0, (k + 1) / 35))
        errors.append(np.linalg.norm(obs["observation.wrench"][:3] - obs["observation.wrench_true"][:3]))
        env.close()
    assert info["payload_kg"] > 0.6 and info["tare_load_kg"] == pytest.approx(info["payload_kg"], rel=0.12)
    assert errors[1] < 0.4 * errors[0]
    with pytest.raises(FilicError, match="hold before the tare"):
        PegInHoleEnv(EnvConfig(render=False, tare_settle_s=-1.0))
    # the loop's own default, for any robot: 2 ticks before the joint tare, LOAD_SETTLE_S before a load tare
    assert LoopConfig().settle() == 2 and LoopConfig(tare_load_body="tool").settle() == round(LOAD_SETTLE_S * 250)
    assert LoopConfig(tare_load_body="tool", settle_ticks=5).settle() == 5
    with pytest.raises(FilicError, match="settle_ticks >= 1"):
        LoopConfig(settle_ticks=0).validate()


def test_the_load_fed_forward_holds_the_arm_up() -> None:
    """``load_feedforward``: after the load tare the inner loop also holds the identified load, so the TCP no
    longer sags under it (0.8 kg draw: several mm without, under 1.5 mm with); it needs the load tare."""
    task = PegInHoleConfig(payload_kg=0.8)
    sag = []
    for feed in (False, True):
        env = PegInHoleEnv(EnvConfig(render=False, tare_load=True, load_feedforward=feed, task=task))
        _, info = env.reset(seed=4)
        target = np.array(task.start_tcp_m)
        for _ in range(25):
            *_, step = env.step(target)
        sag.append(1000 * np.linalg.norm(step["tcp_true"] - target))
        env.close()
    assert info["payload_kg"] > 0.6 and sag[0] > 3.0 and sag[1] < 1.5
    with pytest.raises(FilicError, match="needs a load tare"):
        LoopConfig(load_feedforward=True).validate()
