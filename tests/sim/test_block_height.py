"""The task's block height perturbation (``PegInHoleConfig.perturb_height_m``, ``filic collect --block-height-mm``)."""

from __future__ import annotations

import numpy as np
import pytest

from filic.errors import FilicError
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M, PegInHoleConfig, PegInHoleTask
from filic.teleop.expert import ScriptedExpert


@pytest.fixture(scope="module")
def env():
    e = PegInHoleEnv(EnvConfig(render=False, task=PegInHoleConfig(perturb_height_m=0.003)))
    yield e
    e.close()


def _seed_with(env: PegInHoleEnv, raised: bool) -> int:
    """The first seed whose block sits more than 2 mm above (raised) or below its nominal height."""
    for seed in range(100):
        env.reset(seed=seed)
        if (env.task.block_dz > 0.002) if raised else (env.task.block_dz < -0.002):
            return seed
    raise AssertionError("no such seed in 100")


@pytest.mark.parametrize("raised", [True, False])
def test_the_peg_meets_the_moved_face_and_the_expert_inserts(env: PegInHoleEnv, raised: bool) -> None:
    seed = _seed_with(env, raised)
    obs, info = env.reset(seed=seed)
    top = env.task.block_top
    assert info["block_top_m"] == top and abs(top - BLOCK_TOP_M) > 0.002
    expert = ScriptedExpert(env.task, corrective=True, rng=np.random.default_rng(seed))
    first_contact_z = None
    for _ in range(env.cfg.task.max_steps):
        obs, _, done, truncated, info = env.step(expert.act(obs["observation.state"], obs["observation.wrench"]))
        if first_contact_z is None and np.linalg.norm(obs["observation.wrench_true"][:3]) >= 1.0:
            first_contact_z = float(info["tcp_true"][2])
        if done or truncated:
            break
    assert info["success"] and info["block_top_m"] == top
    assert first_contact_z is not None and abs(first_contact_z - top) < 0.0015  # on the face where it now is
    assert info["tcp_true"][2] < HOLE_BOTTOM_M + (top - BLOCK_TOP_M) + 0.001  # at the moved bottom
    touch = dict(expert.events)["touch"]
    assert 0 < touch < dict(expert.events)["insertion"]


def test_no_perturbation_draws_the_same_holes_as_before() -> None:
    """A 0 mm task draws nothing more (old seeds, old trials); a 3 mm one draws the same x, y and then z."""
    import mujoco

    from filic.sim.tasks.peg_in_hole import add_peg_in_hole

    spec = mujoco.MjSpec()
    add_peg_in_hole(spec)
    model = spec.compile()
    fixed, moved = PegInHoleTask(model), PegInHoleTask(model, PegInHoleConfig(perturb_height_m=0.003))
    a, b = fixed.reset(np.random.default_rng(5)), moved.reset(np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert fixed.block_dz == 0.0 and fixed.block_top == BLOCK_TOP_M and 0 < abs(moved.block_dz) <= 0.003
    tip = np.array([*b, HOLE_BOTTOM_M + moved.block_dz + 0.0005])
    assert moved.success(tip) and not moved.success(tip + np.array([0, 0, 0.001]))  # follows the bottom
    with pytest.raises(FilicError, match=r"0\.\.10 mm"):
        PegInHoleTask(model, PegInHoleConfig(perturb_height_m=0.02))
