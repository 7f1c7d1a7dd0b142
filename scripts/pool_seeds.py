"""Pool table2 OUTs that trained further seeds on one recording (``table2 --dataset D --seed K``, one OUT each).

    python scripts/pool_seeds.py OUT OUT [OUT ...] [--folder eval] [--dataset D] [--across-recordings]
                                 [--out REPORT.md] [--figure POOLED.png]

Prints (and with ``--out`` writes) markdown: each OUT's successes per variant, the pooled rates with Wilson
intervals, every comparison over the pooled trials (Newcombe, Fisher) and stratified by OUT (Mantel-Haenszel, CMH,
and a t interval with the trainings as the units), as ``table2 --seeds N`` reports its own seeds; and the successes
by payload where the recording has one. ``--figure`` also draws each training's rates beside the pooled ones. The
OUTs must share their recording, or with ``--across-recordings`` their protocol (recordings made with other seeds,
``table2 --record-only --seed S``; each recording's pooled successes are added). Their trials are the same seeded
episodes either way.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from filic.errors import FilicError
from filic.eval.table2 import pooled_outs_report


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("outs", nargs="+", type=Path, help="table2 OUT folders, one training seed each")
    parser.add_argument("--folder", default="eval", help="the evaluations' folder in each OUT (eval, ...)")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="the shared recording, for OUTs that neither hold it (OUT/dataset) nor name it in their "
                             "metrics.json (table2 runs from before that was kept)")
    parser.add_argument("--across-recordings", action="store_true",
                        help="pool OUTs trained on different recordings of one protocol (recorded with other seeds)")
    parser.add_argument("--out", type=Path, default=None, help="also write the markdown here")
    parser.add_argument("--figure", type=Path, default=None,
                        help="also draw each training's success rates and the pooled ones in this PNG (the markdown "
                             "links it by its name: put it beside --out)")
    args = parser.parse_args(argv)
    try:
        if args.figure is not None and args.figure.suffix.lower() != ".png":
            raise FilicError(f"--figure must name a .png file, got {args.figure}")
        report = pooled_outs_report(args.outs, args.folder, args.dataset, args.across_recordings, args.figure)
        if args.out is not None:
            args.out.write_text(report)
    except (FilicError, OSError, KeyError, ValueError, TypeError) as e:
        print(f"pool_seeds: {e}", file=sys.stderr)
        return 2
    print(report, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
