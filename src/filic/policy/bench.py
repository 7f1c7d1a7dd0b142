"""``filic bench policy``: latency of one 25 Hz policy tick at batch 1 (two cameras, fresh frames every tick).

A tick is ``FilicPolicy.act``: observation checks, stacking (and resizing where the camera size differs),
the forward pass with z = 0 and temporal ensembling. Weights are random (latency does not depend on them).
Every configuration is compared against torch fp32 for accuracy (max |difference| of the action chunk in
dataset-std units). For a preset whose default tick is over the budget (40 ms p95), a search reports what each
step bought: threads, backend, ``torch.compile`` with freezing (pre-packed oneDNN weights, fused element-wise
ops), reduced precision (bf16 on AMX/AVX512-BF16 CPUs, int8 ONNX), and only then resolution.
Caching the encoder across ticks is not an option: the images change every tick.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from filic.errors import FilicError
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.policy.configuration_filic import PRESETS, VARIANT_CUE_KEYS, FilicConfig, make_config
from filic.policy.inference import FilicPolicy, auto_backend
from filic.policy.modeling_filic import FilicModel, count_parameters

log = logging.getLogger(__name__)
BUDGET_MS = 40.0  # one 25 Hz tick
STD = {"observation.state": 0.05, "observation.wrench": 5.0, "observation.effort": 1.0, "action": 0.05}


@dataclasses.dataclass(frozen=True)
class Setting:
    backend: str  # torch | onnx
    precision: str  # fp32 | bf16 (torch) | int8 (onnx)
    threads: int
    image_size: tuple[int, int]
    compiled: bool = False  # torch.compile with freezing (torch backend only)

    @property
    def name(self) -> str:
        h, w = self.image_size
        return f"{self.backend}-{self.precision}{'-compiled' if self.compiled else ''}-t{self.threads}-{h}x{w}"


def _model(cfg: FilicConfig, size: tuple[int, int], seed: int) -> FilicModel:
    torch.manual_seed(seed)
    model = FilicModel(dataclasses.replace(cfg, image_size=size), load_pretrained=False)
    model.state_norm.mean.fill_(0.3)
    model.state_norm.std.fill_(STD["observation.state"])
    model.action_norm.mean.fill_(0.3)
    model.action_norm.std.fill_(STD["action"])
    if model.cue_norm is not None and cfg.cue_key is not None:
        model.cue_norm.std.fill_(STD[cfg.cue_key])
    return model.eval()


def _observations(cfg: FilicConfig, camera_size: tuple[int, int], n: int, seed: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    h, w = camera_size
    out = []
    for _ in range(n):
        obs: dict[str, Any] = {key: rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for key in cfg.camera_keys}
        obs[cfg.state_key] = 0.3 + rng.normal(0, 0.05, cfg.state_dim)
        if cfg.cue_key is not None:
            obs[cfg.cue_key] = rng.normal(0, 5.0, 6)
        out.append(obs)
    return out


def _policy(model: FilicModel, s: Setting, cache: Path) -> FilicPolicy:
    return FilicPolicy(
        model,
        backend=s.backend,
        num_threads=s.threads,
        precision="bf16" if s.precision == "bf16" else "fp32",
        quantize=s.precision == "int8",
        cache_dir=cache,
        compile=s.compiled,
    )


class Candidate:
    """One prepared setting: its policy, its accuracy against torch fp32 and the tick times of each round."""

    def __init__(self, cfg: FilicConfig, s: Setting, camera_size: tuple[int, int], cache: Path, seed: int) -> None:
        self.setting = s
        self.camera_size = camera_size
        self.obs = _observations(cfg, camera_size, 8, seed)
        torch.set_num_threads(s.threads)
        reference = FilicPolicy(_model(cfg, s.image_size, seed), backend="torch", ensemble=False)
        expect = reference.predict_chunk(self.obs[0])
        model = _model(cfg, s.image_size, seed)
        self.params = count_parameters(model)
        t0 = time.perf_counter()
        self.policy = _policy(model, s, cache / f"{s.image_size[0]}x{s.image_size[1]}")
        self.setup_s = time.perf_counter() - t0
        self.err = float(np.max(np.abs(self.policy.predict_chunk(self.obs[0]) - expect)) / STD["action"])
        self.rounds: list[np.ndarray] = []

    def run(self, iters: int, warmup: int) -> None:
        """One round: ``warmup`` untimed ticks, then ``iters`` timed ticks (ms), fresh frames every tick."""
        torch.set_num_threads(self.setting.threads)
        self.policy.reset()
        for i in range(warmup):
            self.policy.act(self.obs[i % len(self.obs)])
        times = []
        for i in range(iters):
            t = time.perf_counter()
            self.policy.act(self.obs[i % len(self.obs)])
            times.append((time.perf_counter() - t) * 1000.0)
        self.rounds.append(np.asarray(times))

    def result(self) -> dict[str, Any]:
        """Figures of the quietest round (lowest median: other processes share the cores) and of all rounds."""
        best = min(self.rounds, key=lambda ms: float(np.median(ms)))
        pooled = np.concatenate(self.rounds)
        s = self.setting
        return {
            "setting": s.name,
            "backend": s.backend,
            "precision": s.precision,
            "compiled": s.compiled,
            "threads": s.threads,
            "image_size": list(s.image_size),
            "camera_size": list(self.camera_size),
            "p50_ms": round(float(np.percentile(best, 50)), 2),
            "p95_ms": round(float(np.percentile(best, 95)), 2),
            "mean_ms": round(float(best.mean()), 2),
            "p95_all_rounds_ms": round(float(np.percentile(pooled, 95)), 2),
            "rounds": len(self.rounds),
            "ticks_per_round": int(best.size),
            "max_err_action_std": round(self.err, 5),
            "setup_s": round(self.setup_s, 2),
            "params": self.params,
        }


def measure_all(
    cfg: FilicConfig,
    settings: list[Setting],
    camera_size: tuple[int, int],
    args: argparse.Namespace,
    cache: Path,
) -> list[dict[str, Any]]:
    """Prepare every setting, then time them in interleaved rounds (so a burst of load hits all alike)."""
    cands = [Candidate(cfg, s, camera_size, cache, args.seed) for s in progress(settings, desc="prepare")]
    for _ in progress(range(args.rounds), desc="rounds", total=args.rounds):
        for c in cands:
            c.run(args.iters, args.warmup)
    results = [c.result() for c in cands]
    for r in results:
        print(
            f"  {r['setting']:<28} p50 {r['p50_ms']:7.1f} ms  p95 {r['p95_ms']:7.1f} ms"
            f"  (all rounds p95 {r['p95_all_rounds_ms']:.1f})  err {r['max_err_action_std']:.4f} std",
            flush=True,
        )
    del cands
    return results


def _bf16_ok() -> bool:
    flags = ""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        pass
    return "amx_bf16" in flags or "avx512_bf16" in flags


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="filic bench policy", description="Latency of one FILIC policy tick.")
    p.add_argument("--preset", choices=PRESETS, default="cpu")
    p.add_argument("--variant", choices=sorted(VARIANT_CUE_KEYS), default="pos_ef")
    p.add_argument("--out", required=True)
    p.add_argument("--iters", type=int, default=40, help="timed ticks per setting and round")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds; the quietest one is reported")
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="threads of the headline setting (default: cores)")
    p.add_argument("--no-search", action="store_true", help="only the default-resolution comparison")
    p.add_argument("--no-compile", action="store_true", help="skip the torch.compile settings (they compile first)")
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.iters < 5 or args.warmup < 0 or args.rounds < 1:
        raise FilicError("--iters must be at least 5, --rounds at least 1 and --warmup non-negative")
    out = prepare_out(args.out)
    cfg = make_config(args.preset, args.variant)
    cores = args.threads or min(os.cpu_count() or 1, 8)
    size = cfg.image_size
    settings = [Setting("torch", "fp32", t, size) for t in sorted({1, cores})]
    settings += [Setting("onnx", "fp32", t, size) for t in sorted({1, cores})]
    settings.append(Setting("onnx", "int8", cores, size))
    if not args.no_compile:
        settings.append(Setting("torch", "fp32", cores, size, compiled=True))
    if _bf16_ok():
        settings.append(Setting("torch", "bf16", cores, size))
        if not args.no_compile:
            settings.append(Setting("torch", "bf16", cores, size, compiled=True))
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="filic_bench_") as tmp:
        cache = Path(tmp)
        results = measure_all(cfg, settings, size, args, cache)
        fp32 = [r for r in results if r["precision"] == "fp32" and not r["compiled"]]
        auto = next(r for r in fp32 if r["backend"] == auto_backend("cpu") and r["threads"] == cores)
        best = min(results, key=lambda r: r["p95_ms"])
        search = None
        if not args.no_search:
            search = _search(cfg, results, cores, args, cache)
    metrics: dict[str, Any] = {
        "preset": args.preset,
        "variant": args.variant,
        "params": auto["params"],
        "p50_ms": auto["p50_ms"],
        "p95_ms": auto["p95_ms"],
        "backend": auto["backend"],
        "precision": auto["precision"],
        "threads": auto["threads"],
        "image_size": list(size),
        "cameras": len(cfg.camera_keys),
        "budget_ms": BUDGET_MS,
        "fastest_at_default_resolution": best,
        "configs": results,
        "search": search,
        "cpu": _cpu_name(),
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
        "cores": os.cpu_count(),
        "note": "p50_ms/p95_ms: the default FilicPolicy backend ('auto', fp32) with all cores; one tick "
        "includes checks, stacking, the forward pass and temporal ensembling; fresh frames every tick",
    }
    write_metrics(out, metrics)
    tail = ""
    if search is not None:
        chosen = search.get("under_budget")
        tail = (
            f"; under {BUDGET_MS:.0f} ms: {chosen['setting']} p95 {chosen['p95_ms']} ms"
            if chosen
            else "; budget not met"
        )
    summary(
        f"filic bench policy: {args.preset} {auto['params']} params, {auto['backend']} p50 {auto['p50_ms']} ms "
        f"p95 {auto['p95_ms']} ms; fastest {best['setting']} p95 {best['p95_ms']} ms{tail} -> {out / 'metrics.json'}"
    )
    return 0


def _search(
    cfg: FilicConfig, results: list[dict[str, Any]], cores: int, args: argparse.Namespace, cache: Path
) -> dict[str, Any]:
    """Ordered steps from the torch fp32 baseline to a tick under budget, with what each step bought."""
    size = cfg.image_size

    def pick(backend: str, precision: str, threads: int, compiled: bool = False) -> dict[str, Any] | None:
        key = (backend, precision, threads, compiled)
        return next((r for r in results if (r["backend"], r["precision"], r["threads"], r["compiled"]) == key), None)

    steps: list[dict[str, Any]] = []

    def add(what: str, r: dict[str, Any] | None) -> None:
        if r is None:
            return
        prev = steps[-1]["p95_ms"] if steps else None
        steps.append({"step": what, **r, "bought_p95_ms": None if prev is None else round(prev - r["p95_ms"], 2)})

    add("baseline: torch fp32, 1 thread", pick("torch", "fp32", 1))
    add(f"threads 1 -> {cores}", pick("torch", "fp32", cores))
    add("ONNX Runtime fp32", pick("onnx", "fp32", cores))
    add("torch.compile (freezing) fp32", pick("torch", "fp32", cores, True))
    eager_reduced = [r for r in (pick("onnx", "int8", cores), pick("torch", "bf16", cores)) if r is not None]
    if eager_reduced:
        first = min(eager_reduced, key=lambda r: r["p95_ms"])
        add(f"reduced precision: {first['backend']} {first['precision']}", first)
    add("bf16 + torch.compile (freezing)", pick("torch", "bf16", cores, True))
    best = min(results, key=lambda r: r["p95_ms"])
    others = [r for r in results if r is not best and r["precision"] != "fp32"]
    resolutions = [(h, w) for h, w in ((180, 240), (120, 160), (96, 128)) if h * w < size[0] * size[1]]
    chosen = best if best["p95_ms"] < BUDGET_MS else None
    tried: list[dict[str, Any]] = []
    combos = [(best["backend"], best["precision"], best["compiled"])]
    combos += [(o["backend"], o["precision"], o["compiled"]) for o in others if o["backend"] != best["backend"]][:1]
    for h, w in resolutions:
        if chosen is not None:
            break
        here = measure_all(cfg, [Setting(b, p, cores, (h, w), c) for b, p, c in combos], size, args, cache)
        tried += here
        best_here = min(here, key=lambda r: r["p95_ms"])
        add(f"resolution {size[0]}x{size[1]} -> {h}x{w} ({best_here['setting']})", best_here)
        if best_here["p95_ms"] < BUDGET_MS:
            chosen = best_here
    return {"budget_ms": BUDGET_MS, "steps": steps, "also_tried": tried, "under_budget": chosen}


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"
