"""The joint tare against the load tare, and the hold before either, under a tool payload the twin does not know.

    python scripts/load_tare_check.py [--payload-g 1000] [--episodes 12] [--profile default]

Per episode (the peg-in-hole start, payload uniform in 0..G g as ``filic collect --payload-g`` draws it; the same
episodes for every variant): hold the start pose 1 s, then move through free air to a seeded point within +-8 cm
sideways and 0..10 cm up over 1.4 s and hold it to 3 s. The error is the estimate's force minus the plant's true
contact force (none: free air), N, at the end of the first hold and at the end. Variants: the joint tare after the
loop's 2-tick hold (the paper's, every protocol before --tare-load), the joint tare after a 1 s hold, the load tare
after 2 ticks, the load tare after 1 s (``--tare-load``), and the same with the identified load fed forward by the
inner loop (``EnvConfig.load_feedforward``). Medians over the episodes, the identified mass over the true one for
payloads above 100 g, and how far the true TCP is off its target (mm: the sag under the load).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from filic.errors import FilicError

VARIANTS = (("joint tare, 2 ticks (the paper's)", False, None, False), ("joint tare, 1 s", False, 1.0, False),
            ("load tare, 2 ticks", True, 0.008, False), ("load tare, 1 s (--tare-load)", True, None, False),
            ("load tare, 1 s, the load fed forward", True, None, True))


def run_variant(tare_load: bool, settle_s: float | None, load_feedforward: bool, payload_kg: float, episodes: int,
                profile: str) -> np.ndarray:
    """Rows (payload kg, identified kg, hold error N, moved error N, sag at the hold mm, miss at the end mm), one
    per episode."""
    from filic.sim.env import EnvConfig, PegInHoleEnv
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

    env = PegInHoleEnv(EnvConfig(profile=profile, render=False, tare_load=tare_load, tare_settle_s=settle_s,
                                 load_feedforward=load_feedforward, task=PegInHoleConfig(payload_kg=payload_kg)))
    rows = []
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        start = obs["observation.state"][:3].astype(float).copy()
        offset = np.random.default_rng(1000 + seed).uniform([-0.08, -0.08, 0.0], [0.08, 0.08, 0.10])
        errors, misses = [], []
        for k in range(100):  # 25 Hz: 1 s hold, 1.4 s move, 0.6 s hold
            target = start + offset * float(np.clip((k - 24) / 35, 0.0, 1.0))
            obs, *_, step = env.step(target)
            errors.append(float(np.linalg.norm(obs["observation.wrench"][:3] - obs["observation.wrench_true"][:3])))
            misses.append(1000 * float(np.linalg.norm(step["tcp_true"] - target)))
        rows.append((info["payload_kg"], info["tare_load_kg"], errors[24], errors[-1], misses[24], misses[-1]))
    env.close()
    return np.array(rows)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--payload-g", type=float, default=1000.0)
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--profile", default="default")
    args = parser.parse_args(argv)
    try:
        if not 0.0 < args.payload_g <= 1000.0 or args.episodes < 1:
            raise FilicError("--payload-g must be in (0, 1000] g and --episodes at least 1")
        print(f"payload 0..{args.payload_g:g} g, {args.episodes} episodes, profile {args.profile}; force error "
              "|F_est - F_true| (N), medians\n")
        print("| tare | at the start pose, 1 s | after the move, 3 s | identified / true mass (> 100 g) | "
              "TCP off its target at 1 s / at 3 s (mm) |")
        print("|---|---|---|---|---|")
        for name, load, settle, feed in VARIANTS:
            r = run_variant(load, settle, feed, args.payload_g / 1000, args.episodes, args.profile)
            heavy = r[:, 0] > 0.1
            ratio = f"{np.median(r[heavy, 1] / r[heavy, 0]):.3f}" if load and heavy.any() else "-"
            print(f"| {name} | {np.median(r[:, 2]):.2f} | {np.median(r[:, 3]):.2f} | {ratio} | "
                  f"{np.median(r[:, 4]):.2f} / {np.median(r[:, 5]):.2f} |", flush=True)
    except FilicError as e:
        print(f"load_tare_check: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
