"""A trained policy through the hardware path on the simulated arm, against ``filic eval`` on the same episodes; and
the inner loop's timing beside a ``paper``-size policy on this CPU.

    python scripts/hardware_run_check.py RUN --out OUT [--episodes 10] [--eval EVAL_DIR] [--no-paper]

For each episode ``i`` (seed ``100000 + i``, the seeds of ``filic eval``'s trials) it runs ``filic hardware run --sim
--checkpoint RUN --seed S`` in a process of its own: the plant behind MIT motors on a virtual CAN bus, the inner loop
in its own thread on the wall clock, the policy at 25 Hz in the main thread. With ``--eval`` (a ``filic eval`` OUT of
the same checkpoint, e.g. a table2 OUT's ``eval/pos_ef``) each episode's outcome is set beside the trial of the same
seed there (in process, on the sim clock). Then, unless ``--no-paper``, an untrained ``paper`` preset policy (98 M
parameters, 240x320, a forward pass every tick) runs for 4 s with each CPU backend: far slower than 25 Hz here, it
shows whether the host ticks go on while it thinks. Prints a markdown report (also ``OUT/report.md``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

EVAL_SEED = 100_000


def _run(argv: list[str]) -> dict[str, Any]:
    out = Path(argv[argv.index("--out") + 1])
    done = subprocess.run([sys.executable, "-m", "filic", "hardware", "run", *argv], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"hardware run failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    return json.loads((out / "metrics.json").read_text())


def _untrained_paper(path: Path) -> Path:
    """An untrained ``paper`` pos_ef policy whose targets stay at the task's start pose (timing only)."""
    import torch

    import filic.policy.checkpoint as ckpt
    from filic.policy.configuration_filic import make_config
    from filic.policy.modeling_filic import FilicModel
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

    if not (path / "checkpoints").exists():
        torch.manual_seed(0)
        model = FilicModel(make_config("paper", "pos_ef"))
        stats = {"mean": list(PegInHoleConfig().start_tcp_m), "std": [0.001] * 3}
        model.state_norm.set_stats(stats, 1e-3)
        model.action_norm.set_stats(stats, 1e-3)
        assert model.cue_norm is not None
        model.cue_norm.set_stats({"mean": [0.0] * 6, "std": [1.0] * 6}, 1e-2)
        ckpt.save_checkpoint(path, 0, model, None, {"seed": 0, "untrained": True})
    return path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", help="a trained run folder (or checkpoint)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--eval", default=None, help="a filic eval OUT of the same checkpoint, to compare with")
    parser.add_argument("--no-paper", action="store_true", help="skip the paper-preset timing runs")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    trials = {}
    if args.eval is not None:
        trials = {t["seed"]: t for t in json.loads((Path(args.eval) / "metrics.json").read_text())["per_trial"]}
    lines = [f"# `filic hardware run --sim` with `{args.run}`", "",
             "| seed | inserted (CAN path, wall clock) | time (s) | `filic eval` (sim clock) | time (s) | late ticks "
             "| tick work p95 (ms) | policy tick max (ms) | host period error p99 / max (ms) | lost replies |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    runs = []
    for i in range(args.episodes):
        seed = EVAL_SEED + i
        m = _run(["--sim", "--checkpoint", args.run, "--seed", str(seed), "--out", str(out / f"episode_{seed}")])
        runs.append(m)
        t = trials.get(seed)
        lines.append(f"| {seed} | {m['success']} | {m['time_s'] or '-'} | {t['success'] if t else '-'} | "
                     f"{(t['time_s'] or '-') if t else '-'} | {m['late_policy_ticks']} of {m['policy_ticks']} | "
                     f"{m['tick_work_ms_p95']:.1f} | {m['policy_tick_ms_max']:.1f} | "
                     f"{m['period_error_us_p99'] / 1e3:.2f} / {m['period_error_us_max'] / 1e3:.2f} | "
                     f"{sum(m['lost_replies'])} |")
    inserted = [m for m in runs if m["success"]]
    lines += ["", f"Inserted: {len(inserted)} of {len(runs)}"
              + (f" (`filic eval`: {sum(trials[EVAL_SEED + i]['success'] for i in range(len(runs)))})" if trials
                 else "")
              + (f"; median time {np.median([m['time_s'] for m in inserted]):.2f} s" if inserted else "") + "."]
    for key in ("period_error_us_median", "period_error_us_p99", "period_error_us_max"):
        lines.append(f"- host {key.removeprefix('period_error_us_')} period error, median over the episodes: "
                     f"{np.median([m[key] for m in runs]) / 1e3:.3f} ms")
    for key in ("tick_work_ms_median", "tick_work_ms_p95", "policy_tick_ms_max"):
        lines.append(f"- {key}, median over the episodes: {np.median([m[key] for m in runs]):.1f}")
    if not args.no_paper:
        paper = _untrained_paper(out / "paper_untrained")
        lines += ["", "| `paper` preset, untrained, 4 s | policy tick median (ms) | host period error p99 / max (ms) "
                  "| overruns | lost replies | holds |", "|---|---|---|---|---|---|"]
        for backend in ("torch", "onnx"):
            m = _run(["--sim", "--checkpoint", str(paper), "--seconds", "4", "--execution", "ensemble", "--backend",
                      backend, "--out", str(out / f"paper_{backend}")])
            holds = ", ".join(f"{h['reason']} at {h['t_s']:.2f} s" for h in m["holds"]) or "none"
            lines.append(f"| {backend} | {m['policy_tick_ms_median']:.0f} | {m['period_error_us_p99'] / 1e3:.2f} / "
                         f"{m['period_error_us_max'] / 1e3:.2f} | {m['overruns']} of {m['host_ticks']} | "
                         f"{sum(m['lost_replies'])} | {holds} |")
    report = "\n".join(lines) + "\n"
    (out / "report.md").write_text(report)
    print(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
