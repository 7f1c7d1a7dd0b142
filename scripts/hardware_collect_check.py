"""The recording path's timing: ``filic hardware collect --sim`` driven by a scripted operator, then its record.

    python scripts/hardware_collect_check.py --out OUT [--episodes 3] [--seconds 8] [--image-size 96x128]

The scripted device presses record, moves the TCP in a slow square above the block for ``--seconds`` (3 cm/s full
speed, a third of it), and presses record again to save; ``--episodes`` times. Everything else is the command as a
person runs it: the plant behind MIT motors on a virtual CAN bus, the inner loop in its own thread on the wall
clock, the cameras rendered from the plant, every frame written to the dataset's video at once. It prints the
session's figures (25 Hz ticks late, the tick's work, the host loop's period error, lost replies) and checks the
dataset (``filic dataset check``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SQUARE = ((1.0, (0.33, 0.0, 0.0)), (1.0, (0.0, 0.33, 0.0)), (1.0, (-0.33, 0.0, 0.0)), (1.0, (0.0, -0.33, 0.0)))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="the dataset folder (must not exist)")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=8.0, help="each episode's length (s)")
    parser.add_argument("--image-size", default="96x128")
    args = parser.parse_args(argv)
    if args.out.exists():
        print(f"hardware_collect_check: {args.out} exists; give a new folder", file=sys.stderr)
        return 2
    from filic.cli import main as filic
    from filic.data.check import check_dataset
    from filic.hardware import collect
    from filic.teleop.devices import ScriptedDevice

    ticks = round(args.seconds * 25)
    segments = [(1.0, (0.0, 0.0, 0.0))]
    events: dict[int, Sequence[str]] = {}
    for k in range(args.episodes):
        start = 25 + k * (ticks + 25)
        events[start] = ["record"]
        events[start + ticks] = ["record"]
    laps = round(args.seconds / 4) + 1
    for _ in range(args.episodes):
        segments += [*SQUARE * laps, (1.0, (0.0, 0.0, 0.0))]

    def device(name: str) -> Any:
        return ScriptedDevice(segments, events=events)

    collect._make_device = device  # type: ignore[assignment]  # the scripted operator in the gamepad's place
    code = filic(["hardware", "collect", "--sim", "--out", str(args.out), "--episodes", str(args.episodes),
                  "--image-size", args.image_size, "--max-seconds", str(args.seconds + 5)])
    if code != 0:
        return code
    record = json.loads((args.out / "meta" / "filic_collection.json").read_text())
    session = record["sessions"][-1]
    problems = check_dataset(args.out)
    keys = ("saved", "ticks", "late_ticks", "tick_work_ms_median", "tick_work_ms_p95", "host_ticks",
            "period_error_us_median", "period_error_us_p99", "period_error_us_max", "overruns", "lost_replies")
    lines = [f"hardware collect --sim, {args.episodes} episodes of {args.seconds:g} s at {args.image_size}:", "",
             "| figure | value |", "|---|---|", *[f"| {k} | {session[k]} |" for k in keys],
             f"| episode lengths (frames) | {[a['frames'] for a in record['attempts']]} |",
             f"| dataset check | {'sound' if not problems else '; '.join(problems)} |"]
    print("\n".join(lines))
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
