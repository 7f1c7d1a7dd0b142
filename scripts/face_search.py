"""What the tip does on the block face: when it touches, lifts off and drops in, per traced trial and per demonstration.

    python scripts/face_search.py EVAL_OUT [EVAL_OUT ...] [--dataset DATASET]

EVAL_OUT: a ``filic eval --trace ...`` output folder (``metrics.json`` and ``traces/trace_XXX.csv``). Per traced
trial: the time (s, since the episode's first tick) the tip first comes within ``--on-mm`` of the face, the first
later time it is more than ``--lift-mm`` above the face, the time it is first ``--in-mm`` below it (in the hole);
over the time on the face the commanded target's roughness (RMS of the per-tick second difference of the target,
mm, world x/y and z), the target's median lead over the tip in x/y (mm) and the median true press (N, plant truth,
-fz at the TCP). With ``--dataset``, the same touch and drop times of every demonstration, to compare the policy's
search with the longest the expert needed. Heights come from the traced tip (m, world) against the trial's
``block_top_m``; demonstrations are compared with the block top ``--face-z-mm`` (the fixed-height default task).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def first(mask: np.ndarray, t: np.ndarray) -> float | None:
    """The first time where ``mask`` holds (s), None if it never does."""
    idx = np.nonzero(mask)[0]
    return float(t[idx[0]]) if len(idx) else None


def trial_figures(trace: np.ndarray, face_z_m: float, on_mm: float, lift_mm: float,
                  in_mm: float) -> dict[str, float | None]:
    """Touch, lift-off and drop times (s) and the on-face roughness, lead (mm) and press (N) of one trace."""
    t = trace["t_s"]
    above_mm = (trace["state_z_m"] - face_z_m) * 1000
    touch = first(above_mm < on_mm, t)
    if touch is None:
        return {"touch_s": None, "lift_s": None, "in_s": None, "rough_xy_mm": None, "rough_z_mm": None,
                "lead_xy_mm": None, "press_n": None}
    after = t >= touch
    lift = first(after & (above_mm > lift_mm), t)
    dropped = first(above_mm < -in_mm, t)
    face = after & (t < (dropped if dropped is not None else np.inf))
    target = np.stack([trace["action_x_m"], trace["action_y_m"], trace["action_z_m"]], 1)[face] * 1000
    tip = np.stack([trace["state_x_m"], trace["state_y_m"]], 1)[face] * 1000
    second = np.diff(target, 2, axis=0)
    rough = len(second) > 0
    return {"touch_s": touch, "lift_s": lift, "in_s": dropped,
            "rough_xy_mm": float(np.sqrt((second[:, :2] ** 2).sum(1).mean())) if rough else None,
            "rough_z_mm": float(np.sqrt((second[:, 2] ** 2).mean())) if rough else None,
            "lead_xy_mm": float(np.median(np.hypot(*(target[:, :2] - tip).T))) if len(tip) else None,
            "press_n": float(np.median(-trace["wrench_true_fz_n"][face])) if face.any() else None}


def _fmt(x: float | bool | None, digits: int = 2) -> str:
    if x is None:
        return "-"
    return str(x) if isinstance(x, bool) else f"{x:.{digits}f}"


def report_eval(out: Path, on_mm: float, lift_mm: float, in_mm: float) -> None:
    if not (out / "metrics.json").is_file():
        raise SystemExit(f"face_search: {out} holds no metrics.json (not a filic eval output folder)")
    metrics = json.loads((out / "metrics.json").read_text())
    print(f"\n{out} ({metrics.get('execution')})")
    print("| trial | inserted | touch s | lift-off s | in s | roughness x/y mm | z mm | lead x/y mm | press N |")
    print("|---|---|---|---|---|---|---|---|---|")
    for trial in metrics["per_trial"]:
        path = out / "traces" / f"trace_{trial['trial']:03d}.csv"
        if not path.exists():
            continue
        f = trial_figures(np.genfromtxt(path, delimiter=",", names=True), trial["block_top_m"], on_mm, lift_mm,
                          in_mm)
        print(f"| {trial['trial']} | {trial['success']} | {_fmt(f['touch_s'])} | {_fmt(f['lift_s'])} | "
              f"{_fmt(f['in_s'])} | {_fmt(f['rough_xy_mm'])} | {_fmt(f['rough_z_mm'])} | {_fmt(f['lead_xy_mm'])} | "
              f"{_fmt(f['press_n'], 1)} |")


def report_dataset(root: Path, face_z_m: float, on_mm: float, in_mm: float) -> None:
    from filic.data.lerobot import LeRobotDataset

    data = LeRobotDataset.open(root)
    searches, drops = [], []
    for e in range(data.num_episodes):
        frames = data.episode(e)
        t = frames["timestamp"].astype(float)
        above_mm = (frames["observation.state"][:, 2] - face_z_m) * 1000
        touch, dropped = first(above_mm < on_mm, t), first(above_mm < -in_mm, t)
        if touch is not None and dropped is not None:
            searches.append(dropped - touch)
            drops.append(dropped)
    if not searches:
        print(f"\n{root}: no demonstration both touched the face and went in")
        return
    q = (50, 90, 100)
    print(f"\n{root}: {len(searches)} of {data.num_episodes} demonstrations touch and go in; time on the face "
          f"(s) median / 90th pct / max {' / '.join(f'{v:.2f}' for v in np.percentile(searches, q))}; "
          f"in the hole by (s) {' / '.join(f'{v:.2f}' for v in np.percentile(drops, q))}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evals", nargs="*", type=Path, help="filic eval --trace output folders")
    parser.add_argument("--dataset", type=Path, help="a recorded dataset (filic collect) to compare with")
    parser.add_argument("--on-mm", type=float, default=0.5, help="on the face: the tip less than this above it")
    parser.add_argument("--lift-mm", type=float, default=2.0, help="lifted off: more than this above the face")
    parser.add_argument("--in-mm", type=float, default=1.5, help="in the hole: more than this below the face")
    parser.add_argument("--face-z-mm", type=float, default=40.0, help="the demonstrations' block top (mm, world z)")
    args = parser.parse_args()
    for out in args.evals:
        report_eval(out, args.on_mm, args.lift_mm, args.in_mm)
    if args.dataset is not None:
        report_dataset(args.dataset, args.face_z_mm / 1000, args.on_mm, args.in_mm)


if __name__ == "__main__":
    main()
