"""The recorded wrench estimate's error against the plant's true contact wrench, by the episode's payload.

    python scripts/wrench_error_by_payload.py DATASET [--bins 3]

For a recording made with ``filic collect --payload-g G``: per episode, the median error (estimate minus truth,
``observation.wrench`` - ``observation.wrench_true``, N, world, robot on environment) of f_x and f_z over the frames
in free air (true force below 0.5 N), and the median error norm over the frames in contact; then the medians of
those over the episodes in each of ``--bins`` equal payload ranges.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

from filic.data.collection import collection_path, load_collection
from filic.data.lerobot import LeRobotDataset
from filic.data.protocol import LoopProtocol
from filic.errors import FilicError
from filic.eval.table2 import payload_ranges


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--bins", type=int, default=3)
    args = parser.parse_args(argv)
    try:
        if not collection_path(args.dataset).exists():
            raise FilicError(f"{args.dataset} holds no FILIC recording")
        top = LoopProtocol.of(load_collection(args.dataset)).payload_kg
        if top <= 0 or args.bins < 1:
            raise FilicError(f"{args.dataset} was recorded without --payload-g (or --bins < 1)")
        ds = LeRobotDataset.open(args.dataset)
        rows = []
        for i in range(ds.num_episodes):
            ep = ds.episode(i)
            est = np.asarray(ep["observation.wrench"], dtype=float)[:, :3]
            true = np.asarray(ep["observation.wrench_true"], dtype=float)[:, :3]
            err, free = est - true, np.linalg.norm(true, axis=1) < 0.5
            contact = float(np.median(np.linalg.norm(err[~free], axis=1))) if (~free).any() else np.nan
            rows.append((float(ds.episode_meta(i)["payload_kg"]), np.median(err[free, 0]), np.median(err[free, 2]),
                         contact))
        r = np.array(rows)
        edges, which = payload_ranges(r[:, 0], top, args.bins)  # each episode in one range, as the trials are
        for i, (a, b) in enumerate(itertools.pairwise(edges)):
            k = which == i
            if not k.any():
                continue
            print(f"{1000 * a:.0f}-{1000 * b:.0f} g: {k.sum()} episodes; free air: f_x {np.median(r[k, 1]):+.2f} N, "
                  f"f_z {np.median(r[k, 2]):+.2f} N; in contact: |error| {np.nanmedian(r[k, 3]):.2f} N")
    except (FilicError, OSError, KeyError, ValueError) as e:
        print(f"wrench_error_by_payload: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
