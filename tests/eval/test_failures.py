import pytest

from filic.eval.failures import OUTCOMES, failure_outcome, failure_summary
from filic.sim.tasks.peg_in_hole import BLOCK_TOP_M, HOLE_BOTTOM_M

HOLE = (0.36, 0.0)


@pytest.mark.parametrize(
    ("tip", "outcome"),
    [
        ((0.301, 0.0, 0.10), "never left the start"),
        ((0.3602, 0.0001, BLOCK_TOP_M - 0.010), "in the hole, short of the bottom"),
        ((0.362, 0.0, BLOCK_TOP_M + 0.012), "hovering over the hole"),
        ((0.362, 0.0095, BLOCK_TOP_M + 0.012), "hovering over the hole"),  # the tip still over the opening
        ((0.345, 0.0, BLOCK_TOP_M + 0.012), "stopped above, short of the hole"),  # the start is at x = 0.30
        ((0.38, 0.0, BLOCK_TOP_M + 0.012), "stopped above, past the hole"),
        ((0.36, 0.02, BLOCK_TOP_M + 0.012), "stopped above, short of the hole"),  # beside it, no further along
        ((0.3614, 0.0005, BLOCK_TOP_M - 0.00005), "on the block face"),
        ((0.3614, 0.0005, BLOCK_TOP_M - 0.005), "elsewhere"),  # below the face yet outside the hole: not possible
        ((0.45, 0.0, 0.001), "elsewhere"),  # on the table beside the block
    ],
)
def test_each_outcome_from_the_final_tip(tip, outcome):
    assert failure_outcome(tip, HOLE) == outcome


def test_summary_counts_failures_only_and_measures_the_miss_on_the_face():
    trials = [
        {"success": True, "final_tcp_m": [0.36, 0.0, HOLE_BOTTOM_M], "hole_xy_m": list(HOLE)},
        {"success": False, "final_tcp_m": [0.3610, 0.0, BLOCK_TOP_M], "hole_xy_m": list(HOLE)},
        {"success": False, "final_tcp_m": [0.3600, 0.0020, BLOCK_TOP_M], "hole_xy_m": list(HOLE)},
        {"success": False, "final_tcp_m": [0.36, 0.0, BLOCK_TOP_M + 0.012], "hole_xy_m": list(HOLE)},
        {"success": False},  # a trial that did not record its pose is not guessed at
    ]
    s = failure_summary(trials)
    assert s["counts"] == {**dict.fromkeys(OUTCOMES, 0), "on the block face": 2, "hovering over the hole": 1}
    assert s["face_miss_median_mm"] == pytest.approx(1.5)
    assert s["face_miss_mean_xy_mm"] == pytest.approx([0.5, 1.0])
    assert failure_summary(trials[:1]) == {"counts": dict.fromkeys(OUTCOMES, 0), "face_miss_median_mm": None,
                                           "face_miss_mean_xy_mm": None}


def test_summary_uses_the_start_pose_each_trial_recorded():
    # a trial that began 12 mm above the block and never moved: with the default start it would read "hovering"
    start = [0.36, 0.0, BLOCK_TOP_M + 0.012]
    stuck = {"success": False, "final_tcp_m": start, "hole_xy_m": list(HOLE), "start_tcp_m": start}
    assert failure_summary([stuck])["counts"]["never left the start"] == 1
    unrecorded = {k: v for k, v in stuck.items() if k != "start_tcp_m"}  # older metrics: the task's default start
    assert failure_summary([unrecorded])["counts"]["hovering over the hole"] == 1


def test_past_and_short_follow_the_trials_own_approach_direction():
    # approaching from +x (start beyond the hole): a tip at smaller x has gone past the hole
    start = (0.42, 0.0, 0.10)
    tip = (0.34, 0.0, BLOCK_TOP_M + 0.012)
    assert failure_outcome(tip, HOLE, start) == "stopped above, past the hole"
    assert failure_outcome(tip, HOLE) == "stopped above, short of the hole"


def test_outcomes_follow_the_trials_own_block_height():
    # a tip 12 mm beside the axis, 4 mm above the nominal face: on a block raised 4 mm it rests on the face
    tip = [HOLE[0] + 0.012, HOLE[1], BLOCK_TOP_M + 0.004]
    trial = {"success": False, "final_tcp_m": tip, "hole_xy_m": list(HOLE)}
    assert failure_summary([trial])["counts"]["stopped above, past the hole"] == 1
    assert failure_summary([{**trial, "block_top_m": BLOCK_TOP_M + 0.004}])["counts"]["on the block face"] == 1
    assert failure_outcome(tip, HOLE, block_top_m=BLOCK_TOP_M + 0.004) == "on the block face"
