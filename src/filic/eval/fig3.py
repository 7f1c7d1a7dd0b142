"""``filic experiment fig3``: force/torque traces of demonstrations with their contact events (paper Fig. 3).

For a few peg-in-hole demonstrations (a single-shot one and corrective ones) the estimated wrench (solid) and
the plant's truth (dashed) over time, with the expert's events marked: t1 touch, t2 correction, t3 insertion.
The report also carries the static-load figure (paper Fig. 4), from ``filic estimator static-load``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from filic.errors import FilicError
from filic.outputs import prepare_out, summary, write_metrics

EVENT_LABELS = {"touch": "t1 touch", "correction": "t2 correction", "insertion": "t3 insertion"}


def plot_traces(dataset: Any, episodes: list[int], path: Path) -> list[dict[str, Any]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(episodes), 2, figsize=(11, 2.6 * len(episodes)), squeeze=False)
    described = []
    for row, ep in enumerate(episodes):
        data = dataset.episode(ep)
        meta = dataset.episode_meta(ep)
        t = np.arange(len(data["observation.wrench"])) / dataset.fps
        est, true = data["observation.wrench"], data.get("observation.wrench_true")
        for col, (sl, unit, names) in enumerate(((slice(0, 3), "N", "f"), (slice(3, 6), "Nm", "t"))):
            ax = axes[row][col]
            for i, axis in enumerate("xyz"):
                (line,) = ax.plot(t, est[:, sl][:, i], lw=1.2, label=f"{names}{axis} est")
                if true is not None:
                    ax.plot(t, true[:, sl][:, i], "--", lw=0.8, color=line.get_color(), alpha=0.7)
            for name, step in meta.get("events") or []:
                ax.axvline(step / dataset.fps, color="k", lw=0.8, ls=":")
                ax.annotate(EVENT_LABELS.get(name, name), (step / dataset.fps, ax.get_ylim()[1]), fontsize=7,
                            rotation=90, va="top", ha="right")
            kind = "corrective" if meta.get("corrective") else "single-shot"
            ax.set_title(f"episode {ep} ({kind}): {'force' if col == 0 else 'torque'} (dashed: truth)", fontsize=8)
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.legend(fontsize=7, ncol=3)
        axes[row][0].set_xlabel("time (s)")
        axes[row][1].set_xlabel("time (s)")
        described.append({"episode": ep, "corrective": meta.get("corrective"), "events": meta.get("events"),
                          "peak_force_n": float(np.max(np.linalg.norm(est[:, :3], axis=1)))})
    fig.suptitle("Peg-in-hole demonstrations: estimated wrench with contact events (cf. paper Fig. 3)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return described


def early_touch_marks(root: Path, described: list[dict[str, Any]]) -> bool:
    """Whether ``described`` episodes of the FILIC recording at ``root`` carry touch marks of the version-1
    expert, whose force-only cue fired early in the air when the recording had DART noise."""
    from filic.data.collection import ExpertProtocol, collection_path, load_collection

    if not collection_path(root).exists():
        return False
    touched = any(name == "touch" for d in described for name, _ in d["events"] or [])
    return touched and ExpertProtocol.of(load_collection(root)).early_touch_cue


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic experiment fig3", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True)
    parser.add_argument("--dataset", default=None, help="a collected dataset (default: collect 4 demos in OUT)")
    parser.add_argument("--episodes", default=None, help="comma-separated episode indices (default: first 4)")
    parser.add_argument("--static-load", default=None, help="a static-load OUT folder to reuse (default: run it)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    from filic.data.lerobot import LeRobotDataset

    out = prepare_out(args.out)
    t0 = time.perf_counter()
    root = Path(args.dataset) if args.dataset else out / "demos"
    if not args.dataset:
        from filic.teleop.collect import main as collect_main

        collect_main(["--episodes", "4", "--out", str(root), "--seed", str(args.seed), "--workers", "1"])
    ds = LeRobotDataset.open(root)
    if args.episodes:
        try:
            episodes = [int(x) for x in args.episodes.split(",")]
        except ValueError:
            raise FilicError(f"--episodes takes indices like 0,1,2, got {args.episodes!r}") from None
    else:
        episodes = list(range(min(4, ds.num_episodes)))
    bad = [e for e in episodes if not 0 <= e < ds.num_episodes]
    if bad:
        raise FilicError(f"episodes {bad} not in the dataset (it has {ds.num_episodes})")
    described = plot_traces(ds, episodes, out / "fig3.png")
    static_dir = Path(args.static_load) if args.static_load else out / "static_load"
    if not (static_dir / "metrics.json").exists():
        from filic.estimation.experiments import static_load_main

        static_load_main(["--out", str(static_dir), "--seed", str(args.seed)])
    static = json.loads((static_dir / "metrics.json").read_text())
    rel = static_dir.resolve().relative_to(out.resolve()) if static_dir.resolve().is_relative_to(out.resolve()) \
        else static_dir.resolve()
    lines = ["# Force traces of demonstrations (paper Fig. 3) and static-load accuracy (paper Fig. 4)", "",
             "Estimated wrench (solid; robot-on-environment, world frame, at the TCP) and plant truth (dashed). "
             "Events: t1 the peg touches the block face, t2 the force-guided correction starts, t3 the peg "
             "enters the hole.", ""]
    if early_touch_marks(root, described):
        lines += ["Note: this recording's scripted expert (version 1) noticed touch from the estimated force alone; "
                  "under DART noise its t1 marks (and the corrections after them) land up to a second before the "
                  "peg touches (`filic experiment estimators`). Record it again for true marks.", ""]
    lines += ["![Fig. 3](fig3.png)", "", "| episode | kind | events (s) | peak |f| (N) |", "|---|---|---|---|"]
    for d in described:
        ev = ", ".join(f"{n} {s / ds.fps:.2f}" for n, s in (d["events"] or []))
        lines.append(f"| {d['episode']} | {'corrective' if d['corrective'] else 'single-shot'} | {ev} | "
                     f"{d['peak_force_n']:.1f} |")
    lines += ["", f"## Static load (method `{static['method']}`, profile `{static['profile']}`)", "",
              f"![Fig. 4]({rel}/static_load.png)", "", "| load (kg) | mean error (N) | std (N) |", "|---|---|---|"]
    for m, e, s in zip(static["loads_kg"], static["mean_error_n"], static["std_error_n"]):
        lines.append(f"| {m:g} | {e:+.3f} | {s:.3f} |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    write_metrics(out, {"episodes": described, "dataset": str(root), "static_load": {
        k: static[k] for k in ("method", "profile", "loads_kg", "mean_error_n", "std_error_n")},
        "seconds": time.perf_counter() - t0})
    summary(f"fig3: {len(episodes)} demonstrations with contact events, static-load figure -> {out}/report.md")
    return 0
