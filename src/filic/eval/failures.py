"""Where a failed peg-in-hole trial ended, named from its true final TCP position (peg tip, m, world).

Outcomes, checked in this order:

- ``never left the start``: within 5 mm of the start pose;
- ``in the hole, short of the bottom``: tip below the mouth (1 mm or more) and inside the hole's footprint;
- ``stopped above the block``: tip more than 3 mm above the top face (a policy that hovers, a fixed point);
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
    "stopped above the block",
    "on the block face",
    "elsewhere",
)
START_RADIUS_M = 0.005
ABOVE_FACE_M = 0.003
BELOW_FACE_M = 0.001


def failure_outcome(final_tcp_m: Sequence[float], hole_xy_m: Sequence[float],
                    start_tcp_m: Sequence[float] = PegInHoleConfig.start_tcp_m) -> str:
    """One of ``OUTCOMES`` for a trial that ended with the peg tip at ``final_tcp_m`` (m, world)."""
    tip = np.asarray(final_tcp_m, dtype=float)
    offset = np.abs(tip[:2] - np.asarray(hole_xy_m, dtype=float))
    if np.linalg.norm(tip - np.asarray(start_tcp_m, dtype=float)) < START_RADIUS_M:
        return OUTCOMES[0]
    if tip[2] <= BLOCK_TOP_M - BELOW_FACE_M and np.all(offset <= HOLE_HALF_M - PEG_HALF_M + 0.0005):
        return OUTCOMES[1]
    if tip[2] > BLOCK_TOP_M + ABOVE_FACE_M:
        return OUTCOMES[2]
    if tip[2] > BLOCK_TOP_M - BELOW_FACE_M and np.all(offset <= BLOCK_HALF_M):
        return OUTCOMES[3]
    return OUTCOMES[4]


def failure_summary(per_trial: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Counts of each outcome over the failed trials that recorded their final pose (and their start pose,
    ``start_tcp_m``; the task's default start otherwise), and for those on the block
    face the median lateral miss and the mean miss vector (mm, world x/y, tip minus hole centre)."""
    counts = dict.fromkeys(OUTCOMES, 0)
    face_misses = []
    for trial in per_trial:
        if trial.get("success") or "final_tcp_m" not in trial or "hole_xy_m" not in trial:
            continue
        start = trial.get("start_tcp_m", PegInHoleConfig.start_tcp_m)  # the trial's own start where recorded
        outcome = failure_outcome(trial["final_tcp_m"], trial["hole_xy_m"], start)
        counts[outcome] += 1
        if outcome == OUTCOMES[3]:
            face_misses.append(np.asarray(trial["final_tcp_m"][:2]) - np.asarray(trial["hole_xy_m"]))
    miss = np.array(face_misses).reshape(-1, 2) * 1000.0
    return {
        "counts": counts,
        "face_miss_median_mm": round(float(np.median(np.linalg.norm(miss, axis=1))), 2) if len(miss) else None,
        "face_miss_mean_xy_mm": [round(float(v), 2) for v in miss.mean(0)] if len(miss) else None,
    }
