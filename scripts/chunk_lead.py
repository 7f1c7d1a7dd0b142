"""What a policy commands at each place of its open-loop chunk, once the peg has met the block, per traced trial.

    python scripts/chunk_lead.py EVAL_OUT [EVAL_OUT ...]

EVAL_OUT: a ``filic eval --trace ...`` output folder with chunk execution (``metrics.json`` and
``traces/trace_XXX.csv``). The policy runs at ticks 0, N, 2N, ... (N = ``action_steps``) and the N targets of each
chunk are executed open loop, so a policy that starts every chunk the same way (a lift, then a press) shows as a
lead that depends on the tick's place k = tick mod N. Per traced trial, from the first tick the tip is within 1 mm
above the face (``block_top_m``) to the end: the commanded z lead over the tip (mm, target - tip, world; < 0 pushes
down) at each k, its mean, the mean x/y lead (mm, world), the mean true side force |f_xy| and press -f_z at the TCP
(N, plant truth, robot on environment), and the depth (mm below the face) at the end.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def chunk_figures(trace: np.ndarray, face_z_m: float, action_steps: int) -> dict[str, Any] | None:
    """The trial's figures from its first tick at the face (None where the tip never came within 1 mm of it)."""
    z = trace["state_z_m"]
    at = np.nonzero(z < face_z_m + 0.001)[0]
    if not len(at):
        return None
    ticks = np.arange(at[0], len(z))
    lead_mm = (np.stack([trace[f"action_{a}_m"] - trace[f"state_{a}_m"] for a in "xyz"], 1)[ticks]) * 1000
    place = ticks % action_steps
    return {"landed_s": float(trace["t_s"][at[0]]),
            "lead_z_by_place_mm": [float(lead_mm[place == k, 2].mean()) if (place == k).any() else None
                                   for k in range(action_steps)],
            "lead_z_mm": float(lead_mm[:, 2].mean()),
            "lead_xy_mm": [float(v) for v in lead_mm[:, :2].mean(0)],
            "side_n": float(np.hypot(trace["wrench_true_fx_n"], trace["wrench_true_fy_n"])[ticks].mean()),
            "press_n": float(-trace["wrench_true_fz_n"][ticks].mean()),
            "depth_mm": float((face_z_m - z[-1]) * 1000)}


def _f(x: float | None) -> str:
    return "-" if x is None else f"{x:+.2f}"


def report(out: Path) -> None:
    try:
        metrics = json.loads((out / "metrics.json").read_text())
        trials, steps = metrics["per_trial"], int(metrics["action_steps"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise SystemExit(f"chunk_lead: {out} is not a filic eval output folder ({e})") from None
    if metrics.get("execution") != "chunk":
        raise SystemExit(f"chunk_lead: {out} was evaluated with {metrics.get('execution')} execution, not chunk")
    print(f"\n{out} (action_steps {steps})")
    print("| trial | inserted | at face s | z lead by place in the chunk mm | z lead mm | x/y lead mm | side N | "
          "press N | depth mm |")
    print("|---|---|---|---|---|---|---|---|---|")
    for trial in trials:
        path = out / "traces" / f"trace_{trial['trial']:03d}.csv"
        if not path.exists():
            continue
        f = chunk_figures(np.genfromtxt(path, delimiter=",", names=True), trial["block_top_m"], steps)
        if f is None:
            print(f"| {trial['trial']} | {trial['success']} | never | - | - | - | - | - | - |")
            continue
        print(f"| {trial['trial']} | {trial['success']} | {f['landed_s']:.2f} | "
              f"{' / '.join(map(_f, f['lead_z_by_place_mm']))} | {_f(f['lead_z_mm'])} | "
              f"{' / '.join(map(_f, f['lead_xy_mm']))} | {f['side_n']:.1f} | {f['press_n']:.1f} | "
              f"{f['depth_mm']:.1f} |")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("evals", nargs="+", type=Path, help="filic eval --trace output folders")
    for out in parser.parse_args(argv).evals:
        report(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
