"""The cue-leakage diagnostic of the Table II report: held-out R^2 of a linear fit."""

from __future__ import annotations

import numpy as np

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
