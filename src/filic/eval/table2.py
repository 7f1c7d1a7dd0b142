"""``filic experiment table2``: the paper's Table II ablation in simulation.

150 demonstrations (the paper's mix), the three proprioceptive variants (``pos``, ``pos_jt``, ``pos_ef``) trained
with identical seeds and hyperparameters, 50 seeded trials each through the full dual loop. Writes
``report.md`` (our table beside the paper's 68.0 / 80.0 / 90.0 %, Wilson intervals, Fisher's exact test and a
Newcombe interval for every pair; the same for the successes no later than the slowest demonstration's,
``filic.eval.demo_time``), ``table2.png`` and ``metrics.json``. Every stage is resumable: a dataset,
a finished run or a finished evaluation in OUT is reused, so an interrupted experiment continues. ``--record-only``
records (or finishes) the demonstrations and stops, so that further training seeds share one recording
(``--dataset D --seed K``).

Policies that read the episode clock (``--set episode_time=true``) are evaluated a second time on the same trials
with the clock they read held at the longest demonstration's time (``filic eval --clock-limit-s``; OUT/eval_clock_held,
``--no-clock-held-eval`` skips it): past every demonstration a running clock's short periods come round, and a
success there may be the clock's; held, it can only be the observation's. The report gives both tables and how many
trials end the same.

``--dagger-episodes N`` adds one DAgger round per training, the same for every variant (beyond the paper): the
expert relabels N rollouts of the trained policy (``filic dagger``), a new policy is trained on the
demonstrations plus those rollouts with the same seed and hyperparameters, and evaluated on the same trials.
The report gives both tables, and the gain of the round with its interval.

The demonstrations are recorded with DART noise on the executed command (1.5 mm) and the inner loop's Coulomb
friction feed-forward by default, both beyond the paper; ``--command-noise-mm 0 --friction-compensation 0`` is
the paper's plain protocol, on which the open-loop execution (``--action-steps``) scored far lower here.
``--block-height-mm MM`` (beyond the paper) raises or lowers the block within +-MM per episode, in the
demonstrations and the trials, so that the height where the peg meets the face is not known in advance.
``--protocol NAME`` names the flags of a protocol the README's Table II measured (``PROTOCOLS``), e.g. ``payload``.

Without CUDA the trainings run side by side, ``DEFAULT_CPU_TRAIN_JOBS`` processes with the cores shared out
(``--train-jobs``, ``--train-threads``; ``filic.policy.side_by_side``); with CUDA one after another.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from filic.data.collection import (
    ExpertProtocol,
    check_protocol,
    check_protocol_flags,
    collection_path,
    load_collection,
    recording_protocol,
)
from filic.data.protocol import LoopProtocol, add_loop_flags, loop_flags
from filic.errors import FilicError
from filic.eval.demo_time import demonstration_end_times, split_successes
from filic.eval.landing import demonstration_landings
from filic.eval.rollout import DEFAULT_ACTION_STEPS
from filic.eval.stats import between_seeds_interval, compare_rates, stratified_comparison
from filic.outputs import prepare_out, summary, write_json, write_metrics
from filic.policy.configuration_filic import LATENT_MODES, make_config
from filic.teleop.expert import EXPERT_SEARCHES

VARIANTS = ("pos", "pos_jt", "pos_ef")
PAPER = {"pos": 68.0, "pos_jt": 80.0, "pos_ef": 90.0}
LABELS = {"pos": "EE position", "pos_jt": "EE position + joint torque", "pos_ef": "EE position + EE force"}
LEAKAGE_LABELS = {**LABELS, "pos_ef_force": "EE position + EE force alone (no moments)"}  # cue_leakage's rows
# The recording protocol of a new table2 / demo recording (``filic collect --command-noise-mm``,
# ``--friction-compensation``): DART noise and the inner loop's friction feed-forward, both beyond the paper.
# With 5 action steps, pos_ef scored 50/50 (seed 1) and 46/50 (seed 0) with them, 10/50 (seed 0) without
# (docs/experiments.md, the fourteenth and fifteenth sessions, the version-1 expert); with the version-2 expert
# 44/50 and 41/50 (seventeenth session); 0 and 0 give the paper's plain protocol.
DEFAULT_COMMAND_NOISE_MM = 1.5
DEFAULT_FRICTION_COMPENSATION = 1.0
# The paper's eq. 6. The momentum observer reads far less force in free air under DART (filic experiment
# estimators), yet its recording trained weaker policies: pos_ef 32/50 and 48/50 against 46/50 and 50/50,
# pos_jt 21/50 against 49/50 (docs/experiments.md, sixteenth session; the version-1 expert's touch cue changed
# with it); with the version-2 expert, whose touch timing is the same on both, pos_ef 27/50 against 44/50.
DEFAULT_ESTIMATOR = "inverse_dynamics"
# Trainings at once on a machine without CUDA (``--train-jobs``): the three variants side by side, the cores shared
# out (filic.policy.side_by_side). With CUDA one at a time, each with the whole device.
DEFAULT_CPU_TRAIN_JOBS = 3
PAYLOAD_BINS = 3  # the report's payload ranges (--payload-g): equal thirds of 0..the recording's payload
# Named protocols (``--protocol NAME``): the flags of the protocols the README's Table II rows measured, so that one
# is a word instead of a line. Flags given after --protocol add to them or override them.
PROTOCOLS: dict[str, tuple[str, tuple[str, ...]]] = {
    "spiral-clock": ("the blind spiral expert, the decoupled stiffness, the motion input and the episode clock "
                     "(100 / 98 / 98 %, two seeds)",
                     ("--expert-search", "spiral", "--decouple-compliance", "--set", "motion_ticks=5", "--set",
                      "episode_time=true")),
    "block-clock": ("the spiral expert, the decoupled stiffness and the clock on a block raised or lowered within "
                    "+-5 mm (88.0 / 94.8 / 94.8 %, five seeds)",
                    ("--expert-search", "spiral", "--decouple-compliance", "--block-height-mm", "5", "--set",
                     "episode_time=true")),
    "payload": ("block-clock with a 0-1000 g tool payload the twin does not know, the load tare, the load fed "
                "forward and DART as a 0.5 s first-order process (88.5 / 93.8 / 97.3 %, eleven trainings on four "
                "recordings)",
                ("--expert-search", "spiral", "--decouple-compliance", "--block-height-mm", "5", "--payload-g", "1000",
                 "--tare-load", "--load-feedforward", "--command-noise-tau-s", "0.5", "--set", "episode_time=true")),
}


def expand_protocol(argv: list[str]) -> list[str]:
    """``argv`` with ``--protocol NAME`` (or ``--protocol=NAME``) replaced by the named protocol's flags, put first so
    that the other flags given add to them or override them; FilicError on an unknown name."""
    out: list[str] = []
    named: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--protocol" or arg.startswith("--protocol="):
            name = arg.partition("=")[2] if "=" in arg else (argv[i + 1] if i + 1 < len(argv) else "")
            i += 1 if "=" in arg else 2
            if name not in PROTOCOLS:
                raise FilicError(f"unknown --protocol {name!r}; named protocols: {', '.join(PROTOCOLS)}")
            named.append(name)
            continue
        out.append(arg)
        i += 1
    if len(named) > 1:
        raise FilicError(f"give one --protocol, not {len(named)} ({', '.join(named)})")
    return [*PROTOCOLS[named[0]][1], *out] if named else out


def default_train_jobs(trainings: int) -> int:
    """How many of ``trainings`` run side by side when ``--train-jobs`` is not given."""
    import torch

    return 1 if torch.cuda.is_available() else max(1, min(trainings, DEFAULT_CPU_TRAIN_JOBS))


def ensure_dataset(root: Path, episodes: int, seed: int, workers: int, image_size: str,
                   command_noise_mm: float | None = None, expert_search: str | None = None,
                   loop: Mapping[str, Any] | None = None,
                   command_noise_tau_s: float | None = None) -> dict[str, Any]:
    """Collect (or resume collecting) ``episodes`` expert demonstrations into ``root``.

    ``command_noise_mm`` (DART) and ``command_noise_tau_s`` (its time constant), ``expert_search`` and ``loop``
    (``filic.data.protocol.LoopProtocol`` field: value, the inner loop, estimator and task draws) are ``filic
    collect``'s recording protocol; None (or a field not in ``loop``, or None there) takes a recording as it was made
    and records a new one with ``DEFAULT_COMMAND_NOISE_MM`` drawn anew each tick, the direct search and
    ``LoopProtocol``'s defaults but ``DEFAULT_ESTIMATOR`` and ``DEFAULT_FRICTION_COMPENSATION``. A recording made
    with other settings than those given is a FilicError, never silently reused or extended. A dataset FILIC did not
    record (episodes, no FILIC record) is used as it is: never appended to."""
    from filic.teleop.collect import main as collect_main

    if not collection_path(root).exists() and (root / "meta" / "info.json").exists():
        from filic.data.lerobot import LeRobotDataset

        found = LeRobotDataset.open(root).num_episodes
        if found > 0:
            return {"episodes": found, "recorded_elsewhere": True}
    record = load_collection(root)
    given = dict(loop or {})
    check_protocol(root, record, given, None if command_noise_mm is None else command_noise_mm / 1000,
                   expert_search=expert_search, command_noise_tau_s=command_noise_tau_s)
    expert_set: list[str] = []
    if record.get("attempts"):  # a resumed recording goes on as it was made
        expert = ExpertProtocol.of(record)
        expert_set = [f"--expert-set={k}={json.dumps(v)}" for k, v in expert.overrides.items()]
        command_noise_mm, command_noise_tau_s = 1000 * expert.command_noise_m, expert.command_noise_tau_s
        protocol = LoopProtocol.of(record)
        expert_search = expert.search
    else:
        protocol = LoopProtocol(estimator=DEFAULT_ESTIMATOR,
                                friction_compensation=DEFAULT_FRICTION_COMPENSATION).replace(**given)
    noise = DEFAULT_COMMAND_NOISE_MM if command_noise_mm is None else command_noise_mm
    if record.get("episodes", 0) >= episodes:
        return record
    collect_main(["--episodes", str(episodes), "--out", str(root), "--seed", str(seed), "--workers", str(workers),
                  "--image-size", image_size, "--command-noise-mm", f"{noise:g}",
                  "--command-noise-tau-s", f"{command_noise_tau_s or 0.0:g}",
                  "--expert-search", expert_search or "direct", *protocol.collect_args(), *expert_set])
    return load_collection(root)


def ensure_run(dataset: Path, run: Path, variant: str, preset: str, steps: int | None, seed: int,
               extra: list[str] | None = None, policy_set: tuple[str, ...] = ()) -> dict[str, Any]:
    """Train one variant (or resume / reuse a finished run; ``policy_set``: ``--set`` items it must have)."""
    from filic.policy.train import main as train_main

    _check_trained_with(run, policy_set)
    if _finished(run, steps):
        return _with_ema(run, json.loads((run / "metrics.json").read_text()))
    train_main(_train_args(dataset, run, variant, preset, steps, seed, policy_set) + (extra or []))
    return _with_ema(run, json.loads((run / "metrics.json").read_text()))


def ensure_runs(dataset: Path, runs: Path, specs: list[tuple[str, str, int]], preset: str, steps: int | None,
                jobs: int, threads: int | None, policy_set: tuple[str, ...] = ()) -> dict[str, dict[str, Any]]:
    """Train (or resume / reuse) every (name, variant, seed) of ``specs`` into ``runs / name``.

    ``jobs`` > 1: the unfinished ones side by side, ``jobs`` processes of ``threads`` torch threads each
    (``filic.policy.side_by_side``); 1: one after another in this process (``threads``: None keeps torch's)."""
    if jobs <= 1:
        extra = [] if threads is None else ["--threads", str(threads)]
        return {name: ensure_run(dataset, runs / name, v, preset, steps, seed, extra, policy_set)
                for name, v, seed in specs}
    from filic.policy.side_by_side import TrainJob, threads_per_job, train_side_by_side

    for name, _, _ in specs:
        _check_trained_with(runs / name, policy_set)
    total = steps if steps is not None else make_config(preset).steps
    todo = [TrainJob(name, runs / name, tuple(_train_args(dataset, runs / name, v, preset, steps, seed, policy_set)),
                     total)
            for name, v, seed in specs if not _finished(runs / name, steps)]
    if todo:
        train_side_by_side(todo, jobs, threads or threads_per_job(jobs))
    return {name: _with_ema(runs / name, json.loads((runs / name / "metrics.json").read_text()))
            for name, _, _ in specs}


def _check_trained_with(run: Path, policy_set: tuple[str, ...]) -> None:
    """FilicError when ``run`` has checkpoints whose config differs from a ``--set`` item (a finished run would
    otherwise be reused as it is)."""
    if not (run / "checkpoints").exists():
        return
    from filic.policy import checkpoint as ckpt
    from filic.settings import parse_set

    cfg = ckpt.load_config(ckpt.resolve(run))
    for name, value in parse_set(list(policy_set)).items():
        stored = getattr(cfg, name, None)
        if stored != value:
            raise FilicError(f"{run} was trained with {name}={stored!r}, not {value!r}: use another --out")


def _finished(run: Path, steps: int | None) -> bool:
    """A run whose metrics.json says it finished (``steps`` of them, unless None)."""
    path = run / "metrics.json"
    return path.exists() and (steps is None or json.loads(path.read_text()).get("steps") == steps)


def _train_args(dataset: Path, run: Path, variant: str, preset: str, steps: int | None, seed: int,
                policy_set: tuple[str, ...] = ()) -> list[str]:
    """``filic train`` arguments of one table2 training (``--resume`` where it has checkpoints; ``policy_set``:
    its ``--set FIELD=JSON`` items)."""
    args = ["--dataset", str(dataset), "--variant", variant, "--preset", preset, "--out", str(run), "--seed", str(seed)]
    if steps is not None:
        args += ["--steps", str(steps)]
    for item in policy_set:
        args += ["--set", item]
    if (run / "checkpoints").exists():
        args.append("--resume")
    return args


def _with_ema(run: Path, metrics: dict[str, Any]) -> dict[str, Any]:
    """The run's metrics with ``ema_decay`` (runs trained before it was logged: from the checkpoint config)."""
    if "ema_decay" not in metrics:
        from filic.policy import checkpoint as ckpt

        metrics = {**metrics, "ema_decay": ckpt.load_config(ckpt.resolve(run)).ema_decay}
    return metrics


def ensure_eval(run: Path, out: Path, trials: int, workers: int, execution: str = "chunk",
                action_steps: int = DEFAULT_ACTION_STEPS, contact_search_m: float = 0.0,
                latent: str = "zero", device: str = "cpu", clock_limit_s: float | None = None) -> dict[str, Any]:
    """Evaluate one run on the shared seeded trials (or reuse a finished evaluation of the same execution,
    contact search, latent, device and clock limit)."""
    from filic.eval.rollout import evaluate

    metrics_path = out / "metrics.json"
    if metrics_path.exists():
        done = json.loads(metrics_path.read_text())
        if (done.get("trials") == trials and done.get("execution", "chunk") == execution
                and done.get("action_steps", 1) == action_steps
                and done.get("contact_search_mm", 0.0) == 1000 * contact_search_m
                and done.get("latent", "zero") == latent and done.get("device", "cpu") == device
                and done.get("clock_limit_s") == clock_limit_s):
            return done
    prepare_out(out)
    metrics = evaluate(run, trials, out, workers=workers, execution=execution, action_steps=action_steps,
                       contact_search_m=contact_search_m, latent=latent, device=device, clock_limit_s=clock_limit_s)
    write_metrics(out, metrics)
    return metrics


def ensure_dagger(run: Path, demos: Path, root: Path, episodes: int, seed: int, workers: int,
                  action_steps: int = DEFAULT_ACTION_STEPS) -> dict[str, Any]:
    """One DAgger round's dataset: ``demos`` plus ``episodes`` relabelled rollouts of ``run`` (resumable)."""
    from filic.teleop.dagger import collect_dagger

    return collect_dagger(root, demos, run, episodes, seed, workers, action_steps=action_steps)


def seed_suffix(k: int) -> str:
    """Folder suffix of the k-th training seed (the first keeps the plain names, as before seeds existed)."""
    return "" if k == 0 else f"_seed{k}"


def pool_evaluations(evals: list[dict[str, Any]]) -> dict[str, Any]:
    """Pool the trials of several trainings of one variant (each an ``evaluate`` result with ``per_trial``).

    The Wilson interval of the pooled rate treats every trial as independent: it ignores the variance between
    trainings, which ``per_seed`` shows."""
    from filic.eval.rollout import summarize_trials

    trials = [t for e in evals for t in e["per_trial"]]
    return {
        **summarize_trials(trials),
        "per_seed": [{"successes": e["successes"], "trials": e["trials"]} for e in evals],
        "success_times_s": [t["time_s"] for t in trials if t["success"]],
    }


def payload_ranges(loads_kg: Any, top_kg: float, bins: int = PAYLOAD_BINS) -> tuple[Any, Any]:
    """``bins`` equal ranges of the tool's payload 0..``top_kg`` (kg): their edges (bins + 1,) and each load's range
    index, [a, b) and the last closed, so that a load on an edge counts once and ``top_kg`` itself in the last."""
    import numpy as np

    edges = np.linspace(0.0, top_kg, bins + 1)
    return edges, np.minimum(np.searchsorted(edges, np.asarray(loads_kg, dtype=float), side="right") - 1, bins - 1)


def successes_by_payload(evals: dict[str, list[dict[str, Any]]], top_kg: float,
                         bins: int = PAYLOAD_BINS) -> dict[str, Any] | None:
    """Per variant, its successes and trials (pooled over the seeds) in ``bins`` equal ranges of the tool's payload
    0..``top_kg`` (kg; each trial in one range, [a, b), the last closed); None without a payload, or where a trial did
    not record its own (``scripts/success_by_payload.py`` draws those again)."""
    if top_kg <= 0:
        return None
    import numpy as np

    edges, _ = payload_ranges([], top_kg, bins)
    results: dict[str, list[dict[str, int]]] = {}
    for v, ev in evals.items():
        trials = [t for e in ev for t in e["per_trial"]]
        if any("payload_kg" not in t for t in trials):
            return None
        ok = np.array([bool(t["success"]) for t in trials])
        _, which = payload_ranges([t["payload_kg"] for t in trials], top_kg, bins)
        results[v] = [{"successes": int(ok[which == k].sum()), "trials": int((which == k).sum())}
                      for k in range(bins)]
    return {"edges_kg": edges.tolist(), "results": results}


def table2_dataset(out: Path, fallback: Path | None = None) -> Path:
    """The recording a table2 OUT trained on: ``OUT/dataset``, else the ``--dataset`` its ``metrics.json`` names (a
    relative name: relative to the OUT where it exists there, as ``scripts/archive_outs.py`` writes it, else to the
    working directory, as ``--dataset`` was given), else ``fallback`` (for OUTs of ``table2 --dataset D`` from before
    that was kept), else ``OUT/dataset``."""
    if (out / "dataset").exists():
        return out / "dataset"
    try:
        named = json.loads((out / "metrics.json").read_text()).get("dataset")
    except (OSError, json.JSONDecodeError, AttributeError):
        named = None
    if named is None:
        return fallback if fallback is not None else out / "dataset"
    return out / named if not Path(named).is_absolute() and (out / named).exists() else Path(named)


def evaluated_trials(out: Path, folder: str = "eval",
                     dataset: Path | None = None) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    """A table2 OUT's recording record (``table2_dataset(out, dataset)``) and, per policy evaluated in
    ``OUT/<folder>`` (its sub-folder's name), the ``per_trial`` list of its ``metrics.json``. FilicError where there
    is no FILIC recording or no evaluation."""
    root = table2_dataset(out, dataset)
    if not collection_path(root).exists():
        raise FilicError(f"{root} holds no FILIC recording (is {out} a table2 OUT? one trained on --dataset D: "
                         "give --dataset D)")
    found = sorted((out / folder).glob("*/metrics.json"))
    if not found:
        raise FilicError(f"no evaluations in {out / folder}")
    trials: dict[str, list[dict[str, Any]]] = {}
    for path in found:
        try:
            trials[path.parent.name] = json.loads(path.read_text())["per_trial"]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise FilicError(f"{path} is not an evaluation's metrics (no per_trial list): {e}") from None
    return load_collection(root), trials


def pooled_outs_report(outs: list[Path], folder: str = "eval", dataset: Path | None = None,
                       across_recordings: bool = False, figure: Path | None = None) -> str:
    """Markdown: several table2 OUTs of one recording (``table2 --dataset D --seed K`` each) pooled as ``--seeds N``
    pools its trainings: each OUT's successes, the pooled rates (Wilson), every comparison over the pooled trials
    and stratified by OUT (one training seed each), and the successes by payload where the recording has one.
    ``dataset``: the recording, for OUTs that neither hold nor name it (``evaluated_trials``).
    ``across_recordings``: the OUTs may have trained on different recordings of one protocol (records equal but for
    their seeds and outcomes, ``recording_protocol``); the trials are the same seeded episodes whatever the
    recording, and the report adds each recording's pooled successes. ``figure``: also draw each training's rates
    and the pooled ones there (PNG, ``pooled_outs_figure``). FilicError where an OUT lacks a variant's evaluation or
    the OUTs trained on different recordings (with ``across_recordings``: of different protocols)."""
    if len(outs) < 2:
        raise FilicError("give at least two table2 OUTs to pool")
    if len({out.resolve() for out in outs}) < len(outs):
        raise FilicError("an OUT is given twice: its trials would count twice")
    records = [evaluated_trials(out, folder, dataset) for out in outs]
    if across_recordings:
        if any(recording_protocol(r) != recording_protocol(records[0][0]) for r, _ in records[1:]):
            raise FilicError(f"{', '.join(map(str, outs))} were not all recorded with one protocol: pooling them "
                             "would mix protocols")
    elif any(record != records[0][0] for record, _ in records[1:]):
        raise FilicError(f"{', '.join(map(str, outs))} were not all trained on one recording: pooling them would "
                         "mix protocols (recordings of one protocol: --across-recordings)")
    evals: dict[str, list[dict[str, Any]]] = {}
    for v in VARIANTS:
        missing = [str(out) for out, (_, trials) in zip(outs, records, strict=True) if v not in trials]
        if missing:
            raise FilicError(f"no {v} evaluation in {folder} of {', '.join(missing)}")
        evals[v] = [{"per_trial": trials[v], "successes": sum(bool(t["success"]) for t in trials[v]),
                     "trials": len(trials[v])} for _, trials in records]
    results = {v: pool_evaluations(evals[v]) for v in VARIANTS}
    recordings = [table2_dataset(out, dataset).resolve() for out in outs]
    kinds = sorted(set(recordings), key=recordings.index)
    lines = [f"{len(outs)} table2 OUTs of {_recordings_words(len(kinds))}, pooled ({folder}): "
             f"{', '.join(map(str, outs))}", "",
             "| proprioceptive input | " + " | ".join(f"`{out.name}`" for out in outs) + " | pooled (95% Wilson CI) "
             "| paper |", "|---|" + "---|" * len(outs) + "---|---|"]
    for v in VARIANTS:
        cells = " | ".join(f"{e['successes']}/{e['trials']}" for e in evals[v])
        lines.append(f"| {LABELS[v]} | {cells} | {_rate_cell(results[v])} | {PAPER[v]:.1f}% |")
    if len(kinds) > 1:
        lines += ["", "Pooled by recording (its seed; the trainings on it):", "",
                  "| recording | trainings | " + " | ".join(LABELS[v] for v in VARIANTS) + " |",
                  "|---|---|" + "---|" * len(VARIANTS)]
        for root in kinds:
            mine = [i for i, r in enumerate(recordings) if r == root]
            seed = records[mine[0]][0].get("seed")
            pooled = []
            for v in VARIANTS:
                ok, n = sum(evals[v][i]["successes"] for i in mine), sum(evals[v][i]["trials"] for i in mine)
                pooled.append(f"{ok}/{n} ({100 * ok / n:.1f}%)" if n else "0/0")
            lines.append(f"| `{_shown(root)}` (seed {seed}) | {len(mine)} | " + " | ".join(pooled) + " |")
    lines += ["", *_comparison_table("comparison, pooled", _comparisons(results))]
    by_payload = successes_by_payload(evals, LoopProtocol.of(records[0][0]).payload_kg)
    if figure is not None:
        pooled_outs_figure(figure, [out.name for out in outs], [kinds.index(r) for r in recordings], evals, results)
        lines += ["", f"![each training and the pooled rates]({figure.name})"]
    return "\n".join([*lines, *_payload_lines(by_payload)]) + "\n"


def pooled_outs_figure(path: Path, names: list[str], recording_of: list[int], evals: dict[str, list[dict[str, Any]]],
                       results: dict[str, dict[str, Any]]) -> None:
    """PNG: each training's success rate per variant (a marker per training, its colour its recording's, its shape
    its place among that recording's trainings), the pooled rates with their Wilson 95 % intervals, and the paper's
    Table II, so that the swings between trainings show beside the pooled figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.arange(len(VARIANTS))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    colours = plt.get_cmap("tab10")
    shapes = "o^vDPX*<>h"
    spread = np.linspace(-0.3, 0.05, len(names)) if len(names) > 1 else np.full(1, -0.12)
    for i, name in enumerate(names):
        rates = [100 * evals[v][i]["successes"] / max(1, evals[v][i]["trials"]) for v in VARIANTS]
        place = recording_of[:i].count(recording_of[i])
        ax.plot(x + spread[i], rates, linestyle="none", marker=shapes[place % len(shapes)], ms=5, alpha=0.8,
                color=colours(recording_of[i] % 10), label=name if len(names) <= 12 else None)
    pooled = np.array([100 * results[v]["success_rate"] for v in VARIANTS])
    low = [max(0.0, p - 100 * results[v]["ci95"][0]) for p, v in zip(pooled, VARIANTS, strict=True)]
    high = [max(0.0, 100 * results[v]["ci95"][1] - p) for p, v in zip(pooled, VARIANTS, strict=True)]
    ax.errorbar(x + 0.2, pooled, yerr=[low, high], fmt="s", color="black", capsize=5, ms=7,
                label="pooled (Wilson 95 %)")
    ax.plot(x + 0.32, [PAPER[v] for v in VARIANTS], "_", color="grey", ms=14, mew=3, label="paper, Table II")
    ax.set_xticks(x, [LABELS[v] for v in VARIANTS], fontsize=8)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    recordings = len(set(recording_of))
    ax.set_title(f"{len(names)} trainings on {recordings} recording{'s' * (recordings > 1)}: each training and "
                 "pooled", fontsize=9)
    ax.legend(fontsize=7, loc="lower right", ncol=2)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _recordings_words(n: int) -> str:
    return "one recording" if n == 1 else f"{n} recordings of one protocol"


def _payload_lines(by_payload: dict[str, Any] | None) -> list[str]:
    """The report's successes per payload range (``successes_by_payload``; nothing without a payload)."""
    if not by_payload:
        return []
    edges = by_payload["edges_kg"]
    ranges = [f"{1000 * a:.0f}-{1000 * b:.0f} g" for a, b in itertools.pairwise(edges)]
    lines = ["", "## By the tool's payload", "",
             "Successes per range of the trial's payload (the extra tool mass the twin does not know, `--payload-g`), "
             "pooled over the training seeds:", "",
             "| proprioceptive input | " + " | ".join(ranges) + " |", "|---|" + "---|" * len(ranges)]
    for v, cells in by_payload["results"].items():
        words = [f"{c['successes']}/{c['trials']}" + (f" ({100 * c['successes'] / c['trials']:.0f}%)" if c["trials"]
                                                        else "") for c in cells]
        lines.append(f"| {LABELS[v]} | " + " | ".join(words) + " |")
    return lines


def _reads_episode_clock(run: Path) -> bool:
    """Whether the policy trained in ``run`` reads the episode clock (``episode_time``)."""
    from filic.policy import checkpoint as ckpt

    return bool(ckpt.load_config(ckpt.resolve(run)).episode_time)


def same_outcomes(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> int:
    """How many trials end the same (success or failure) in two lists of evaluations (``evaluate`` results with
    ``per_trial``) of the same trainings on the same trials."""
    pairs = zip([t for e in a for t in e["per_trial"]], [t for e in b for t in e["per_trial"]], strict=True)
    return sum(bool(x["success"]) == bool(y["success"]) for x, y in pairs)


def _bar_chart(path: Path, results: dict[str, dict[str, Any]], title: str,
               more: tuple[tuple[str, dict[str, dict[str, Any]] | None], ...] = ()) -> None:
    """Our rates (Wilson 95 % bars) beside the paper's; ``more``: further (label, results) groups, None skipped.
    Pooled rates of several trainings (``per_seed``) also show each training's rate as a dot on their bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    x = np.arange(len(results))
    groups = [("FILIC (this repo, simulation)", results), *((k, r) for k, r in more if r)]
    width = 0.8 / (len(groups) + 1)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    for g, (label, rates) in enumerate(groups):
        ours = [100 * rates[v]["success_rate"] for v in results]
        # clipped at 0: at 0 or N successes Wilson's bound equals the rate only up to rounding (1e-17)
        low = [max(0.0, 100 * (rates[v]["success_rate"] - rates[v]["ci95"][0])) for v in results]
        high = [max(0.0, 100 * (rates[v]["ci95"][1] - rates[v]["success_rate"])) for v in results]
        at = x + (g - len(groups) / 2) * width
        ax.bar(at, ours, width, yerr=[low, high], capsize=4, label=label)
        for i, v in enumerate(results):
            seeds = rates[v].get("per_seed") or []
            if len(seeds) > 1:
                dots = [100 * s["successes"] / max(1, s["trials"]) for s in seeds]
                ax.plot(at[i] + np.linspace(-0.3, 0.3, len(dots)) * width, dots, ".", color="black", ms=4,
                        label="each training" if g == 0 and i == 0 else None)
    ax.bar(x + len(groups) / 2 * width, [PAPER[v] for v in results], width, label="paper, Table II", alpha=0.6)
    ax.set_xticks(x, [LABELS[v] for v in results], fontsize=8)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def p_text(p: float) -> str:
    """A p-value as the reports print it: three decimals, "< 0.001" below that (never "0.000")."""
    return "< 0.001" if p < 0.0005 else f"{p:.3f}"


def _shown(path: Path) -> str:
    """``path`` relative to the working folder where it lies under it (reports stay the same on every machine),
    else as it is."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _rate_cell(r: dict[str, Any]) -> str:
    lo, hi = r["ci95"]
    return f"{100 * r['success_rate']:.1f}% ({100 * lo:.1f}-{100 * hi:.1f})"


def _paper_row(v: str, r: dict[str, Any]) -> str:
    """A table row: variant, success (95% CI), successes, the paper's figure."""
    return f"| {LABELS[v]} | {_rate_cell(r)} | {r['successes']}/{r['trials']} | {PAPER[v]:.1f}% |"


def write_report(out: Path, results: dict[str, dict[str, Any]], comparisons: dict[str, dict[str, float]],
                 header: str, runs: dict[str, dict[str, Any]],
                 ensembled: dict[str, dict[str, Any]] | None = None,
                 leakage: dict[str, list[float]] | None = None, dagger: dict[str, Any] | None = None,
                 action_steps: int = DEFAULT_ACTION_STEPS, searched: dict[str, Any] | None = None,
                 leakage_search: dict[str, list[float]] | None = None,
                 demo_landing_mm_s: list[float] | None = None,
                 ensembled_comparisons: dict[str, dict[str, float]] | None = None,
                 within: dict[str, Any] | None = None, held: dict[str, Any] | None = None,
                 by_payload: dict[str, Any] | None = None) -> Path:
    """``report.md``: our table beside the paper's, intervals, tests, training figures."""
    lines = [f"# Table II in simulation\n\n{header}\n",
             "| proprioceptive input | ours: success (95% Wilson CI) | successes | paper | mean time (s) | "
             "median peak force (N): any 0.5 ms step, 40 ms mean |",
             "|---|---|---|---|---|---|"]
    for v, r in results.items():
        t = "-" if r.get("mean_time_s") is None else f"{r['mean_time_s']:.2f}"
        f = "-" if r.get("peak_force_n_median") is None else f"{r['peak_force_n_median']:.1f}"
        if r.get("peak_force_frame_n_median") is not None:
            f += f", {r['peak_force_frame_n_median']:.1f}"
        per_seed = r.get("per_seed") or []
        counts = f"{r['successes']}/{r['trials']}"
        if len(per_seed) > 1:
            counts += " (" + ", ".join(f"{e['successes']}/{e['trials']}" for e in per_seed) + " per seed)"
        lines.append(f"| {LABELS[v]} | {_rate_cell(r)} | {counts} | {PAPER[v]:.1f}% | {t} | {f} |")
    if ensembled:
        lines += _ensemble_lines(ensembled, ensembled_comparisons, action_steps)
    if searched:
        lines += _search_lines(searched)
    lines += ["", "## Differences between variants", "", *_comparison_table("comparison", comparisons)]
    lines += _within_lines(within, held is not None)
    lines += _held_lines(held)
    lines += _payload_lines(by_payload)
    lines += _failure_lines(results)
    lines += _landing_lines(results, demo_landing_mm_s)
    if dagger:
        lines += _dagger_lines(results, dagger)
    if leakage:
        lines += _leakage_lines(leakage, leakage_search)
    lines += ["", "## Training", "",
              "Served weights: the checkpoint's exponential moving average of the weights when the EMA decay is "
              "above 0 (`filic/policy/ema.py`), else the last optimiser step's. Validation scores the served weights.",
              "", "| variant | steps | weight EMA decay | final train loss | final val loss | minutes | "
              "torch threads | CPU kernels |", "|---|---|---|---|---|---|---|---|"]
    for v, m in runs.items():
        minutes = m.get("total_train_seconds", m.get("seconds", 0)) / 60
        ema = m.get("ema_decay") or 0.0
        threads = m.get("torch_threads") or "-"  # runs from before it was recorded
        kernels = m.get("cpu_capability") or "-"
        lines.append(f"| {v} | {m.get('steps')} | {ema:g} | {m.get('final_train_loss', float('nan')):.4f} | "
                     f"{m.get('final_val_loss', float('nan')):.4f} | {minutes:.1f} | {threads} | {kernels} |")
    lines += ["", "![Table II](table2.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def _dagger_lines(results: dict[str, dict[str, Any]], dagger: dict[str, Any]) -> list[str]:
    """The report's section on the DAgger round: the second table, its gains, and the rollouts' own success."""
    lines = ["", "## After one DAgger round (beyond the paper)", "",
             f"The expert relabelled {dagger['episodes']} rollouts of each trained policy (`filic dagger`: the policy "
             "drives, the expert labels every tick, going on from the policy's command, in the approach from the "
             "peg's position and in the search from its own command); each variant was trained again on the "
             "demonstrations plus its own relabelled rollouts, with the same seed and "
             "hyperparameters, and evaluated on the same trials.", "",
             "| proprioceptive input | after DAgger (95% CI) | successes | policy success in its rollouts | "
             "gain over demonstrations only (pp, Newcombe 95% CI, Fisher p) |", "|---|---|---|---|---|"]
    for v, r in dagger["results"].items():
        base = results[v]
        c = compare_rates(base["successes"], base["trials"], r["successes"], r["trials"])
        rollouts = ", ".join(f"{100 * x:.0f}%" for x in dagger["rollout_success"][v])
        lines.append(f"| {LABELS[v]} | {_rate_cell(r)} | {r['successes']}/{r['trials']} | {rollouts} | "
                     f"{100 * c['difference']:+.1f} ({100 * c['ci95_low']:+.1f} to {100 * c['ci95_high']:+.1f}), "
                     f"p = {p_text(c['fisher_p'])} |")
    return [*lines, "", *_comparison_table("comparison after DAgger", dagger["comparisons"], " after DAgger")]


def _ensemble_lines(ensembled: dict[str, dict[str, Any]], comparisons: dict[str, dict[str, float]] | None,
                    action_steps: int) -> list[str]:
    """The report's section on the same checkpoints executed with ACT's temporal ensembling, and its tests."""
    lines = ["", "### The same checkpoints with ACT's temporal ensembling", "",
             f"Above, {_execution_words(action_steps)}. With temporal ensembling "
             "(exp(-0.01 i) weights, i = 0 the oldest prediction) the executed target is a near-uniform "
             "average of the last 25 predictions, half a second of stale plans:", "",
             "| proprioceptive input | success with ensembling (95% CI) | successes | paper |", "|---|---|---|---|"]
    lines += [_paper_row(v, r) for v, r in ensembled.items()]
    if comparisons:
        lines += ["", *_comparison_table("comparison, with ensembling", comparisons, " with ensembling")]
    return lines


def _search_lines(searched: dict[str, Any]) -> list[str]:
    """The report's section on the same checkpoints evaluated with the contact search (``--contact-search-mm``)."""
    mm = searched["amplitude_mm"]
    lines = ["", f"### The same checkpoints with the contact search ({mm:g} mm, beyond the paper)",
             "", "The executed targets are the policy's, moved along a spiral (that radius, growing by as much a "
             "turn up to three times it, a turn a second) while the estimated press is 3 N or more and the tip "
             "does not go down (`filic/control/contact_search.py`). Every variant gets the same force-triggered "
             "search, so this compares policy + search, not the policies alone:", "",
             "| proprioceptive input | success with the search (95% CI) | successes | paper |", "|---|---|---|---|"]
    for v, r in searched["results"].items():
        lines.append(_paper_row(v, r))
    return [*lines, "", *_comparison_table("comparison, with the search", searched["comparisons"], " with the search")]


def _comparison_table(label: str, comparisons: dict[str, dict[str, Any]], what: str = "") -> list[str]:
    """A table of ``comparisons`` headed ``label`` (Newcombe interval, Fisher p), followed with several training
    seeds by the same comparisons stratified by seed (``what``: their words after "The same comparisons")."""
    return [f"| {label} | difference (pp) | 95% CI (Newcombe) | Fisher exact p |", "|---|---|---|---|",
            *_comparison_rows(comparisons), *_stratified_lines(comparisons, what)]


def _comparison_rows(comparisons: dict[str, dict[str, Any]]) -> list[str]:
    """Table rows: comparison, difference (pp; with several training seeds each seed's own too), Newcombe 95 %
    interval, Fisher's exact p."""
    rows = []
    for name, c in comparisons.items():
        per_seed = c.get("per_seed_difference") or []
        seeds = f" (per seed {', '.join(f'{100 * d:+.0f}' for d in per_seed)})" if len(per_seed) > 1 else ""
        rows.append(f"| {name} | {100 * c['difference']:+.1f}{seeds} | {100 * c['ci95_low']:+.1f} to "
                    f"{100 * c['ci95_high']:+.1f} | {p_text(c['fisher_p'])} |")
    return rows


def _comparisons(results: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Every pair of variants: difference, Newcombe interval, Fisher's exact p over the pooled trials; with several
    training seeds (``pool_evaluations``' ``per_seed``) also each seed's difference, the comparison stratified by
    seed (``stratified``) and over the seeds (``between_seeds``), since the pooled interval ignores the variance
    between trainings."""
    out: dict[str, dict[str, Any]] = {}
    for a, b in (("pos", "pos_jt"), ("pos", "pos_ef"), ("pos_jt", "pos_ef")):
        ra, rb = results[a], results[b]
        out[f"{b} vs {a}"] = compare_rates(ra["successes"], ra["trials"], rb["successes"], rb["trials"])
        sa, sb = ra.get("per_seed") or [], rb.get("per_seed") or []
        if len(sa) > 1 and len(sa) == len(sb):
            strata = [(x["successes"], x["trials"], y["successes"], y["trials"]) for x, y in zip(sa, sb, strict=True)]
            differences = [s_b / n_b - s_a / n_a for s_a, n_a, s_b, n_b in strata]
            out[f"{b} vs {a}"].update(per_seed_difference=differences, stratified=stratified_comparison(strata),
                                      between_seeds=between_seeds_interval(differences))
    return out


def _stratified_lines(comparisons: dict[str, dict[str, Any]], what: str = "") -> list[str]:
    """With several training seeds: each comparison stratified by seed (Mantel-Haenszel difference, Sato interval,
    CMH p) and with the trainings as the units (mean of the seeds' differences, t interval); [] with one seed."""
    rows = [(name, c) for name, c in comparisons.items() if c.get("stratified")]
    if not rows:
        return []
    seeds = len(rows[0][1]["per_seed_difference"])
    lines = ["", f"The same comparisons{what} stratified by training seed: the Cochran-Mantel-Haenszel test compares "
             "the variants within each seed, at that seed's own level (a seed where both succeed every time adds "
             "nothing to it), and the Mantel-Haenszel difference is the seeds' weighted mean difference; the last "
             f"column takes the {seeds} trainings, not the trials, as the units, so its interval includes the "
             "variance between trainings.", "",
             "| comparison | Mantel-Haenszel difference (pp) | 95% CI (Sato) | CMH p | mean of the seeds' differences, "
             f"t 95% CI ({seeds} seeds) |", "|---|---|---|---|---|"]
    for name, c in rows:
        m, b = c["stratified"], c["between_seeds"]
        spread = (f"({100 * b['ci95_low']:+.1f} to {100 * b['ci95_high']:+.1f})" if b.get("sd", 1.0) > 0
                  else "(every training the same difference: no interval)")
        lines.append(f"| {name} | {100 * m['difference']:+.1f} | {100 * m['ci95_low']:+.1f} to "
                     f"{100 * m['ci95_high']:+.1f} | {p_text(m['cmh_p'])} | {100 * b['mean']:+.1f} {spread} |")
    return lines


def within_demonstration_time(demo_times_s: list[float], results: dict[str, dict[str, Any]],
                               ensembled: dict[str, dict[str, Any]] | None = None) -> dict[str, Any] | None:
    """Each variant's successes within the longest demonstration's time and after it (``filic.eval.demo_time``),
    for each execution evaluated (``pool_evaluations`` results), with the comparisons of the rates within; None
    without demonstrations."""
    import numpy as np

    if not demo_times_s:
        return None
    limit = max(demo_times_s)
    percentiles = [float(x) for x in np.percentile(demo_times_s, (50, 90))]
    out: dict[str, Any] = {"longest_demonstration_s": limit, "demonstration_s_percentiles_50_90": percentiles}
    for name, rs in (("chunk", results), ("ensemble", ensembled or {})):
        if rs:
            split = {v: split_successes(r["success_times_s"], r["trials"], limit) for v, r in rs.items()}
            out[name] = {"variants": split, "comparisons": _comparisons(split)}
    return out


def _within_lines(within: dict[str, Any] | None, held_too: bool = False) -> list[str]:
    """The report's section on the successes that come after every demonstration had ended (``held_too``: the
    report also has the evaluation with the clock held there, which tells whether they are the clock's)."""
    if not within:
        return []
    limit = within["longest_demonstration_s"]
    median, p90 = within["demonstration_s_percentiles_50_90"]
    lines = ["", "## Within the demonstrations' time", "",
             f"The demonstrations insert in {median:.2f} s (median; 90th percentile {p90:.2f} s, the longest "
             f"{limit:.2f} s). A success after {limit:.2f} s is behaviour at a time no training frame had; with the "
             "episode clock (`episode_time`) its shorter periods have come round by then, so such successes may be "
             "the clock's and not the observation's (`filic/eval/demo_time.py`)"
             + ("; the next section holds the clock there to tell." if held_too else "."), "",
             f"| execution | proprioceptive input | successes by {limit:.2f} s (95% CI) | successes after |",
             "|---|---|---|---|"]
    for name, words in (("chunk", "chunks"), ("ensemble", "temporal ensembling")):
        for v, r in within.get(name, {}).get("variants", {}).items():
            lo, hi = r["ci95"]
            lines.append(f"| {words} | {LABELS[v]} | {100 * r['success_rate']:.1f}% ({100 * lo:.1f}-{100 * hi:.1f}), "
                         f"{r['successes']}/{r['trials']} | {r['successes_after']} |")
    for name, words in (("chunk", "chunks"), ("ensemble", "ensembling")):
        if name in within and any(r["successes_after"] for r in within[name]["variants"].values()):
            lines += ["", *_comparison_table(f"comparison by {limit:.2f} s, {words}", within[name]["comparisons"])]
    return lines


def _held_lines(held: dict[str, Any] | None) -> list[str]:
    """The report's section on the same checkpoints with the episode clock held at the longest demonstration's
    time (``filic eval --clock-limit-s``)."""
    if not held:
        return []
    limit = held["clock_limit_s"]
    lines = ["", f"## With the clock held at {limit:.2f} s", "",
             "The policies read the episode clock (`episode_time`). Here the same checkpoints run the same trials "
             f"with the time they read held at {limit:.2f} s, the longest demonstration's, once past it (`filic eval "
             "--clock-limit-s`): a success after it no longer comes from the clock coming round, only from what the "
             "policy observes.", "",
             f"| proprioceptive input | success, clock held (95% CI) | successes | of them after {limit:.2f} s | "
             "trials ending as with the running clock | paper |", "|---|---|---|---|---|---|"]
    for v, r in held["results"].items():
        after = split_successes(r["success_times_s"], r["trials"], limit)["successes_after"]
        lines.append(f"| {LABELS[v]} | {_rate_cell(r)} | {r['successes']}/{r['trials']} | {after} | "
                     f"{r['same_outcomes']}/{r['trials']} | {PAPER[v]:.1f}% |")
    return [*lines, "", *_comparison_table("comparison, clock held", held["comparisons"], " with the clock held")]


def _landing_lines(results: dict[str, dict[str, Any]], demo_speeds: list[float] | None) -> list[str]:
    """The report's table of how the peg lands (``filic.eval.landing``): speed before first contact and impact."""
    import numpy as np

    rows = [(v, r) for v, r in results.items() if r.get("landed")]
    if not rows:
        return []
    lines = ["", "## How the peg lands", "",
             "The tip's downward speed over the tick before its first contact (40 ms mean true |F| above 1 N) and "
             "the largest 0.5 ms force from that tick to two after it (`filic/eval/landing.py`). The largest force "
             "of a trial is mostly this impact: a few milliseconds that no 25 Hz estimate, nor the force stop "
             "acting on it, can see; coming down slower is what lowers it.", "",
             "| source | landed | landing speed (mm/s): median | landing peak (N): median | trials whose largest "
             "force is the landing's |", "|---|---|---|---|---|"]
    if demo_speeds:
        lines.append(f"| demonstrations (the expert) | {len(demo_speeds)} | {float(np.median(demo_speeds)):.1f} "
                     f"(10-90 %: {np.percentile(demo_speeds, 10):.1f}-{np.percentile(demo_speeds, 90):.1f}) | - | - |")
    for v, r in rows:
        lines.append(f"| {LABELS[v]} | {r['landed']}/{r['trials']} | {r['landing_speed_mm_s_median']:.1f} | "
                     f"{r['landing_peak_n_median']:.1f} | {100 * r['landing_peak_share']:.0f} % |")
    return lines


def _failure_lines(results: dict[str, dict[str, Any]]) -> list[str]:
    """The report's table of where the failed trials ended (``filic.eval.failures``)."""
    from filic.eval.failures import OUTCOMES

    rows = [(v, r["failures"]) for v, r in results.items() if r.get("failures")]
    if not any(sum(f["counts"].values()) for _, f in rows):
        return []
    lines = ["", "## How the failures ended", "",
             "From the true final position of the peg tip (`filic/eval/failures.py`); the miss is tip minus hole "
             "centre (mm, world) for the trials that rest on the block face:", "",
             "| proprioceptive input | failures | " + " | ".join(OUTCOMES) + " | face: median miss (mm) | "
             "face: mean miss x, y (mm) |", "|---|" + "---|" * (len(OUTCOMES) + 3)]
    for v, f in rows:
        counts = [f["counts"].get(o, 0) for o in OUTCOMES]
        median = "-" if f["face_miss_median_mm"] is None else f"{f['face_miss_median_mm']:.2f}"
        mean = "-" if f["face_miss_mean_xy_mm"] is None else ", ".join(f"{x:+.2f}" for x in f["face_miss_mean_xy_mm"])
        lines.append(f"| {LABELS[v]} | {sum(counts)} | " + " | ".join(map(str, counts)) + f" | {median} | {mean} |")
    return lines


def cue_leakage(dataset: Path, seed: int = 0) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """How much of the commanded lead (action - state, m, world) each cue reveals: held-out R^2 (per axis x, y, z)
    of a linear least-squares fit from each variant's low-dimensional inputs: the state alone, state + joint torque,
    state + estimated wrench (force and moment, the six channels ``pos_ef`` reads), and state + force alone
    (``pos_ef_force``, the policy's ``cue_indices=[0,1,2]``), which shows the moments' share.

    Under impedance control the measured joint torque holds K (q_hat - q), i.e. the previous command's lead over
    the arm: a policy given it can copy its own last action (the "copycat" shortcut of behaviour cloning with
    proprioceptive history), which a high R^2 here exposes before any training.

    Returns (over every frame, over the frames of the expert's search on the face only: from its ``touch`` to its
    ``insertion`` event, what each cue says about the correction itself; the latter empty when fewer than 50 such
    frames are recorded). The dataset is read once for both."""
    import numpy as np

    from filic.data.lerobot import LeRobotDataset

    ds = LeRobotDataset.open(dataset)
    cols: dict[str, list[np.ndarray]] = {"observation.state": [], "observation.effort": [], "observation.wrench": [],
                                         "action": []}
    searching: list[np.ndarray] = []
    for i in range(ds.num_episodes):
        ep = ds.episode(i)
        for key in cols:
            cols[key].append(np.asarray(ep[key], dtype=np.float64))
        mask = np.zeros(len(cols["action"][-1]), dtype=bool)
        events = dict((name, step) for name, step in ds.episode_meta(i).get("events") or [])
        if "touch" in events and "insertion" in events:
            mask[int(events["touch"]):int(events["insertion"])] = True
        searching.append(mask)
    state, effort, wrench, action = (np.concatenate(cols[k]) for k in cols)
    search = np.concatenate(searching)
    every = _cue_fits(state, effort, wrench, action, seed)
    if search.sum() < 50:
        return every, {}
    return every, _cue_fits(state[search], effort[search], wrench[search], action[search], seed)


def _cue_fits(state: Any, effort: Any, wrench: Any, action: Any, seed: int) -> dict[str, list[float]]:
    """``cue_leakage``'s held-out R^2 of the lead from each variant's inputs, over the frames given."""
    import numpy as np

    lead = action[:, :3] - state[:, :3]
    return {
        "pos": heldout_r2(state, lead, seed),
        "pos_jt": heldout_r2(np.c_[state, effort], lead, seed),
        "pos_ef": heldout_r2(np.c_[state, wrench], lead, seed),
        "pos_ef_force": heldout_r2(np.c_[state, wrench[:, :3]], lead, seed),
    }


def heldout_r2(x: Any, y: Any, seed: int = 0) -> list[float]:
    """R^2 per column of y on a random held-out fifth, of an affine least-squares fit y ~ x on the rest."""
    import numpy as np

    x = np.c_[np.asarray(x, dtype=np.float64), np.ones(len(x))]
    y = np.asarray(y, dtype=np.float64)
    order = np.random.default_rng(seed).permutation(len(y))
    train, test = order[: len(order) * 4 // 5], order[len(order) * 4 // 5:]
    coef = np.linalg.lstsq(x[train], y[train], rcond=None)[0]
    resid = y[test] - x[test] @ coef
    return [round(float(v), 3) for v in 1.0 - resid.var(0) / np.maximum(y[test].var(0), 1e-18)]


def _leakage_lines(leak: dict[str, list[float]], search: dict[str, list[float]] | None = None) -> list[str]:
    lines = ["", "## What each cue reveals about the commanded action", "",
             "Held-out R^2 of a linear fit of the commanded lead (action - state, per axis) from each variant's "
             "low-dimensional inputs, over every recorded frame (`cue_leakage` in `filic/eval/table2.py`). The "
             "measured joint torque carries the impedance term K (q_hat - q), the previous command's lead over "
             "the arm, so a policy can learn to repeat its own last motion (and to stay still when still) instead "
             "of reading the scene:", "", "| inputs | R^2 x | R^2 y | R^2 z |", "|---|---|---|---|"]
    lines += _leakage_rows(leak)
    if search:
        lines += ["", "The same over the frames of the expert's search on the face only (from its touch to the "
                  "insertion), what each cue says about the correction itself:", "",
                  "| inputs | R^2 x | R^2 y | R^2 z |", "|---|---|---|---|", *_leakage_rows(search)]
    return lines


def _leakage_rows(leak: dict[str, list[float]]) -> list[str]:
    rows = []
    for v, vals in leak.items():
        rows.append(f"| {LEAKAGE_LABELS[v]} | " + " | ".join(f"{x:.2f}" for x in vals) + " |")
    return rows


def run_table2(out: Path, preset: str, demos: int, trials: int, steps: int | None, seed: int, workers: int,
               dataset: Path | None, image_size: str, ensemble_too: bool = True, seeds: int = 1,
               dagger_episodes: int = 0, action_steps: int = DEFAULT_ACTION_STEPS,
               command_noise_mm: float | None = None, loop: Mapping[str, Any] | None = None,
               train_jobs: int | None = None, train_threads: int | None = None,
               contact_search_mm: float = 0.0, expert_search: str | None = None,
               policy_set: tuple[str, ...] = (), latent: str = "zero", eval_device: str = "cpu",
               clock_held: bool = True, command_noise_tau_s: float | None = None) -> dict[str, Any]:
    t0 = time.perf_counter()
    previous = _previous_invocations(out / "metrics.json")
    _check_policy_set(out, policy_set)
    stage_s: dict[str, float] = {}

    def timed(name: str, fn: Any, *args: Any) -> Any:
        start = time.perf_counter()
        value = fn(*args)
        stage_s[name] = round(time.perf_counter() - start, 1)
        return value

    data_root = dataset if dataset is not None else out / "dataset"
    collection = timed("collect", ensure_dataset, data_root, demos, seed, workers, image_size, command_noise_mm,
                       expert_search, loop, command_noise_tau_s)
    specs = [(v + seed_suffix(k), v, seed + k) for k in range(seeds) for v in VARIANTS]
    jobs = default_train_jobs(len(specs)) if train_jobs is None else min(train_jobs, len(specs))
    if jobs > 1 and train_threads is None:
        from filic.policy.side_by_side import threads_per_job

        train_threads = threads_per_job(jobs)
    runs = timed("train", ensure_runs, data_root, out / "runs", specs, preset, steps, jobs, train_threads,
                 policy_set)
    ev = "eval" if latent == "zero" else f"eval_latent_{latent}"  # each latent's evaluations kept apart

    def evaluate_seeds(v: str, what: str, folder: str, execution: str = "chunk", steps: int = action_steps,
                       search_m: float = 0.0, clock_limit_s: float | None = None) -> list[dict[str, Any]]:
        """Every training seed of variant ``v`` evaluated (or reused) into ``OUT/folder``; ``what``: the stage's
        words after its name."""
        names = [v + seed_suffix(k) for k in range(seeds)]
        return [timed(f"eval {n}{what}", ensure_eval, out / "runs" / n, out / folder / n, trials, workers, execution,
                      steps, search_m, latent, eval_device, clock_limit_s) for n in names]

    results, ensembled = {}, {}
    chunk_evals: dict[str, list[dict[str, Any]]] = {}
    for v in VARIANTS:
        chunk_evals[v] = evaluate_seeds(v, "", ev)
        results[v] = pool_evaluations(chunk_evals[v])
        if ensemble_too:
            ensembled[v] = pool_evaluations(evaluate_seeds(v, " (ensembling)", f"{ev}_ensemble", "ensemble", 1))
    searched: dict[str, Any] | None = None
    if contact_search_mm > 0:
        search_m = contact_search_mm / 1000
        searched = {"amplitude_mm": contact_search_mm, "results": {
            v: pool_evaluations(evaluate_seeds(v, " (contact search)", f"{ev}_search", search_m=search_m))
            for v in VARIANTS}}
        searched["comparisons"] = _comparisons(searched["results"])
    from filic.data.lerobot import LeRobotDataset

    demo_data = LeRobotDataset.open(data_root)
    demo_times = demonstration_end_times(demo_data)
    held: dict[str, Any] | None = None
    if clock_held and demo_times and _reads_episode_clock(out / "runs" / specs[0][0]):
        limit = max(demo_times)
        held = {"clock_limit_s": limit, "results": {}}
        for v in VARIANTS:
            evals = evaluate_seeds(v, " (clock held)", f"{ev}_clock_held", clock_limit_s=limit)
            held["results"][v] = {**pool_evaluations(evals), "same_outcomes": same_outcomes(chunk_evals[v], evals)}
        held["comparisons"] = _comparisons(held["results"])
    comparisons = _comparisons(results)
    ensembled_comparisons = _comparisons(ensembled) if ensembled else None
    dagger: dict[str, Any] | None = None
    if dagger_episodes > 0:
        dagger = {"episodes": dagger_episodes, "results": {}, "rollout_success": {}}
        for v in VARIANTS:
            evals, rollout_success = [], []
            for k in range(seeds):
                name = v + seed_suffix(k)
                record = timed(f"dagger {name}", ensure_dagger, out / "runs" / name, data_root, out / "dagger" / name,
                               dagger_episodes, seed + k, workers, action_steps)
                rollout_success.append(record["dagger"]["policy_success_rate"])
                runs[f"{name}_dagger"] = timed(f"train {name}_dagger", ensure_run, out / "dagger" / name,
                                               out / "runs" / f"{name}_dagger", v, preset, steps, seed + k,
                                               [] if train_threads is None else ["--threads", str(train_threads)],
                                               policy_set)
                evals.append(timed(f"eval {name}_dagger", ensure_eval, out / "runs" / f"{name}_dagger",
                                   out / "eval" / f"{name}_dagger", trials, workers, "chunk", action_steps, 0.0,
                                   "zero", eval_device))
            dagger["results"][v] = pool_evaluations(evals)
            dagger["rollout_success"][v] = rollout_success
        dagger["comparisons"] = _comparisons(dagger["results"])
    leak, leak_search = cue_leakage(data_root, seed)
    demo_landing = demonstration_landings(demo_data)
    within = within_demonstration_time(demo_times, results, ensembled)
    by_payload = successes_by_payload(chunk_evals, LoopProtocol.of(collection).payload_kg)
    seconds = time.perf_counter() - t0
    invocations = [*previous, {"seconds": round(seconds, 1), "stages": stage_s}]
    ran = ", ".join(f"{k} {v / 60:.1f}" for k, v in stage_s.items() if v >= 1.0) or "nothing (all reused)"
    history = ""
    if previous:
        history = " Earlier invocations on this OUT: " + "; ".join(
            f"{inv['seconds'] / 60:.1f} min" for inv in previous) + "."
    header = (f"{collection.get('episodes')} demonstrations ({recording_words(collection)}), preset "
              f"`{preset}`, {trials} seeded trials "
              f"per training (the same trial seeds for every variant), identical seeds and hyperparameters, "
              f"{seeds} training seed(s) per variant{' (trials pooled over the seeds)' if seeds > 1 else ''}; "
              f"in the trials {_execution_words(action_steps)}{_latent_words(latent)}"
              f"{f', plus one DAgger round of {dagger_episodes} relabelled rollouts per training' if dagger else ''}; "
              f"{_training_words(jobs, train_threads)}{_policy_set_words(policy_set)}. "
              f"Wall time of this invocation: {seconds / 60:.1f} min (minutes per stage: {ran}; stages already "
              f"finished in OUT are reused).{history}")
    _bar_chart(out / "table2.png", results, f"Table II in simulation ({preset} preset, {trials} trials each)",
               (("FILIC, clock held at the demonstrations' end", held["results"] if held else None),
                ("FILIC + one DAgger round", dagger["results"] if dagger else None)))
    write_report(out, results, comparisons, header, runs, ensembled, leak, dagger, action_steps, searched,
                 leak_search, demo_landing, ensembled_comparisons, within, held, by_payload)
    metrics: dict[str, Any] = {**results, "demos": collection.get("episodes"), "preset": preset,
                               "comparisons": comparisons, "trials": trials, "seeds": seeds, "seconds": seconds,
                               "invocations": invocations, "cue_leakage_r2": leak,
                               "cue_leakage_search_r2": leak_search,
                               "demonstration_landing_speed_mm_s": demo_landing,
                               "within_demonstration_time": within, "by_payload": by_payload,
                               "paper": PAPER, "dataset": str(data_root), "execution": "chunk",
                               "action_steps": action_steps, "latent": latent,
                               "eval_device": eval_device,
                               "with_temporal_ensembling": ensembled,
                               "comparisons_with_temporal_ensembling": ensembled_comparisons,
                               "with_contact_search": searched,
                               "with_clock_held": held,
                               "train_jobs": jobs,
                               "train_threads": train_threads, "policy_set": list(policy_set),
                               "dagger": dagger}
    write_metrics(out, metrics)
    write_json(out / "runs.json", runs)
    return metrics


def _policy_set_words(policy_set: tuple[str, ...]) -> str:
    """The report header's words for table2's ``--set`` items ("" without any)."""
    if not policy_set:
        return ""
    return "; every training with " + ", ".join(f"`{x}`" for x in policy_set) + " (`filic train --set`)"


def _training_words(jobs: int, threads: int | None) -> str:
    """How the trainings shared the machine (``--train-jobs``, ``--train-threads``), in words."""
    each = "torch's default threads" if threads is None else f"{threads} torch thread{'s' if threads > 1 else ''}"
    if jobs <= 1:
        return f"trainings of this invocation one after another, with {each}"
    return f"trainings of this invocation {jobs} side by side, each with {each}"


def _execution_words(action_steps: int) -> str:
    """How the trials execute the policy's chunks (``filic eval --action-steps``), in words."""
    if action_steps == 1:
        return "every tick executes the first action of the newest chunk"
    return (f"each forward pass's first {action_steps} actions are executed open loop "
            f"(the policy runs every {action_steps} ticks)")


def _latent_words(latent: str) -> str:
    if latent == "zero":
        return ""
    return (", the CVAE latent drawn once per trial from the prior N(0, I), seeded by the trial's seed (`--latent "
            "episode`, beyond the paper; ACT's z = 0 otherwise)")


def recording_words(collection: dict[str, Any]) -> str:
    """The report header's words on how the demonstrations were recorded."""
    if collection.get("recorded_elsewhere"):
        return "a dataset FILIC did not record, used as it is"
    return (f"{collection.get('corrective_episodes')} with force-guided corrections, "
            f"{collection.get('single_shot_episodes')} single-shot; expert success "
            f"{100 * (collection.get('expert_success_rate') or 0):.1f}%{recording_note(collection)}")


def recording_note(collection: dict[str, Any]) -> str:
    """How the demonstrations' commands were perturbed (``filic collect --command-noise-mm``) and the inner loop's
    friction feed-forward (``--friction-compensation``) and the wrench estimator (``--estimator``), where they differ
    from the paper's protocol."""
    loop, expert = LoopProtocol.of(collection), ExpertProtocol.of(collection)
    noise, tau = expert.command_noise_m, expert.command_noise_tau_s
    note = f"; DART: executed with {1000 * noise:g} mm command noise" if noise else ""
    if noise and tau:
        note += f" (a first-order process of time constant {tau:g} s, beyond DART)"
    if loop.friction_compensation:
        note += f"; inner loop with {loop.friction_compensation:g} x the identified Coulomb friction fed forward"
    if loop.estimator != "inverse_dynamics":  # the paper's eq. 6
        note += f"; wrench estimator {loop.estimator}"
    if loop.block_height_m:
        note += (f"; the block raised or lowered within +-{1000 * loop.block_height_m:g} mm per episode (beyond the "
                 "paper)")
    if loop.hole_range_m != LoopProtocol.hole_range_m:
        note += (f"; the hole drawn within +-{1000 * loop.hole_range_m:g} mm in x and y per episode (the paper's "
                 f"fixed hole: +-{1000 * LoopProtocol.hole_range_m:g} mm)")
    if loop.payload_kg:
        note += (f"; the tool loaded with 0..{1000 * loop.payload_kg:g} g per episode, unknown to the twin, tared out "
                 "of the wrench only (beyond the paper)")
    if loop.tare_load:
        note += ("; the estimator's tare identifies a load at the tool and follows it through the pose (beyond the "
                 "paper)")
    if loop.load_feedforward:
        note += "; the inner loop also holds the identified load (its gravity fed forward; beyond the paper)"
    if loop.tare_settle_s is not None:
        note += f"; the start pose held {loop.tare_settle_s:g} s before the tare"
    if expert.search != "direct":
        start = "a random start direction each search" if expert.search == "spiral_random" else "starting towards +x"
        note += f"; the expert's correction a blind spiral around where it touched, {start} (beyond the paper)"
    if loop.compliance_decoupling:
        note += "; inner loop with compliance decoupling: a press does not push the tip sideways (beyond the paper)"
    if expert.overrides:
        settings = ", ".join(f"{k} = {v}" for k, v in sorted(expert.overrides.items()))
        note += f"; the expert's {settings} (beyond the paper)"
    if expert.early_touch_cue:
        note += "; scripted expert version 1 (its force-only touch cue fired in the air under DART)"
    return note


def _check_policy_set(out: Path, policy_set: tuple[str, ...]) -> None:
    """Keep the ``--set`` items of the first invocation on ``out`` (``policy_set.json``, written before anything
    trains, so an interrupted one counts too); FilicError when a later one gives others."""
    path = out / "policy_set.json"
    if not path.exists():
        write_json(path, {"policy_set": list(policy_set)})
        return
    try:
        before = list(json.loads(path.read_text()).get("policy_set") or [])
    except (OSError, json.JSONDecodeError, AttributeError) as exc:
        raise FilicError(f"{path} is unreadable; remove it if OUT's runs were trained with this --set") from exc
    if before != list(policy_set):
        said = " ".join(f"--set {x}" for x in before) or "no --set"
        raise FilicError(f"{out} was trained with {said}: give the same, or use another --out")


def _previous_invocations(path: Path) -> list[dict[str, Any]]:
    """Timing of earlier invocations on the same OUT (so a regenerated report keeps the first full run's time)."""
    if not path.exists():
        return []
    try:
        done = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return []
    if isinstance(done.get("invocations"), list):
        return [inv for inv in done["invocations"] if isinstance(inv, dict) and "seconds" in inv]
    return [{"seconds": round(float(done["seconds"]), 1), "stages": {}}] if "seconds" in done else []


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="filic experiment table2", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True)
    parser.add_argument("--protocol", metavar="NAME", choices=list(PROTOCOLS),
                        help="a named protocol of the README's Table II, its flags first (later flags add to or "
                             "override them): " + "; ".join(f"{name}: {' '.join(flags)}, {words}"
                                                           for name, (words, flags) in PROTOCOLS.items()
                                                           ).replace("%", "%%"))
    parser.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    parser.add_argument("--demos", type=int, default=150)
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--steps", type=int, default=None, help="training steps per variant (default: preset's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--eval-device", default="auto", choices=["auto", "cpu", "cuda"],
                        help="where the evaluations run the policies: auto (default) cuda where torch sees a GPU, "
                             "else cpu (onnx)")
    parser.add_argument("--dataset", default=None, help="use this dataset instead of collecting one")
    parser.add_argument("--image-size", default=None,
                        help="camera HxW of a collected dataset (preset default); the policies' input stays the "
                        "preset's unless --set 'image_size=[H,W]'")
    parser.add_argument("--seeds", type=int, default=1,
                        help="training seeds per variant (seed, seed+1, ...); their trials are pooled, and each "
                             "comparison is also stratified by seed (Mantel-Haenszel, CMH) and over the seeds (t)")
    parser.add_argument("--dagger-episodes", type=int, default=0,
                        help="one DAgger round per training with this many relabelled rollouts (0: the paper's "
                             "protocol, demonstrations only)")
    parser.add_argument("--action-steps", type=int, default=DEFAULT_ACTION_STEPS, metavar="N",
                        help="the trials execute N targets of each chunk open loop (filic eval --action-steps; "
                             f"default {DEFAULT_ACTION_STEPS}; 1: the policy runs every tick)")
    parser.add_argument("--command-noise-mm", type=float, default=None, metavar="MM",
                        help="DART noise of the recording (filic collect --command-noise-mm; default: a given or "
                             f"finished recording's own, {DEFAULT_COMMAND_NOISE_MM:g} for a new one)")
    parser.add_argument("--expert-search", default=None, choices=list(EXPERT_SEARCHES),
                        help="how the demonstrations' expert searches on the face (filic collect --expert-search; "
                             "default: a given or finished recording's own, 'direct' for a new one)")
    parser.add_argument("--command-noise-tau-s", type=float, default=None, metavar="S",
                        help="record with DART's noise a first-order process of this time constant (filic collect "
                             "--command-noise-tau-s; default: a given or finished recording's own, 0 for a new one: a "
                             "new draw each tick)")
    add_loop_flags(parser, {"estimator": DEFAULT_ESTIMATOR, "friction_compensation": DEFAULT_FRICTION_COMPENSATION})
    parser.add_argument("--train-jobs", type=int, default=None, metavar="J",
                        help="trainings run side by side, one process each (default: "
                             f"{DEFAULT_CPU_TRAIN_JOBS} without CUDA, 1 with it)")
    parser.add_argument("--train-threads", type=int, default=None, metavar="T",
                        help="torch threads per training (default: the cores shared out over the side-by-side "
                             "trainings, torch's own for one at a time); the weights depend on it in the last bits")
    parser.add_argument("--contact-search-mm", type=float, default=0.0, metavar="MM",
                        help="beyond the paper: also evaluate every checkpoint with the contact search of this "
                             "amplitude (filic eval --contact-search-mm; e.g. 1.5), reported apart; default 0: not")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=JSON",
                        help="a policy config field for every training (filic train --set, repeatable), e.g. "
                             "motion_ticks=5; named in the report; an OUT trained otherwise is refused")
    parser.add_argument("--latent", default="zero", choices=LATENT_MODES,
                        help="the CVAE latent in every evaluation: zero (ACT's inference, default; OUT/eval) or "
                             "episode (beyond the paper: one draw from the prior per trial, as filic eval --latent; "
                             "OUT/eval_latent_episode); the recording and trainings in OUT are reused")
    parser.add_argument("--no-ensemble-eval", action="store_true",
                        help="skip the second evaluation with ACT's temporal ensembling")
    parser.add_argument("--record-only", action="store_true",
                        help="record (or finish) the demonstrations with this protocol and stop: OUT/dataset, or "
                             "--dataset; then train and evaluate further seeds on it with --dataset D --seed K")
    parser.add_argument("--no-clock-held-eval", action="store_true",
                        help="with policies that read the episode clock (--set episode_time=true), skip the "
                             "evaluation with the clock held at the longest demonstration's time (OUT/eval_clock_held)")
    args = parser.parse_args(expand_protocol(argv) if "-h" not in argv and "--help" not in argv else argv)
    chunk = make_config(args.preset).chunk_size
    if not 1 <= args.action_steps <= chunk:
        raise FilicError(f"--action-steps must be in 1..{chunk} (the {args.preset} preset's chunk), "
                         f"got {args.action_steps}")
    if args.demos < 3 or args.trials < 1 or args.seeds < 1 or args.dagger_episodes < 0:
        raise FilicError("--demos must be at least 3, --trials and --seeds at least 1, --dagger-episodes at least 0")
    if (args.train_jobs is not None and args.train_jobs < 1) or (args.train_threads is not None
                                                                  and args.train_threads < 1):
        raise FilicError("--train-jobs and --train-threads must be at least 1")
    check_protocol_flags(args.command_noise_mm, args.command_noise_tau_s)
    loop = loop_flags(args)
    if args.contact_search_mm:  # a one-line error now, not after the recording and the trainings
        from filic.control.contact_search import ContactSearchConfig

        ContactSearchConfig.from_mm(args.contact_search_mm)
    from filic.settings import parse_set, parse_size

    make_config(args.preset, **parse_set(args.set))  # unknown fields and bad values: one line, before anything
    image_size = args.image_size or ("240x320" if args.preset == "paper" else "96x128")
    parse_size(image_size, "--image-size", even=True)  # as filic collect checks it, before the recording starts
    from filic.eval.rollout import check_device

    eval_device = check_device(args.eval_device)
    out = prepare_out(args.out)
    if args.record_only:
        data_root = Path(args.dataset) if args.dataset else out / "dataset"
        t0 = time.perf_counter()
        c = ensure_dataset(data_root, args.demos, args.seed, args.workers, image_size, args.command_noise_mm,
                           args.expert_search, loop, args.command_noise_tau_s)
        summary(f"table2 --record-only: {c.get('episodes')} demonstrations ({recording_words(c)}) in "
                f"{(time.perf_counter() - t0) / 60:.1f} min -> {data_root}; train and evaluate on it with "
                f"--dataset {data_root} --seed K")
        return 0
    m = run_table2(out, args.preset, args.demos, args.trials, args.steps, args.seed, args.workers,
                   Path(args.dataset) if args.dataset else None, image_size, not args.no_ensemble_eval,
                   args.seeds, args.dagger_episodes, args.action_steps, args.command_noise_mm, loop,
                   args.train_jobs, args.train_threads, args.contact_search_mm, args.expert_search, tuple(args.set),
                   args.latent, eval_device, not args.no_clock_held_eval, args.command_noise_tau_s)
    after = ""
    if m["with_clock_held"]:
        after += f"; clock held at {m['with_clock_held']['clock_limit_s']:.2f} s " + ", ".join(
            f"{v} {100 * m['with_clock_held']['results'][v]['success_rate']:.0f}%" for v in VARIANTS)
    if m["dagger"]:
        after += "; after DAgger " + ", ".join(f"{v} {100 * m['dagger']['results'][v]['success_rate']:.0f}%"
                                              for v in VARIANTS)
    summary("table2: " + ", ".join(f"{v} {100 * m[v]['success_rate']:.0f}%" for v in VARIANTS) + after
            + f" (paper 68/80/90%) in {m['seconds'] / 60:.1f} min -> {out}/report.md")
    return 0
