"""Where a failed peg-in-hole trial ended, named from its true final TCP position (peg tip, m, world).

Outcomes, checked in this order:

- ``never left the start``: within 5 mm of the start pose;
- ``in the hole, short of the bottom``: tip below the mouth (1 mm or more) and inside the hole's footprint;
- tip more than 3 mm above the top face (a policy that hovers, a fixed point), split by where it stopped:
  ``hovering over the hole`` (tip over the hole's opening), else ``stopped above, short of the hole`` or
  ``stopped above, past the hole`` (the sign of the miss along the approach, start to hole, in world x/y; a start
  right above the hole counts as short);
- ``on the block face``: tip within 1 mm below to 3 mm above the top face, over the block but not in the hole
  (the peg rests on the face, beside the hole);
- ``elsewhere``: anything else (beside the block, on the table).

Used by ``filic eval`` (``metrics.json``) and the Table II report, so a person sees how the failures happened
without opening every frame strip.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from filic.sim.tasks.peg_in_hole import BLOCK_HALF_M, BLOCK_TOP_M, HOLE_HALF_M, PEG_HALF_M, PegInHoleConfig

OUTCOMES = (
    "never left the start",
    "in the hole, short of the bottom",
    "hovering over the hole",
    "stopped above, short of the hole",
    "stopped above, past the hole",
    "on the block face",
    "elsewhere",
)
NEVER_LEFT, IN_HOLE, HOVERING, SHORT_OF_HOLE, PAST_HOLE, ON_FACE, ELSEWHERE = OUTCOMES
START_RADIUS_M = 0.005
ABOVE_FACE_M = 0.003
BELOW_FACE_M = 0.001


def failure_outcome(final_tcp_m: Sequence[float], hole_xy_m: Sequence[float],
                    start_tcp_m: Sequence[float] = PegInHoleConfig.start_tcp_m,
                    block_top_m: float = BLOCK_TOP_M) -> str:
    """One of ``OUTCOMES`` for a trial that ended with the peg tip at ``final_tcp_m`` (m, world), the block's top
    face at ``block_top_m`` (m, world)."""
    tip = np.asarray(final_tcp_m, dtype=float)
    hole = np.asarray(hole_xy_m, dtype=float)
    start = np.asarray(start_tcp_m, dtype=float)
    offset = np.abs(tip[:2] - hole)
    if np.linalg.norm(tip - start) < START_RADIUS_M:
        return NEVER_LEFT
    if tip[2] <= block_top_m - BELOW_FACE_M and np.all(offset <= HOLE_HALF_M - PEG_HALF_M + 0.0005):
        return IN_HOLE
    if tip[2] > block_top_m + ABOVE_FACE_M:
        if np.all(offset <= HOLE_HALF_M):
            return HOVERING
        approach = hole - start[:2]
        along = float(np.dot(tip[:2] - hole, approach)) / max(float(np.linalg.norm(approach)), 1e-9)
        return PAST_HOLE if along > 0.0 else SHORT_OF_HOLE
    if tip[2] > block_top_m - BELOW_FACE_M and np.all(offset <= BLOCK_HALF_M):
        return ON_FACE
    return ELSEWHERE


def failure_summary(per_trial: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts of each outcome over the failed trials that recorded their final pose (and their start pose,
    ``start_tcp_m``, and block face height, ``block_top_m``; the task's defaults otherwise), and for those on the block
    face the median lateral miss and the mean miss vector (mm, world x/y, tip minus hole centre)."""
    counts = dict.fromkeys(OUTCOMES, 0)
    face_misses = []
    for trial in per_trial:
        if trial.get("success") or "final_tcp_m" not in trial or "hole_xy_m" not in trial:
            continue
        start = trial.get("start_tcp_m", PegInHoleConfig.start_tcp_m)  # the trial's own start where recorded
        outcome = failure_outcome(trial["final_tcp_m"], trial["hole_xy_m"], start,
                                  trial.get("block_top_m", BLOCK_TOP_M))
        counts[outcome] += 1
        if outcome == ON_FACE:
            face_misses.append(np.asarray(trial["final_tcp_m"][:2]) - np.asarray(trial["hole_xy_m"]))
    miss = np.array(face_misses).reshape(-1, 2) * 1000.0
    return {
        "counts": counts,
        "face_miss_median_mm": round(float(np.median(np.linalg.norm(miss, axis=1))), 2) if len(miss) else None,
        "face_miss_mean_xy_mm": [round(float(v), 2) for v in miss.mean(0)] if len(miss) else None,
    }
