"""Successes within the demonstrations' time (``filic.eval.demo_time``) and the Table II report's section on it."""

from __future__ import annotations

import pytest

from filic.eval.demo_time import demonstration_end_times, split_successes
from filic.eval.stats import wilson_interval
from filic.eval.table2 import _within_lines, pool_evaluations, within_demonstration_time


def test_split_counts_a_success_at_the_limit_as_within() -> None:
    split = split_successes([3.0, 8.44, 8.48, 12.0], 10, 8.44)
    assert (split["successes"], split["successes_after"], split["trials"]) == (2, 2, 10)
    assert split["success_rate"] == 0.2 and split["ci95"] == list(wilson_interval(2, 10))
    with pytest.raises(ValueError, match="trials must be positive"):
        split_successes([], 0, 1.0)


def test_demonstration_end_times_are_episode_durations() -> None:
    class Episodes:
        num_episodes = 3

        def episode_meta(self, i: int) -> dict:
            return {"duration_s": (100, 211, 57)[i] / 25}

    assert demonstration_end_times(Episodes()) == [4.0, 8.44, 2.28]


def _eval(times: list[float | None]) -> dict:
    trials = [{"success": t is not None, "time_s": t, "peak_force_n": 5.0} for t in times]
    return {"per_trial": trials, "successes": sum(t is not None for t in times), "trials": len(times)}


def test_report_section_separates_late_successes_and_tests_the_rates_within() -> None:
    results = {"pos": pool_evaluations([_eval([4.0, 5.0, 6.0, None])]),
               "pos_jt": pool_evaluations([_eval([4.0, 9.0, 10.0, 11.0])]),
               "pos_ef": pool_evaluations([_eval([5.0, None, None, 9.5])])}
    assert results["pos_jt"]["success_times_s"] == [4.0, 9.0, 10.0, 11.0]
    within = within_demonstration_time([3.0, 6.0, 8.0], results)
    assert within is not None and within["longest_demonstration_s"] == 8.0 and "ensemble" not in within
    jt = within["chunk"]["variants"]["pos_jt"]
    assert (jt["successes"], jt["successes_after"]) == (1, 3)
    assert within["chunk"]["comparisons"]["pos_jt vs pos"]["difference"] == pytest.approx(-0.5)
    text = "\n".join(_within_lines(within))
    assert "the longest 8.00 s" in text and "| chunks | EE position + joint torque | 25.0% (" in text
    assert "comparison by 8.00 s, chunks" in text
    # no late success: no comparison table (it would repeat the main one); no demonstrations: no section
    early = {v: pool_evaluations([_eval([4.0, None])]) for v in ("pos", "pos_jt", "pos_ef")}
    assert "comparison by" not in "\n".join(_within_lines(within_demonstration_time([8.0], early)))
    assert within_demonstration_time([], results) is None and _within_lines(None) == []
