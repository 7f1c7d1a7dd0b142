"""The expert's DAgger mode: it goes on from another controller's command and its phase follows the state."""

from types import SimpleNamespace

import numpy as np

from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M
from filic.teleop.expert import ScriptedExpert

HOLE = np.array([0.36, 0.0])


def _fake_task() -> SimpleNamespace:
    """What the expert reads of the task: the hole centre and the fixed block's heights (m, world)."""
    return SimpleNamespace(hole_xy=HOLE.copy(), block_top=BLOCK_TOP_M, hole_bottom=np.array([*HOLE, HOLE_BOTTOM_M]))
NO_FORCE = np.zeros(6)
UP_1MM = np.array([0.0, 0.0, 0.001])


def _expert() -> ScriptedExpert:
    return ScriptedExpert(_fake_task(), corrective=False, rng=np.random.default_rng(0))


def test_peg_resting_on_the_face_starts_the_search_from_the_policy_command():
    expert = _expert()
    tip = np.array([HOLE[0] + 0.003, HOLE[1], BLOCK_TOP_M])
    expert.act(np.array([0.30, 0.0, 0.10]), NO_FORCE)  # the episode's first tick: approach
    command = np.array([HOLE[0] + 0.002, HOLE[1], BLOCK_TOP_M - 0.003])  # the policy presses 3 mm into the face
    expert.follow(command)
    label = expert.act(tip, np.array([0, 0, -1.0, 0, 0, 0]))  # 1 N press: below the 4 N touch threshold
    assert expert.phase == "search"
    assert ("touch", 2) in expert.events
    assert label[0] < command[0]  # on towards the hole, from the policy's command, not from the expert's own
    assert abs(label[0] - command[0]) < 0.001
    assert label[2] > command[2]  # a lighter press: 2 mm below the contact height
    # the same state without follow: the expert's own target (far above) is where it goes on from
    alone = _expert()
    alone.act(np.array([0.30, 0.0, 0.10]), NO_FORCE)
    assert alone.act(tip, np.array([0, 0, -1.0, 0, 0, 0]))[2] > BLOCK_TOP_M + 0.01 and alone.phase == "approach"


def test_a_low_command_moves_sideways_without_climbing_back_to_the_hover_height():
    expert = _expert()
    expert.act(np.array([0.30, 0.0, 0.10]), NO_FORCE)
    command = np.array([HOLE[0] - 0.006, HOLE[1], BLOCK_TOP_M + 0.005])  # below the 12 mm hover, 6 mm short
    expert.follow(command)
    tip = command + UP_1MM
    label = expert.act(tip, NO_FORCE)
    assert label[2] <= tip[2] + 1e-9  # never lifts the peg back to the hover height (12 mm above the block)
    assert label[0] > command[0]  # towards the hole
    for _ in range(5):
        expert.follow(label)
        label = expert.act(label + UP_1MM, NO_FORCE)
    assert expert.phase == "descend" and label[2] < command[2]


def test_a_command_far_ahead_of_the_peg_on_the_face_is_pulled_back():
    expert = _expert()
    tip = np.array([HOLE[0] + 0.003, HOLE[1], BLOCK_TOP_M])
    expert.act(np.array([0.30, 0.0, 0.10]), NO_FORCE)
    command = np.array([HOLE[0] - 0.006, HOLE[1] + 0.004, BLOCK_TOP_M - 0.003])  # 10 mm ahead of the peg
    expert.follow(command)
    label = expert.act(tip, np.array([0, 0, -3.0, 0, 0, 0]))
    assert expert.phase == "search"
    assert np.linalg.norm(label[:2] - tip[:2]) < np.linalg.norm(command[:2] - tip[:2])


def test_a_peg_in_the_mouth_inserts():
    expert = _expert()
    expert.act(np.array([0.30, 0.0, 0.10]), NO_FORCE)
    tip = np.array([*HOLE, BLOCK_TOP_M - 0.004])
    expert.follow(tip)
    label = expert.act(tip, NO_FORCE)
    assert expert.phase == "insert" and label[2] < tip[2]


def test_the_search_goes_on_from_the_experts_own_command_whatever_the_policy_commands():
    """A peg held by friction while the policy's command stands still: the labels keep creeping towards the hole."""
    expert = _expert()
    tip = np.array([HOLE[0] + 0.002, HOLE[1], BLOCK_TOP_M])
    stuck = np.array([HOLE[0] + 0.0015, HOLE[1], BLOCK_TOP_M - 0.003])
    expert.act(np.array([0.30, 0.0, 0.10]), NO_FORCE)
    labels = []
    for _ in range(8):
        expert.follow(stuck)
        labels.append(expert.act(tip, np.array([0, 0, -3.0, 0, 0, 0])))
    assert expert.phase == "search"
    assert labels[-1][0] < labels[0][0] - 0.0015  # about 0.3 mm a tick, not "the policy's command + 0.3 mm"
    assert np.linalg.norm(labels[-1][:2] - tip[:2]) <= 0.004 + 1e-9  # and never more than 4 mm ahead of the peg


def test_the_approach_leads_the_peg_as_the_experts_own_approach_whatever_the_policy_commands():
    """A still arm whose policy commands almost no lead (the copycat fixed point): the label leads the peg by the
    expert's own 4.7 mm, not "the policy's command plus one step"."""
    start = np.array([0.30, 0.0, 0.10])
    own = _expert()
    own_labels = [own.act(start, NO_FORCE) for _ in range(3)]
    expert = _expert()
    expert.act(start, NO_FORCE)
    for _ in range(5):
        expert.follow(start + np.array([0.0005, 0.0, 0.0]))  # 0.5 mm ahead, standing still
        label = expert.act(start, NO_FORCE)
    assert expert.phase == "approach"
    assert abs(np.linalg.norm(label - start) - 0.0047) < 1e-9
    hover_dir = own_labels[-1] - start
    assert np.dot(label - start, hover_dir) > 0.99 * np.linalg.norm(label - start) * np.linalg.norm(hover_dir)
