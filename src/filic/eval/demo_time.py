"""Successes within the demonstrations' time: which insertions of a policy come no later than the slowest
demonstration's, and which come after every demonstration had already ended.

An insertion after the longest demonstration is behaviour at a time no training frame had. For a policy that reads
the episode clock (``episode_time``) its time features there repeat those of an earlier phase for every period
shorter than the elapsed time, so such successes can come from the clock coming round rather than from the
observation (docs/experiments.md, thirtieth session)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from filic.eval.stats import wilson_interval


def demonstration_end_times(dataset: Any) -> list[float]:
    """Each episode's duration (s) of a ``LeRobotDataset``: an expert demonstration ends on the tick its peg tip
    passes the trials' success test, so this is its time to insert, on the trials' clock (steps / fps)."""
    return [float(dataset.episode_meta(i)["duration_s"]) for i in range(dataset.num_episodes)]


def split_successes(success_times_s: Sequence[float], trials: int, limit_s: float) -> dict[str, Any]:
    """Successes at or before ``limit_s`` (s since the trial's first tick) and after it; the rate within, with its
    Wilson 95 % interval, over all ``trials``."""
    if trials <= 0:
        raise ValueError(f"trials must be positive, got {trials}")
    within = sum(t <= limit_s + 1e-9 for t in success_times_s)
    return {"limit_s": limit_s, "trials": trials, "successes": within, "successes_after": len(success_times_s) - within,
            "success_rate": within / trials, "ci95": list(wilson_interval(within, trials))}
