import numpy as np
import pytest

from filic.errors import FilicError
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M
from filic.teleop.expert import ScriptedExpert


@pytest.fixture(scope="module")
def env():
    e = PegInHoleEnv(EnvConfig(image_hw=(32, 48)))
    yield e
    e.close()


def test_reset_is_seeded_and_perturbs_the_hole(env):
    _, a = env.reset(seed=3)
    _, b = env.reset(seed=3)
    _, c = env.reset(seed=4)
    np.testing.assert_array_equal(a["hole_xy"], b["hole_xy"])
    assert not np.allclose(a["hole_xy"], c["hole_xy"])
    assert np.all(np.abs(c["hole_xy"] - np.array([0.36, 0.0])) <= 0.001)


def test_observation_keys_images_and_start_pose(env):
    obs, _ = env.reset(seed=0)
    assert obs["observation.images.eye_arm"].shape == (32, 48, 3)
    assert obs["observation.images.eye_arm"].dtype == np.uint8
    assert obs["observation.images.eye_side"].std() > 5  # a real picture, not a blank frame
    np.testing.assert_allclose(obs["observation.state"], [0.30, 0.0, 0.10], atol=2e-3)
    # the hole is slightly below and in front of the peg
    assert obs["observation.state"][2] > BLOCK_TOP_M and obs["observation.state"][0] < 0.36


def test_success_test_is_geometric(env):
    env.reset(seed=0)
    hole = env.task.hole_xy
    assert env.task.success(np.array([hole[0], hole[1], HOLE_BOTTOM_M + 0.0005]))
    assert not env.task.success(np.array([hole[0], hole[1], HOLE_BOTTOM_M + 0.003]))
    assert not env.task.success(np.array([hole[0] + 0.006, hole[1], HOLE_BOTTOM_M]))


@pytest.mark.parametrize("corrective", [False, True])
def test_expert_inserts_and_corrections_show_in_the_force(env, corrective):
    obs, _ = env.reset(seed=11)
    expert = ScriptedExpert(env.task, corrective, np.random.default_rng(1))
    forces = []
    for _ in range(300):
        action = expert.act(obs["observation.state"], obs["observation.wrench"])
        obs, _, terminated, truncated, info = env.step(action)
        forces.append(-obs["observation.wrench"][2])
        if terminated or truncated:
            break
    assert info["success"]
    names = [e[0] for e in expert.events]
    if corrective:
        assert names[:2] == ["touch", "correction"] and "insertion" in names
        touch = expert.events[0][1]
        assert max(forces[touch - 1 : touch + 5]) > 3.0  # the touch is visible as a press force
    else:
        assert "touch" not in names and names == ["insertion"]


@pytest.mark.parametrize("corrective", [False, True])
def test_expert_command_never_stands_still_before_contact(env, corrective):
    """A demonstrator that stops above the block teaches a policy that sees its own motion to stay stopped."""
    obs, _ = env.reset(seed=12)
    expert = ScriptedExpert(env.task, corrective, np.random.default_rng(2))
    targets, phases = [], []
    for _ in range(300):
        action = expert.act(obs["observation.state"], obs["observation.wrench"])
        targets.append(action)
        phases.append(expert.phase)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    assert info["success"]
    free = [k for k, p in enumerate(phases) if p in ("approach", "align", "descend")]
    assert "align" in phases
    steps = np.linalg.norm(np.diff(np.array(targets)[free], axis=0), axis=1)
    assert steps.min() > 1e-4  # at least 0.1 mm per 40 ms tick, every tick until the peg meets the block


def test_step_before_reset_is_an_error():
    e = PegInHoleEnv(EnvConfig(render=False))
    with pytest.raises(FilicError, match="reset"):
        e.step(np.zeros(3))


def test_episodes_repeat_whatever_ran_before(env):
    """Seeded episodes are identical after other episodes: what eval's worker-count determinism rests on."""

    def rollout(e, seed):
        obs, _ = e.reset(seed=seed)
        out = []
        for k in range(8):
            obs, *_ = e.step(obs["observation.state"] + np.array([0.002 * k, 0.0, -0.001 * k]))
            out.append(np.concatenate([obs["observation.wrench"], obs["observation.effort"]]))
        return np.array(out)

    first = rollout(env, 21)
    rollout(env, 5)
    np.testing.assert_array_equal(rollout(env, 21), first)


def test_camera_pixels_average_their_supersamples(env):
    """A supersampled pixel is the rounded mean of the point samples it covers (area integration)."""
    from filic.sim.cameras import CameraRig

    env.reset(seed=2)
    assert env.cameras.supersample == 2  # the default camera model
    fine = CameraRig(env.plant.model, ("eye_arm",), 64, 96, supersample=1)
    try:
        points = fine.render(env.plant.data)["eye_arm"].astype(np.int64)
    finally:
        fine.close()
    pixels = env.cameras.render(env.plant.data)["eye_arm"].astype(np.int64)
    expected = (points.reshape(32, 2, 48, 2, 3).sum(axis=(1, 3)) + 2) // 4
    np.testing.assert_array_equal(pixels, expected)
    assert len(np.unique(pixels)) > len(np.unique(points[::2, ::2]))  # the edges gain intermediate grey levels


def test_camera_supersample_out_of_range_is_an_error(env):
    from filic.sim.cameras import CameraRig

    with pytest.raises(FilicError, match="supersample"):
        CameraRig(env.plant.model, ("eye_arm",), 32, 48, supersample=0)


def test_wrist_camera_field_of_view_is_set_per_environment(env):
    """``wrist_fovy_deg`` narrows the wrist camera only (the side camera's picture stays); None keeps the robot
    file's; an impossible angle is a one-line error."""
    from filic.sim.env import wrist_fovy_of_robot

    assert env.wrist_fovy_deg == wrist_fovy_of_robot()  # None: the robot file's
    narrow = PegInHoleEnv(EnvConfig(image_hw=(32, 48), wrist_fovy_deg=30.0, calibrate=False))
    try:
        assert narrow.wrist_fovy_deg == 30.0
        a, _ = env.reset(seed=4)
        b, _ = narrow.reset(seed=4)
        np.testing.assert_array_equal(a["observation.images.eye_side"], b["observation.images.eye_side"])
        assert np.abs(a["observation.images.eye_arm"].astype(int) - b["observation.images.eye_arm"]).mean() > 5
    finally:
        narrow.close()
    with pytest.raises(FilicError, match="field of view"):
        PegInHoleEnv(EnvConfig(render=False, calibrate=False, wrist_fovy_deg=0.0))
