"""How the scripted expert lands the peg: landing speed and impact, with and without DART and a landing speed.

    python scripts/expert_landing.py [--episodes 12] [--search spiral] [--landing-speed 0.005]

Plays the expert as ``filic collect`` does (decoupled stiffness, friction feed-forward 1, no cameras) on seeds
0..N-1 for four settings: DART 1.5 mm or none, times the default descent or ``--landing-speed`` (m/s) over the
last 3 mm above the face. Prints medians over the episodes that land of the landing speed (mm/s), the
landing's largest 0.5 ms force (N) and the trial's largest (N); the episodes that land, the steps taken (median)
and the insertions (``filic.eval.landing`` definitions, plant truth).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from filic.eval.landing import LandingTracker
from filic.sim.env import EnvConfig, PegInHoleEnv
from filic.teleop.collect import corrective_attempt, play_expert_episode


class _Traced:
    """``env`` whose every step also feeds ``landing`` (a ``LandingTracker`` started from the observation ``obs``
    it was just reset to)."""

    def __init__(self, env: PegInHoleEnv, obs: dict[str, Any]) -> None:
        self.env = env
        self.landing = LandingTracker(obs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def step(self, action: np.ndarray) -> Any:
        out = self.env.step(action)
        self.landing.step(out[0], out[4])
        return out


def episode(env: PegInHoleEnv, seed: int, dart_m: float, search: str, overrides: dict[str, Any]) -> dict[str, Any]:
    obs, _ = env.reset(seed=seed)
    traced = _Traced(env, obs)
    success, _, _ = play_expert_episode(traced, obs, seed, corrective_attempt(seed), dart_m, None, search, overrides)
    landed = traced.landing.landing()
    return {"success": success, "steps": traced.landing.ticks, "speed": landed["speed_mm_s"],
            "landing_peak": landed["peak_n"], "peak": traced.landing.peak_n}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--search", default="spiral", choices=["direct", "spiral", "spiral_random"])
    parser.add_argument("--landing-speed", type=float, default=0.005, help="m/s")
    args = parser.parse_args()
    env = PegInHoleEnv(EnvConfig(render=False, friction_compensation=1.0, compliance_decoupling=True))
    print("| DART | expert | landing speed mm/s | landing peak N | trial peak N | landed | steps | inserted |")
    print("|---|---|---|---|---|---|---|---|")
    for dart_m in (0.0015, 0.0):
        for overrides in ({}, {"landing_speed": args.landing_speed}):
            rows = [episode(env, s, dart_m, args.search, overrides) for s in range(args.episodes)]

            landed = [r for r in rows if r["speed"] is not None]  # an aim straight into the hole may never land

            def med(key: str, over: list[dict[str, Any]] = landed) -> float:
                return float(np.median([r[key] for r in over])) if over else float("nan")

            name = f"landing_speed={args.landing_speed:g}" if overrides else "default"
            print(f"| {dart_m * 1000:g} mm | {name} | {med('speed'):.1f} | {med('landing_peak'):.1f} | "
                  f"{med('peak'):.1f} | {len(landed)} | {med('steps', rows):.0f} | "
                  f"{sum(r['success'] for r in rows)}/{len(rows)} |",
                  flush=True)


if __name__ == "__main__":
    main()
