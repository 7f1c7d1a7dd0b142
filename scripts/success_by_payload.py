"""Successes by the tool's payload, per evaluated policy of a ``filic experiment table2 --payload-g`` OUT.

    python scripts/success_by_payload.py OUT [--bins 3] [--folder eval] [--dataset D]

Reads ``OUT/<folder>/<policy>/metrics.json`` (every policy evaluated there) and splits its trials into ``--bins``
equal payload ranges between 0 and the recording's ``--payload-g``. A trial's payload is its own ``payload_kg``
where the evaluation recorded it; evaluations from before that field are given the payload their trial's seed
draws (``PegInHoleEnv.reset(seed=...)``, the same draw the trial made). Prints successes/trials per range and the
mean payload (g) of the failures and of the successes.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path
from typing import Any

import numpy as np

from filic.data.protocol import LoopProtocol
from filic.errors import FilicError
from filic.eval.table2 import evaluated_trials, payload_ranges, table2_dataset


def seed_payloads(seeds: set[int], record: dict[str, Any]) -> dict[int, float]:
    """The payload (kg) each trial seed draws on the recording's task, one environment for all of them."""
    if not seeds:
        return {}
    from filic.sim.env import EnvConfig, PegInHoleEnv

    env = PegInHoleEnv(EnvConfig(render=False, task=LoopProtocol.of(record).task()))
    drawn = {seed: float(env.reset(seed=seed)[1]["payload_kg"]) for seed in sorted(seeds)}
    env.close()
    return drawn


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path)
    parser.add_argument("--bins", type=int, default=3)
    parser.add_argument("--folder", default="eval", help="the evaluations' folder in OUT (eval, eval_clock_held, ...)")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="the recording OUT was trained on where OUT neither holds it (OUT/dataset) nor names it "
                             "in its metrics.json: an OUT of table2 --dataset D from before that was kept")
    args = parser.parse_args(argv)
    try:
        if args.bins < 1:
            raise FilicError("--bins must be at least 1")
        record, evaluations = evaluated_trials(args.out, args.folder, args.dataset)
        top = LoopProtocol.of(record).payload_kg
        if top <= 0:
            raise FilicError(f"{table2_dataset(args.out, args.dataset)} was recorded without a payload (--payload-g)")
        edges, _ = payload_ranges([], top, args.bins)
        ranges = " / ".join(f"{1000 * a:.0f}-{1000 * b:.0f}" for a, b in itertools.pairwise(edges))
        print(f"successes per payload range ({ranges} g)")
        # the policies share their trials' seeds: each seed without a recorded payload is drawn once
        drawn = seed_payloads({int(t["seed"]) for trials in evaluations.values() for t in trials
                               if "payload_kg" not in t}, record)
        for name, trials in evaluations.items():
            load = np.array([t["payload_kg"] if "payload_kg" in t else drawn[int(t["seed"])] for t in trials])
            ok = np.array([bool(t["success"]) for t in trials])
            _, which = payload_ranges(load, top, args.bins)
            cells = " / ".join(f"{ok[which == k].sum()}/{(which == k).sum()}" for k in range(args.bins))
            fail = f"{1000 * load[~ok].mean():.0f}" if (~ok).any() else "-"
            done = f"{1000 * load[ok].mean():.0f}" if ok.any() else "-"
            print(f"{name}: {ok.sum()}/{len(ok)}; {cells}; mean payload of failures {fail} g, "
                  f"of successes {done} g")
    except (FilicError, OSError, KeyError, ValueError) as e:
        print(f"success_by_payload: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
