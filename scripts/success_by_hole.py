"""Successes by where the hole was drawn, per evaluated policy of a ``filic experiment table2 --hole-range-mm`` OUT.

    python scripts/success_by_hole.py OUT [--bins 3] [--folder eval] [--dataset D]

Reads ``OUT/<folder>/<policy>/metrics.json`` (every policy evaluated there) and splits its trials into ``--bins``
equal ranges of the hole's offset from its nominal centre (mm, the larger of |dx| and |dy|, between 0 and the
recording's ``--hole-range-mm``), from each trial's ``hole_xy_m``. Prints successes/trials per range, then the
successes in each half of x (towards the robot, dx < 0, and away from it) and of y.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

from filic.data.protocol import LoopProtocol
from filic.errors import FilicError
from filic.eval.table2 import evaluated_trials
from filic.sim.tasks.peg_in_hole import PegInHoleConfig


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
        reach = LoopProtocol.of(record).hole_range_m
        edges = np.linspace(0.0, reach, args.bins + 1)
        ranges = " / ".join(f"{1000 * a:.0f}-{1000 * b:.0f}" for a, b in itertools.pairwise(edges))
        print(f"successes per hole offset ({ranges} mm, the larger of |dx| and |dy|); then dx < 0 / dx > 0; "
              "dy < 0 / dy > 0")
        nominal = np.array(PegInHoleConfig().hole_xy_m)
        for name, trials in evaluations.items():
            offset = np.array([t["hole_xy_m"] for t in trials], dtype=float) - nominal
            ok = np.array([bool(t["success"]) for t in trials])
            which = np.minimum(np.searchsorted(edges, np.max(np.abs(offset), axis=1), side="right") - 1,
                               args.bins - 1)
            cells = " / ".join(f"{ok[which == k].sum()}/{(which == k).sum()}" for k in range(args.bins))
            halves = "; ".join(" / ".join(f"{ok[side].sum()}/{side.sum()}" for side in (offset[:, i] < 0,
                                                                                      offset[:, i] >= 0))
                               for i in range(2))
            print(f"{name}: {ok.sum()}/{len(ok)}; {cells}; {halves}")
    except (FilicError, OSError, KeyError, ValueError, TypeError) as e:
        print(f"success_by_hole: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
