"""``filic demo``: the main job. The whole FILIC pipeline, small and fast, on the simulated AIRBOT Play.

1. static-load check of the sensorless wrench estimator (paper Fig. 4 protocol, fewer poses);
2. a few scripted demonstrations with force-guided corrections, recorded as a LeRobotDataset v3.0;
3. a short ``cpu``-preset training of the ``pos_ef`` policy (estimated wrench fused with vision);
4. a few evaluation trials through the full dual loop (policy 25 Hz -> IK -> impedance 2 kHz -> plant);
then ``report.md`` with the figures and what to run next. No downloads, no GPU; about 10 minutes on a 2-core CPU.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from filic.errors import FilicError
from filic.outputs import prepare_out, summary, write_metrics


def _stage(name: str) -> None:
    print(f"\n== filic demo: {name}", flush=True)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="out/demo")
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--steps", type=int, default=1200, help="training steps of the cpu preset")
    parser.add_argument("--trials", type=int, default=6)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--contact-search-mm", type=float, default=0.0, metavar="MM",
                        help="beyond the paper: run the trials with the contact search of this amplitude (filic "
                             "eval --contact-search-mm; e.g. 1.5); default 0: the policy's targets as they are")
    args = parser.parse_args(argv)
    if args.demos < 3 or args.steps < 1 or args.trials < 1:
        raise FilicError("--demos must be at least 3, --steps and --trials at least 1")
    if args.contact_search_mm:  # a one-line error now, not after the recording and the trainings
        from filic.control.contact_search import ContactSearchConfig

        ContactSearchConfig.from_mm(args.contact_search_mm)
    out = prepare_out(args.out)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}

    _stage("1/4 static-load check of the wrench estimator")
    from filic.estimation.experiments import static_load_main

    t = time.perf_counter()
    static_load_main(["--out", str(out / "static_load"), "--poses", "3", "--samples", "10", "--seed", str(args.seed)])
    timings["static_load_s"] = time.perf_counter() - t
    static = json.loads((out / "static_load" / "metrics.json").read_text())

    _stage(f"2/4 {args.demos} expert demonstrations -> LeRobotDataset v3.0")
    from filic.eval.table2 import ensure_dataset, ensure_eval, ensure_run

    t = time.perf_counter()
    collection = ensure_dataset(out / "dataset", args.demos, args.seed, args.workers, "96x128")
    timings["collect_s"] = time.perf_counter() - t
    from filic.data.view import main as view_main

    view_main([str(out / "dataset"), "--episode", "1", "--out", str(out / "view")])

    _stage(f"3/4 training the pos_ef policy, cpu preset, {args.steps} steps")
    t = time.perf_counter()
    every = str(max(100, args.steps // 3))
    run = ensure_run(out / "dataset", out / "run_pos_ef", "pos_ef", "cpu", args.steps, args.seed,
                     extra=["--val-every", every, "--save-every", every])
    timings["train_s"] = time.perf_counter() - t

    _stage(f"4/4 {args.trials} evaluation trials through the dual loop")
    t = time.perf_counter()
    ev = ensure_eval(out / "run_pos_ef", out / "eval", args.trials, args.workers,
                     contact_search_m=args.contact_search_mm / 1000)
    timings["eval_s"] = time.perf_counter() - t
    seconds = time.perf_counter() - t0
    metrics: dict[str, Any] = {
        "static_load": {k: static[k] for k in ("method", "profile", "loads_kg", "mean_error_n", "std_error_n")},
        "collection": {k: collection.get(k) for k in ("episodes", "expert_success_rate", "corrective_episodes",
                                                      "single_shot_episodes", "seconds", "command_noise_m",
                                                      "friction_compensation", "estimator", "expert_version")},
        "train": {k: run.get(k) for k in ("variant", "preset", "steps", "final_train_loss", "final_val_loss",
                                          "seconds")},
        "eval": {k: ev.get(k) for k in ("success_rate", "ci95", "trials", "successes", "mean_time_s",
                                        "peak_force_n_median", "contact_search_mm")},
        "timings_s": timings,
        "seconds": seconds,
    }
    write_metrics(out, metrics)
    _report(out, metrics)
    lo, hi = ev["ci95"]
    summary(f"demo: done in {seconds / 60:.1f} min; {ev['successes']}/{ev['trials']} insertions "
            f"(95% CI {100 * lo:.0f}-{100 * hi:.0f}%) after {args.steps} training steps -> {out}/report.md\n"
            f"next: filic experiment table2 --out out/table2   (the paper's ablation, 1-2 h on a 2-core CPU)")
    return 0


def _search_words(ev: dict[str, Any]) -> str:
    """The evaluation's contact search (``--contact-search-mm``), where there was one."""
    mm = float(ev.get("contact_search_mm") or 0.0)
    return f", with the contact search ({mm:g} mm spiral while pressed and stuck, beyond the paper)" if mm else ""


def _report(out: Path, m: dict[str, Any]) -> None:
    from filic.eval.table2 import recording_words

    s, c, tr, ev = m["static_load"], m["collection"], m["train"], m["eval"]
    lines = [
        "# FILIC demo", "",
        f"The whole pipeline on the simulated AIRBOT Play in {m['seconds'] / 60:.1f} minutes.", "",
        "## 1. Sensorless wrench estimator, static load (paper Fig. 4)", "",
        f"Method `{s['method']}`, plant profile `{s['profile']}` (friction, torque-constant and mass errors, noise).",
        "", "| load (kg) | mean error (N) | std (N) |", "|---|---|---|",
        *[f"| {a:g} | {b:+.3f} | {e:.3f} |" for a, b, e in zip(s["loads_kg"], s["mean_error_n"], s["std_error_n"])],
        "", "![static load](static_load/static_load.png)", "",
        "## 2. Demonstrations", "",
        f"{c['episodes']} episodes ({recording_words(c)}), {c['seconds']:.0f} s. Dataset: `dataset/` "
        "(LeRobotDataset v3.0; `filic dataset check dataset`).", "",
        "![episode 1](view/episode_1.png)", "",
        "## 3. Policy training (`pos_ef`, cpu preset)", "",
        f"{tr['steps']} steps, final train loss {tr['final_train_loss']:.4f}, validation loss "
        f"{tr['final_val_loss']:.4f}, {tr['seconds'] / 60:.1f} min.", "", "![loss](run_pos_ef/loss.png)", "",
        "## 4. Evaluation through the dual loop", "",
        f"{ev['successes']}/{ev['trials']} successful insertions ({100 * ev['success_rate']:.0f}%, 95% Wilson CI "
        f"{100 * ev['ci95'][0]:.0f}-{100 * ev['ci95'][1]:.0f}%){_search_words(ev)}. A short training on few "
        "demonstrations: the number says the pipeline works end to end, not how good the method is.", "",
        "## What to run next", "",
        "- `filic experiment table2 --out out/table2`: the paper's Table II ablation (150 demos, 3 variants, "
        "50 trials each).",
        "- `filic experiment table2 --out out/table2_payload --protocol payload`: the same with a tool payload the "
        "digital twin does not know and the estimator's load tare (beyond the paper), where this repository measured "
        "the paper's ordering, pos_ef > pos_jt > pos (README, Table II).",
        "- `filic estimator static-load --out out/static` and `filic estimator dynamic --out out/dynamic`: the "
        "estimator against plant truth.",
        "- `filic bench estimator|control|policy --out out/bench`: speed figures.",
        "- `filic view out/demo/dataset --episode 0 --out out/view`: force traces, frames, and a rerun `.rrd`.", ""]
    (out / "report.md").write_text("\n".join(lines))
