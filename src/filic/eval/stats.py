"""Honest statistics for success rates: Wilson intervals and exact tests between two variants."""

from __future__ import annotations

import math
from collections.abc import Sequence

from scipy.stats import chi2, fisher_exact, norm, t


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (works at 0 % and 100 %)."""
    if trials <= 0:
        return (0.0, 1.0)
    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def compare_rates(s_a: int, n_a: int, s_b: int, n_b: int) -> dict[str, float]:
    """Difference b - a in success rate with a Newcombe (Wilson-based) 95 % interval and Fisher's exact p."""
    pa, pb = s_a / n_a, s_b / n_b
    la, ua = wilson_interval(s_a, n_a)
    lb, ub = wilson_interval(s_b, n_b)
    diff = pb - pa
    low = diff - math.sqrt((pb - lb) ** 2 + (ua - pa) ** 2)
    high = diff + math.sqrt((ub - pb) ** 2 + (pa - la) ** 2)
    _, p_value = fisher_exact([[s_b, n_b - s_b], [s_a, n_a - s_a]])
    return {"difference": diff, "ci95_low": low, "ci95_high": high, "fisher_p": float(p_value)}


def stratified_comparison(strata: Sequence[tuple[int, int, int, int]]) -> dict[str, float]:
    """Difference b - a over strata (e.g. training seeds), each ``(s_a, n_a, s_b, n_b)``: the Mantel-Haenszel risk
    difference with Sato's variance (a 95 % Wald interval) and the continuity-corrected Cochran-Mantel-Haenszel p.

    The test compares the variants within each stratum, each at its own level: a stratum where both succeed (or
    fail) every time adds nothing to it, where a test of the pooled trials counts it against a difference. The
    difference is the strata's weighted mean difference (equal arms: their plain mean). The trials within a
    stratum are still taken as independent."""
    if not strata or any(n_a <= 0 or n_b <= 0 or not (0 <= s_a <= n_a and 0 <= s_b <= n_b)
                         for s_a, n_a, s_b, n_b in strata):
        raise ValueError(f"strata must be (s_a, n_a, s_b, n_b) with 0 <= s <= n and n > 0, got {list(strata)}")
    num = weight = p_sum = q_sum = observed = expected = variance = 0.0
    for s_a, n_a, s_b, n_b in strata:
        n = n_a + n_b
        num += (s_b * n_a - s_a * n_b) / n
        weight += n_a * n_b / n
        p_sum += (n_b * n_b * s_a - n_a * n_a * s_b + n_a * n_b * (n_a - n_b) / 2) / (n * n)
        q_sum += (s_b * (n_a - s_a) + s_a * (n_b - s_b)) / (2 * n)
        successes = s_a + s_b
        observed += s_b
        expected += n_b * successes / n
        if n > 1:
            variance += n_a * n_b * successes * (n - successes) / (n * n * (n - 1))
    diff = num / weight
    half = float(norm.ppf(0.975)) * math.sqrt(max(diff * p_sum + q_sum, 0.0)) / weight
    if variance > 0:
        statistic = max(abs(observed - expected) - 0.5, 0.0) ** 2 / variance
        p_value = float(chi2.sf(statistic, 1))
    else:  # every stratum all successes or all failures: no evidence of a difference
        p_value = 1.0
    return {"difference": diff, "ci95_low": max(diff - half, -1.0), "ci95_high": min(diff + half, 1.0),
            "cmh_p": p_value}


def between_seeds_interval(differences: Sequence[float]) -> dict[str, float]:
    """Mean of per-training differences with a Student-t 95 % interval: the trainings, not the trials, as the
    units (wide with few seeds, as it should be; clipped to the possible -1..1), and their standard deviation
    ``sd`` (0 where the trainings agree, to float rounding: the interval's zero width then says nothing); needs two
    or more."""
    k = len(differences)
    if k < 2:
        raise ValueError(f"a between-seeds interval needs two or more differences, got {k}")
    mean = sum(differences) / k
    # differences equal but for float rounding (s_b / n_b - s_a / n_a from different levels) agree exactly
    sd = 0.0 if max(differences) - min(differences) <= 1e-12 else math.sqrt(
        sum((d - mean) ** 2 for d in differences) / (k - 1))
    half = float(t.ppf(0.975, k - 1)) * sd / math.sqrt(k)
    return {"mean": mean, "ci95_low": max(mean - half, -1.0), "ci95_high": min(mean + half, 1.0), "sd": sd}
