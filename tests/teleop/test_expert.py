"""The scripted expert's search on the block face is a function of what it sees now, not of its history."""

from types import SimpleNamespace

import numpy as np

from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M
from filic.teleop.expert import ExpertConfig, ScriptedExpert


def _searching_expert(config: ExpertConfig) -> ScriptedExpert:
    task = SimpleNamespace(hole_xy=np.array([0.36, 0.0]))
    expert = ScriptedExpert(task, corrective=True, rng=np.random.default_rng(0), config=config)  # type: ignore[arg-type]
    expert.phase, expert.contact_z = "search", BLOCK_TOP_M
    expert.target = np.array([0.36, 0.0, BLOCK_TOP_M])
    return expert


def test_search_push_depends_on_the_miss_and_not_on_how_long_it_pushed():
    cfg = ExpertConfig(wobble_m_s=0.0)
    expert = _searching_expert(cfg)
    tip = np.array([0.36 + 0.0008, 0.0002, BLOCK_TOP_M])  # stuck on the face, 0.8 mm beyond the hole in x
    press = np.array([0, 0, -3.0, 0, 0, 0])  # robot on environment: pressing down with 3 N
    first = expert.act(tip, press)
    for _ in range(20):  # the peg does not move: an integrating search would creep further every tick
        again = expert.act(tip, press)
    np.testing.assert_allclose(again, first, atol=1e-12)
    miss = np.array([-0.0008, -0.0002])
    np.testing.assert_allclose(first[:2] - tip[:2], (1 + cfg.search_gain) * miss, atol=1e-12)
    assert first[2] < BLOCK_TOP_M  # keeps pressing


def test_search_lead_is_capped():
    cfg = ExpertConfig(wobble_m_s=0.0)
    expert = _searching_expert(cfg)
    tip = np.array([0.36 + 0.003, -0.003, BLOCK_TOP_M])
    target = expert.act(tip, np.array([0, 0, -3.0, 0, 0, 0]))
    lead = target[:2] - tip[:2]
    assert abs(np.linalg.norm(lead) - cfg.search_max_lead_m) < 1e-12
    np.testing.assert_allclose(lead / np.linalg.norm(lead), [-1 / np.sqrt(2), 1 / np.sqrt(2)], atol=1e-12)
