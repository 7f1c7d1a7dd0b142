"""The cue-leakage diagnostic of the Table II report: held-out R^2 of a linear fit."""

from __future__ import annotations

import numpy as np
import pytest

from filic.eval.table2 import _leakage_lines, heldout_r2


def test_heldout_r2_is_one_for_a_linear_map_and_near_zero_for_noise() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, 4))
    y_lin = x @ rng.normal(size=(4, 3)) + 0.5
    assert min(heldout_r2(x, y_lin)) > 0.999
    y_noise = rng.normal(size=(2000, 3))
    assert max(abs(v) for v in heldout_r2(x, y_noise)) < 0.02
    # half signal, half noise of equal variance: R^2 about 0.5
    y_half = x[:, :1] + rng.normal(size=(2000, 1))
    assert abs(heldout_r2(x, y_half)[0] - 0.5) < 0.08


def test_leakage_section_lists_every_variant() -> None:
    lines = _leakage_lines({"pos": [0.6, 0.0, 0.2], "pos_jt": [0.9, 0.9, 0.7], "pos_ef": [0.7, 0.8, 0.4],
                            "pos_ef_force": [0.5, 0.5, 0.3]})
    table = [line for line in lines if line.startswith("| EE position")]
    assert len(table) == 4 and "0.90" in table[1] and table[3].startswith("| EE position + EE force alone")
    both = _leakage_lines({"pos": [0.6, 0.0, 0.2]}, {"pos": [0.1, 0.2, 0.3]})
    assert "search on the face only" in "\n".join(both) and "| EE position | 0.10 | 0.20 | 0.30 |" in both


def _eval(outcomes: list[bool]) -> dict:
    trials = [{"success": ok, "time_s": 4.0 if ok else None, "peak_force_n": 8.0 if ok else 2.0} for ok in outcomes]
    return {"per_trial": trials, "successes": sum(outcomes), "trials": len(outcomes)}


def test_pooling_several_trainings_sums_trials_and_keeps_each_seed() -> None:
    from filic.eval.stats import wilson_interval
    from filic.eval.table2 import pool_evaluations, seed_suffix

    pooled = pool_evaluations([_eval([True] * 50), _eval([True] * 8 + [False] * 42)])
    assert (pooled["successes"], pooled["trials"]) == (58, 100)
    assert pooled["success_rate"] == 0.58 and pooled["ci95"] == list(wilson_interval(58, 100))
    assert pooled["per_seed"] == [{"successes": 50, "trials": 50}, {"successes": 8, "trials": 50}]
    assert pooled["mean_time_s"] == 4.0 and pooled["peak_force_n_median"] == 8.0
    assert pooled["peak_force_frame_n_median"] is None  # trials recorded before the 40 ms peak existed
    single = pool_evaluations([_eval([True, False, False, False])])
    assert single["success_rate"] == 0.25 and single["peak_force_n_median"] == 2.0
    assert seed_suffix(0) == "" and seed_suffix(2) == "_seed2"


def test_clock_held_section_counts_trials_ending_as_with_the_running_clock() -> None:
    from filic.eval.table2 import _comparisons, _held_lines, pool_evaluations, same_outcomes

    running = [_eval([True, True, False, False]), _eval([True, False, False, False])]
    held = [_eval([True, False, True, False]), _eval([True, False, False, False])]
    assert same_outcomes(running, held) == 6 and same_outcomes(running, running) == 8
    with pytest.raises(ValueError):  # evaluations of other trials cannot be compared trial by trial
        same_outcomes(running, held[:1])
    late = {**pool_evaluations(held), "success_times_s": [4.0, 9.5, 3.0], "same_outcomes": 6}
    results = {"pos": late, "pos_jt": late, "pos_ef": late}
    lines = _held_lines({"clock_limit_s": 9.4, "results": results, "comparisons": _comparisons(results)})
    assert lines[1] == "## With the clock held at 9.40 s"
    row = next(x for x in lines if x.startswith("| EE position |"))
    assert "| 3/8 | 1 | 6/8 |" in row  # 3 successes, one of them after 9.40 s, 6 of 8 trials ending the same
    assert _held_lines(None) == []


def test_comparisons_of_several_seeds_give_each_seeds_difference() -> None:
    from filic.eval.table2 import _comparison_rows, _comparisons, pool_evaluations

    def pooled(*outcomes: int) -> dict:
        return pool_evaluations([_eval([True] * k + [False] * (10 - k)) for k in outcomes])

    results = {"pos": pooled(4, 10), "pos_jt": pooled(6, 9), "pos_ef": pooled(9, 10)}
    c = _comparisons(results)["pos_ef vs pos"]
    assert c["difference"] == pytest.approx(0.25) and c["per_seed_difference"] == pytest.approx([0.5, 0.0])
    rows = _comparison_rows(_comparisons(results))
    assert rows[0].startswith("| pos_jt vs pos | +5.0 (per seed +20, -10) |")
    single = {v: pool_evaluations([_eval([True] * 5 + [False] * 5)]) for v in ("pos", "pos_jt", "pos_ef")}
    assert "per_seed_difference" not in _comparisons(single)["pos_ef vs pos"]
    assert "per seed" not in _comparison_rows(_comparisons(single))[0]


def test_comparisons_of_several_seeds_are_stratified_by_seed_in_the_report() -> None:
    from filic.eval.table2 import _comparisons, _held_lines, _stratified_lines, pool_evaluations

    def pooled(*outcomes: int) -> dict:
        return pool_evaluations([_eval([True] * k + [False] * (10 - k)) for k in outcomes])

    results = {"pos": pooled(4, 10, 10), "pos_jt": pooled(6, 9, 10), "pos_ef": pooled(9, 10, 10)}
    c = _comparisons(results)["pos_ef vs pos"]
    assert c["stratified"]["difference"] == pytest.approx(0.5 / 3)  # equal arms: the seeds' mean difference
    assert c["between_seeds"]["mean"] == pytest.approx(0.5 / 3)
    assert c["between_seeds"]["ci95_low"] < c["stratified"]["ci95_low"]  # trainings as units: wider, 3 of them
    lines = _stratified_lines(_comparisons(results))
    row = next(x for x in lines if x.startswith("| pos_ef vs pos |"))
    assert row.startswith("| pos_ef vs pos | +16.7 |") and "3 seeds" in lines[3]
    held = _held_lines({"clock_limit_s": 9.4, "results": {v: {**r, "same_outcomes": 30} for v, r in results.items()},
                        "comparisons": _comparisons(results)})
    assert any("stratified by training seed" in x and "clock held" in x for x in held)
    single = {v: pool_evaluations([_eval([True] * 5 + [False] * 5)]) for v in ("pos", "pos_jt", "pos_ef")}
    assert "stratified" not in _comparisons(single)["pos_ef vs pos"] and _stratified_lines(_comparisons(single)) == []


def test_trainings_with_one_and_the_same_difference_get_no_zero_width_interval() -> None:
    from filic.eval.table2 import _comparisons, _stratified_lines, pool_evaluations

    def pooled(*outcomes: int) -> dict:
        return pool_evaluations([_eval([True] * k + [False] * (10 - k)) for k in outcomes])

    # pos_ef vs pos +20 pp in both trainings (from different levels: the float differences are not bit-equal)
    results = {"pos": pooled(6, 7), "pos_jt": pooled(6, 9), "pos_ef": pooled(8, 9)}
    rows = {x.split(" |")[0]: x for x in _stratified_lines(_comparisons(results)) if x.startswith("| pos")}
    assert rows["| pos_ef vs pos"].endswith("+20.0 (every training the same difference: no interval) |")
    assert "no interval" not in rows["| pos_jt vs pos"]
