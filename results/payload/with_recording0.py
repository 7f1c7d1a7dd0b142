"""All trainings of the load-feed-forward protocol: the archived OUTs here plus recording 0's five trainings (the
thirty-ninth session's), whose machine was lost with their per-trial records; their successes per variant are in
docs/experiments.md and docs/results.md (per seed pos / pos_jt / pos_ef: 90 / 100 / 92, 86 / 94 / 96, 82 / 96 / 100,
88 / 68 / 100, 100 / 100 / 98 % of 50). Counts are all the tests below need.

    python results/payload/with_recording0.py results/payload/lff_*_s*
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from filic.eval.stats import between_seeds_interval, compare_rates, stratified_comparison, wilson_interval
from filic.eval.table2 import p_text

VARIANTS = ("pos", "pos_jt", "pos_ef")
RECORDING0 = [(45, 50, 46), (43, 47, 48), (41, 48, 50), (44, 34, 50), (50, 50, 49)]  # successes of 50


def main(outs: list[str]) -> int:
    trainings = [dict(zip(VARIANTS, counts, strict=True)) for counts in RECORDING0]
    for out in outs:
        trainings.append({v: json.loads((Path(out) / "eval" / v / "metrics.json").read_text())["successes"]
                          for v in VARIANTS})
    n, k = 50, len(trainings)
    print(f"{k} trainings ({len(RECORDING0)} on recording 0, {len(outs)} archived), {k * n} trials per variant\n")
    print("| input | successes | rate (95% Wilson) |\n|---|---|---|")
    for v in VARIANTS:
        s = sum(t[v] for t in trainings)
        lo, hi = wilson_interval(s, k * n)
        print(f"| {v} | {s}/{k * n} | {100 * s / (k * n):.1f}% ({100 * lo:.1f}-{100 * hi:.1f}) |")
    print("\n| comparison | difference | 95% CI (Newcombe) | Fisher p | CMH p | trainings as the units (t 95% CI) |")
    print("|---|---|---|---|---|---|")
    for a, b in (("pos_jt", "pos"), ("pos_ef", "pos"), ("pos_ef", "pos_jt")):
        sa, sb = sum(t[a] for t in trainings), sum(t[b] for t in trainings)
        c = compare_rates(sb, k * n, sa, k * n)
        m = stratified_comparison([(t[b], n, t[a], n) for t in trainings])
        u = between_seeds_interval([(t[a] - t[b]) / n for t in trainings])
        print(f"| {a} vs {b} | {100 * c['difference']:+.1f} pp | {100 * c['ci95_low']:+.1f} to "
              f"{100 * c['ci95_high']:+.1f} | {p_text(c['fisher_p'])} | {p_text(m['cmh_p'])} | "
              f"{100 * u['mean']:+.1f} ({100 * u['ci95_low']:+.1f} to {100 * u['ci95_high']:+.1f}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
