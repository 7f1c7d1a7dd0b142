"""How the peg lands on the block: the tip's speed just before first contact and the impact it makes.

The largest true contact force of a trial (any 0.5 ms physics step) is mostly the landing's impact, not the
press of the search: a policy that comes down faster hits harder, and no 25 Hz estimate (nor the force stop
acting on it) can see a spike of a few milliseconds. One definition for demonstrations and trials, from the
frames both record at 25 Hz:

- touch: the first tick whose 40 ms mean true contact force exceeds ``TOUCH_FORCE_N`` (plant truth, ``observation.
  wrench_true``);
- landing speed (mm/s, positive downward): the EE's (peg tip's) fall over the tick before the touch tick, from
  ``observation.state`` z (the measured pose, as the policy sees it), i.e. free flight;
- landing peak (N, trials only): the largest 0.5 ms force from the tick before the touch tick to ``AFTER_TICKS``
  after it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

TOUCH_FORCE_N = 1.0
TICK_S = 0.04  # one policy tick (25 Hz)
AFTER_TICKS = 2


def landing(z_m: ArrayLike, force_mean_n: ArrayLike, step_peak_n: ArrayLike | None = None) -> dict[str, Any]:
    """The landing of one episode. ``z_m[i]``: the EE height (m) at frame i (i = 0 before the first tick);
    ``force_mean_n[i]``: the 40 ms mean true |F| (N) of the tick ending at frame i; ``step_peak_n[i]``: its
    largest 0.5 ms |F| (N), or None. Returns ``touch_tick`` (None: never touched), ``speed_mm_s`` (None when
    the touch comes before two ticks of flight) and ``peak_n`` (None without ``step_peak_n``)."""
    z = np.asarray(z_m, dtype=float)
    force = np.asarray(force_mean_n, dtype=float)
    if z.shape != force.shape:
        raise ValueError(f"landing: {len(z)} heights but {len(force)} forces")
    touched = np.flatnonzero(force > TOUCH_FORCE_N)
    if touched.size == 0:
        return {"touch_tick": None, "speed_mm_s": None, "peak_n": None}
    t = int(touched[0])
    speed = float((z[t - 2] - z[t - 1]) / TICK_S * 1000.0) if t >= 2 else None
    peak = None
    if step_peak_n is not None:
        peaks = np.asarray(step_peak_n, dtype=float)
        peak = float(peaks[max(t - 1, 0):t + AFTER_TICKS + 1].max())
    return {"touch_tick": t, "speed_mm_s": speed, "peak_n": peak}


class LandingTracker:
    """Keeps ``landing``'s per-frame inputs of one episode as it runs: from the observation it was reset to,
    then one ``step(obs, info)`` per tick with the environment's observation and info (``true_force_peak_n``:
    the tick's largest 0.5 ms true |F|, N)."""

    def __init__(self, obs: dict[str, Any]) -> None:
        self.heights: list[float] = []  # EE height (m) per frame
        self.forces: list[float] = []  # 40 ms mean true |F| (N) per frame
        self.step_peaks = [0.0]  # largest 0.5 ms true |F| (N) per frame (none before the first tick)
        self._keep(obs)

    def _keep(self, obs: dict[str, Any]) -> None:
        self.heights.append(float(obs["observation.state"][2]))
        self.forces.append(float(np.linalg.norm(obs["observation.wrench_true"][:3])))

    def step(self, obs: dict[str, Any], info: dict[str, Any]) -> None:
        """Keep one tick's frame."""
        self._keep(obs)
        self.step_peaks.append(float(info.get("true_force_peak_n") or 0.0))

    @property
    def ticks(self) -> int:
        return len(self.step_peaks) - 1

    @property
    def peak_n(self) -> float:
        """The episode's largest 0.5 ms true |F| (N)."""
        return max(self.step_peaks)

    @property
    def peak_frame_n(self) -> float:
        """The episode's largest 40 ms mean true |F| (N), the frame before the first tick not counted."""
        return max(self.forces[1:], default=0.0)

    def landing(self) -> dict[str, Any]:
        """``landing`` of the frames kept so far."""
        return landing(self.heights, self.forces, self.step_peaks)


def demonstration_landings(dataset: Any) -> list[float]:
    """The landing speeds (mm/s) of a ``LeRobotDataset``'s episodes that touch after two ticks of flight."""
    speeds = []
    for i in range(dataset.num_episodes):
        ep = dataset.episode(i)
        z = np.asarray(ep["observation.state"], dtype=float)[:, 2]
        force = np.linalg.norm(np.asarray(ep["observation.wrench_true"], dtype=float)[:, :3], axis=1)
        speed = landing(z, force)["speed_mm_s"]
        if speed is not None:
            speeds.append(speed)
    return speeds


def landing_summary(per_trial: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Medians over the trials that landed: speed (mm/s), landing peak (N), and the share of those trials whose
    largest 0.5 ms force of the whole trial is the landing's. Trials recorded before the landing existed count
    as not landed."""
    landed = [r for r in per_trial if r.get("landing_speed_mm_s") is not None]
    if not landed:
        return {"landed": 0, "landing_speed_mm_s_median": None, "landing_peak_n_median": None,
                "landing_peak_share": None}
    peaks = [r["landing_peak_n"] for r in landed]
    return {
        "landed": len(landed),
        "landing_speed_mm_s_median": float(np.median([r["landing_speed_mm_s"] for r in landed])),
        "landing_peak_n_median": float(np.median(peaks)),
        "landing_peak_share": float(np.mean([p >= r["peak_force_n"] for p, r in zip(peaks, landed)])),
    }
