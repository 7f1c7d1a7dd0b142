"""The scripted expert's touch cue: the estimated force counts only with the peg at the block's face."""

from types import SimpleNamespace

import numpy as np

from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M
from filic.teleop.expert import ScriptedExpert

HOLE = np.array([0.36, 0.0])


def _fake_task() -> SimpleNamespace:
    """What the expert reads of the task: the hole centre and the fixed block's heights (m, world)."""
    return SimpleNamespace(hole_xy=HOLE.copy(), block_top=BLOCK_TOP_M, hole_bottom=np.array([*HOLE, HOLE_BOTTOM_M]))
PHANTOM = np.array([0, 0, -10.0, 0, 0, 0])  # 10 N "pressing down", well above the 4 N threshold


def _descending_expert() -> tuple[ScriptedExpert, np.ndarray]:
    """A corrective expert whose arm tracks every target exactly, run until it descends; returns it and the tip."""
    expert = ScriptedExpert(_fake_task(), corrective=True, rng=np.random.default_rng(3))
    tip = np.array([0.30, 0.0, 0.10])
    for _ in range(200):
        tip = expert.act(tip, np.zeros(6))
        if expert.phase == "descend":
            return expert, tip
    raise AssertionError(f"the expert never descended (phase {expert.phase})")


def test_a_force_estimate_in_the_air_does_not_start_the_search() -> None:
    """Under DART noise the quasi-static estimate reads several N in free air: the expert, who sees the peg is
    still above the face, keeps descending instead of starting its search there."""
    expert, tip = _descending_expert()
    assert tip[2] > BLOCK_TOP_M + 0.004
    while tip[2] > BLOCK_TOP_M + 0.0015:
        tip = expert.act(tip, PHANTOM)
        assert expert.phase == "descend" and not expert.events
    # the peg reaches the face (and rests on it): the same force is a touch now, within 1 mm of the face
    for _ in range(3):
        tip = expert.act(np.array([*tip[:2], max(tip[2], BLOCK_TOP_M)]), PHANTOM)
    assert expert.phase == "search"
    assert [e[0] for e in expert.events][:1] == ["touch"]
    assert expert.contact_z is not None and BLOCK_TOP_M <= expert.contact_z < BLOCK_TOP_M + 0.001


def test_a_peg_held_up_by_the_face_is_a_touch_even_without_force() -> None:
    """The other cue: the tip no longer follows the command down (6 mm lag for 3 ticks), force or not."""
    expert, tip = _descending_expert()
    stuck = np.array([*tip[:2], BLOCK_TOP_M + 0.0005])
    for _ in range(30):
        expert.act(stuck, np.zeros(6))
        if expert.phase == "search":
            break
    assert expert.phase == "search" and expert.events[0][0] == "touch"
