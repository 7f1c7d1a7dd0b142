"""The hole's draw in x and y (``PegInHoleConfig.perturb_m``, ``filic collect --hole-range-mm``)."""

from __future__ import annotations

import numpy as np
import pytest

from filic.errors import FilicError
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.sim.tasks.peg_in_hole import PegInHoleConfig
from filic.teleop.expert import ScriptedExpert


def test_a_wide_draw_moves_the_block_the_camera_and_the_expert_still_inserts() -> None:
    """With +-30 mm the holes spread over the range (not the 1 mm default's), the block body is where the task
    says, the side camera still looks at it, and the scripted expert inserts at a far hole."""
    import mujoco

    env = PegInHoleEnv(EnvConfig(render=False, task=PegInHoleConfig(perturb_m=0.03)))
    try:
        nominal = np.array(PegInHoleConfig().hole_xy_m)
        offsets = np.array([env.reset(seed=s)[1]["hole_xy"] - nominal for s in range(40)])
        assert np.all(np.abs(offsets) <= 0.03) and np.max(np.abs(offsets)) > 0.02
        seed = int(np.argmax(np.linalg.norm(offsets, axis=1)))
        obs, _ = env.reset(seed=seed)
        model, data = env.plant.model, env.plant.data
        block = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hole_block")
        np.testing.assert_allclose(data.xpos[block][:2], env.task.hole_xy, atol=1e-9)
        cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "eye_side")
        view = -data.cam_xmat[cam].reshape(3, 3)[:, 2]  # the camera looks along its -z
        to_block = data.xpos[block] - data.cam_xpos[cam]
        assert np.dot(view, to_block / np.linalg.norm(to_block)) > 0.999
        expert = ScriptedExpert(env.task, corrective=True, rng=np.random.default_rng(seed))
        for _ in range(env.cfg.task.max_steps):
            obs, _, done, truncated, info = env.step(expert.act(obs["observation.state"], obs["observation.wrench"]))
            if done or truncated:
                break
        assert info["success"] and np.linalg.norm(info["hole_xy"] - nominal) > 0.02
    finally:
        env.close()


def test_a_draw_beyond_50_mm_is_refused_in_one_line() -> None:
    with pytest.raises(FilicError, match=r"hole.s draw must be 0\.\.50 mm"):
        PegInHoleEnv(EnvConfig(render=False, task=PegInHoleConfig(perturb_m=0.06)))
