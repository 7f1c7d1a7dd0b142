import math

import numpy as np
import pytest

from filic.eval.stats import between_seeds_interval, compare_rates, stratified_comparison, wilson_interval


def test_wilson_known_values():
    # Wilson 95 % for 45/50 (textbook value 0.786 to 0.957)
    low, high = wilson_interval(45, 50)
    assert low == pytest.approx(0.7864, abs=1e-3) and high == pytest.approx(0.9565, abs=1e-3)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-3)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_compare_rates():
    res = compare_rates(34, 50, 45, 50)  # the paper's 68 % vs 90 %
    assert res["difference"] == pytest.approx(0.22)
    assert res["ci95_low"] > 0.0 and res["fisher_p"] < 0.05
    same = compare_rates(20, 40, 20, 40)
    assert same["fisher_p"] == pytest.approx(1.0) and same["ci95_low"] < 0 < same["ci95_high"]


def test_cmh_p_matches_statsmodels_reference():
    # statsmodels 0.15 StratifiedTable([[[43, 7], [34, 16]], [[49, 1], [50, 0]], [[45, 5], [40, 10]]])
    # .test_null_odds(correction=True).pvalue, computed once outside the project
    c = stratified_comparison([(34, 50, 43, 50), (50, 50, 49, 50), (40, 50, 45, 50)])
    assert c["cmh_p"] == pytest.approx(0.0332490460729, rel=1e-9)
    assert c["difference"] == pytest.approx((9 - 1 + 5) / 150)  # equal arms: the mean of the strata's differences


def test_one_stratum_gives_the_wald_interval_of_the_plain_difference():
    c = stratified_comparison([(50, 70, 20, 30)])
    p_a, p_b = 50 / 70, 20 / 30
    half = 1.959964 * math.sqrt(p_a * (1 - p_a) / 70 + p_b * (1 - p_b) / 30)
    assert c["difference"] == pytest.approx(p_b - p_a)
    assert c["ci95_high"] - c["difference"] == pytest.approx(half, rel=1e-5)


def test_a_stratum_at_the_ceiling_adds_no_evidence_and_all_ceiling_is_p_one():
    alone = stratified_comparison([(30, 50, 45, 50)])
    with_ceiling = stratified_comparison([(30, 50, 45, 50), (50, 50, 50, 50)])
    assert with_ceiling["cmh_p"] == pytest.approx(alone["cmh_p"])
    assert stratified_comparison([(50, 50, 50, 50), (0, 20, 0, 20)])["cmh_p"] == 1.0


def test_stratified_interval_covers_the_true_difference_about_95_percent():
    rng = np.random.default_rng(0)
    base, gain, hits, runs = np.array([0.5, 0.7, 0.85]), 0.1, 0, 2000
    for _ in range(runs):
        strata = [(int(rng.binomial(50, p)), 50, int(rng.binomial(50, p + gain)), 50) for p in base]
        c = stratified_comparison(strata)
        hits += c["ci95_low"] <= gain <= c["ci95_high"]
    assert 0.93 <= hits / runs <= 0.97


def test_between_seeds_interval_is_a_t_interval_and_needs_two_seeds():
    b = between_seeds_interval([0.18, -0.02, 0.10])
    assert b["mean"] == pytest.approx(0.26 / 3)
    sd = np.std([0.18, -0.02, 0.10], ddof=1)
    assert b["ci95_high"] - b["mean"] == pytest.approx(4.302653 * sd / math.sqrt(3), rel=1e-5)
    assert between_seeds_interval([0.3, -0.1]) == pytest.approx({"mean": 0.1, "ci95_low": -1.0, "ci95_high": 1.0,
                                                                 "sd": 0.4 / 2**0.5})
    assert between_seeds_interval([0.04, 0.04])["sd"] == 0.0
    assert between_seeds_interval([0.6 - 0.4, 0.9 - 0.7])["sd"] == 0.0  # equal but for rounding
    with pytest.raises(ValueError, match="two or more"):
        between_seeds_interval([0.1])


def test_stratified_comparison_refuses_impossible_counts():
    with pytest.raises(ValueError, match="0 <= s <= n"):
        stratified_comparison([(51, 50, 3, 50)])
    with pytest.raises(ValueError):
        stratified_comparison([])
