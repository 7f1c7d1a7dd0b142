"""The contact search (``filic.control.contact_search``): a wiggle only while pressed and stuck."""

from __future__ import annotations

import numpy as np
import pytest

from filic.control.contact_search import ContactSearch, ContactSearchConfig
from filic.errors import FilicError

PRESS = np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])  # robot on environment: pushing down
FREE = np.zeros(6)


def _run(search: ContactSearch, heights: list[float], wrench: np.ndarray) -> list[np.ndarray]:
    target = np.array([0.36, 0.0, 0.038])
    return [search.apply(target, np.array([0.36, 0.0, z]), wrench) - target for z in heights]


def test_a_stuck_press_moves_the_target_along_a_spiral():
    cfg = ContactSearchConfig(amplitude_m=0.0015, max_factor=3.0, period_ticks=20, window_ticks=5)
    search = ContactSearch(cfg)
    offsets = _run(search, [0.040] * 105, PRESS)
    assert all(np.allclose(o, 0.0) for o in offsets[:5])  # the first window only fills the history
    spiral = np.array(offsets[5:])
    np.testing.assert_array_equal(spiral[:, 2], 0.0)  # x, y only: the press stays the policy's
    np.testing.assert_allclose(spiral[0, :2], [0.0015, 0.0])
    np.testing.assert_allclose(spiral[5, :2], [0.0, 0.0015 * 1.25], atol=1e-12)  # a quarter turn in 5 of 20 ticks
    radius = np.linalg.norm(spiral[:, :2], axis=1)
    np.testing.assert_allclose(radius[[0, 20, 40]], [0.0015, 0.003, 0.0045])  # growing by the start radius a turn
    np.testing.assert_allclose(radius[40:], 0.0045)  # up to 3 times it, then a circle
    assert search.active_ticks == 100


def test_no_wiggle_in_free_air_while_descending_or_below_the_press():
    search = ContactSearch()
    assert all(np.allclose(o, 0.0) for o in _run(search, [0.040] * 20, FREE))  # stuck, but nothing pressed
    search.reset()
    sinking = list(0.040 - 0.0001 * np.arange(20))  # 0.1 mm a tick: 0.5 mm in the window, going into the hole
    assert all(np.allclose(o, 0.0) for o in _run(search, sinking, PRESS))
    search.reset()
    light = np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])  # under the 3 N trigger
    assert all(np.allclose(o, 0.0) for o in _run(search, [0.040] * 20, light))
    assert search.active_ticks == 0


def test_a_peg_that_drops_in_stops_the_wiggle():
    search = ContactSearch(ContactSearchConfig(window_ticks=5))
    heights = [0.040] * 10 + list(0.040 - 0.0004 * np.arange(1, 11))
    offsets = _run(search, heights, PRESS)
    assert np.linalg.norm(offsets[9]) > 0  # stuck: searching
    assert all(np.allclose(o, 0.0) for o in offsets[12:])  # 0.4 mm a tick down: the target is the policy's again


@pytest.mark.parametrize("bad", [dict(amplitude_m=0.0), dict(amplitude_m=0.02), dict(period_ticks=2),
                                 dict(press_n=0.0), dict(window_ticks=0), dict(max_factor=0.5)])
def test_impossible_settings_are_one_line_errors(bad):
    with pytest.raises(FilicError, match="contact search"):
        ContactSearch(ContactSearchConfig(**bad))


def test_the_search_takes_a_peg_stuck_beside_the_hole_in():
    """The failure of every Table II variant, staged: a command that leads the peg down onto the face beside the
    hole (beyond the 0.5 mm clearance) leaves it there; the same command with the search inserts it, 0.8 mm off
    and 2 mm off (beyond the spiral's start radius). Over seeds 0-19 both insert 20 of 20; 3 mm off (beyond the
    first turn) inserts 34 of 40 seeds, too near chance for a one-seed test (docs/experiments.md, forty-fourth
    session)."""
    from filic.sim.env import EnvConfig, PegInHoleEnv

    env = PegInHoleEnv(EnvConfig(render=False, friction_compensation=1.0))
    try:
        ends = {}
        for amplitude, miss in ((0.0, 0.0008), (0.0015, 0.0008), (0.0015, 0.002)):
            obs, info = env.reset(seed=3)
            search = ContactSearch(ContactSearchConfig(amplitude_m=amplitude)) if amplitude else None
            above = np.array([*(info["hole_xy"] + [0.0, miss]), info["block_top_m"] + 0.01])
            for step in range(300):  # an episode's 12 s
                goal = above if step < 60 else above - [0.0, 0.0, 0.04]  # over the miss, then down to the bottom
                tip = obs["observation.state"]
                target = tip + np.clip(goal - tip, -0.002, 0.002)
                if search is not None:
                    target = search.apply(target, tip, obs["observation.wrench"])
                obs, _, done, _, info = env.step(target)
                if done:
                    break
            ends[amplitude, miss] = (info["success"], float(info["tcp_true"][2]) - info["block_top_m"])
    finally:
        env.close()
    assert ends[0.0, 0.0008][0] is False and abs(ends[0.0, 0.0008][1]) < 0.001  # on the face, beside the hole
    assert ends[0.0015, 0.0008][0] is True and ends[0.0015, 0.002][0] is True
