"""The scripted expert's blind search (``ExpertConfig(search="spiral")``, ``filic collect --expert-search spiral``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from filic.control.contact_search import spiral_offset
from filic.errors import FilicError
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M
from filic.teleop.expert import ExpertConfig, ScriptedExpert

HOLE = np.array([0.36, 0.0])
PRESS = np.array([0, 0, -5.0, 0, 0, 0])  # 5 N down: a touch at the face, and a press the search keeps


def _fake_task() -> SimpleNamespace:
    return SimpleNamespace(hole_xy=HOLE.copy(), block_top=BLOCK_TOP_M, hole_bottom=np.array([*HOLE, HOLE_BOTTOM_M]))


def _on_the_face(search: str, hole: np.ndarray = HOLE, seed: int = 5) -> tuple[ScriptedExpert, np.ndarray]:
    """A corrective expert driven (its arm tracking every target) until its peg lands on the face."""
    task = _fake_task()
    task.hole_xy = hole.copy()
    expert = ScriptedExpert(task, corrective=True, rng=np.random.default_rng(seed),
                            config=ExpertConfig(search=search))
    tip = np.array([0.30, 0.0, 0.10])
    for _ in range(300):
        target = expert.act(tip, PRESS if tip[2] <= BLOCK_TOP_M + 0.0005 else np.zeros(6))
        tip = np.array([*target[:2], max(target[2], BLOCK_TOP_M)])  # the face holds the peg up
        if expert.phase == "search":
            return expert, tip
    raise AssertionError(f"the peg never touched (phase {expert.phase})")


def test_the_blind_search_spirals_around_where_it_touched_whatever_the_hole() -> None:
    """The targets are the touch target plus the shared spiral, the same wherever the hole is: the expert no
    longer uses what it sees of the hole's side. The direct search heads for the hole instead."""
    paths = []
    for hole in (HOLE, HOLE + np.array([0.0, 0.002])):
        expert, tip = _on_the_face("spiral", hole)
        centre = expert.target[:2].copy()
        targets = [expert.act(tip, PRESS) for _ in range(40)]
        assert expert.phase == "search"
        for k, t in enumerate(targets):
            np.testing.assert_allclose(t[:2] - centre, spiral_offset(k), atol=1e-12)
            assert t[2] == pytest.approx(expert.contact_z - expert.cfg.press_depth_m)
        paths.append(np.array(targets)[:, :2] - centre)
    np.testing.assert_allclose(paths[0], paths[1], atol=1e-12)
    direct, tip = _on_the_face("direct")
    start = direct.target[:2].copy()
    for _ in range(10):
        target = direct.act(tip, PRESS)
    to_hole = HOLE - tip[:2]
    assert (target[:2] - start) @ to_hole / np.linalg.norm(to_hole) > 0.002  # 10 ticks at 8 mm/s towards the hole


def test_the_random_start_spiral_is_the_same_spiral_turned() -> None:
    """``spiral_random``: each search starts its spiral in its own direction, drawn from the episode's generator;
    the path is the fixed spiral turned by that angle about where it touched."""
    angles = []
    for seed in (5, 6):
        expert, tip = _on_the_face("spiral_random", seed=seed)
        centre = expert.target[:2].copy()
        offsets = [expert.act(tip, PRESS)[:2] - centre for _ in range(30)]
        angle = float(np.arctan2(offsets[0][1], offsets[0][0]))  # the first offset's direction
        turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        for k, offset in enumerate(offsets):
            np.testing.assert_allclose(offset, turn @ spiral_offset(k), atol=1e-12)
        angles.append(angle)
    assert abs(angles[0] - angles[1]) > 0.1  # two episodes, two directions


def test_an_unknown_search_is_a_clear_error() -> None:
    with pytest.raises(FilicError, match="direct, spiral"):
        ScriptedExpert(_fake_task(), corrective=True, rng=np.random.default_rng(0), config=ExpertConfig(search="x"))


def test_the_blind_expert_inserts_in_the_simulated_loop() -> None:
    """Full loop, corrective episodes that land on the face: the spiral finds the hole without knowing its side."""
    from filic.teleop.collect import play_expert_episode

    env = PegInHoleEnv(EnvConfig(render=False, friction_compensation=1.0))
    try:
        searched = 0
        for seed in (1, 2, 5):
            obs, _ = env.reset(seed=seed)
            success, _, expert = play_expert_episode(env, obs, seed, True, 0.0015, expert_search="spiral")
            names = [e[0] for e in expert.events]
            assert success, (seed, expert.events)
            searched += names[:3] == ["touch", "correction", "insertion"]
        assert searched >= 2
    finally:
        env.close()
