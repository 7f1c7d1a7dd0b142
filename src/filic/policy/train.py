"""``filic train``: train a FILIC policy on a LeRobotDataset v3.0 (also under ``torchrun``, DDP).

Writes (rank 0 only): RUN/log.jsonl (one JSON line per logged step and per validation), RUN/loss.png,
RUN/checkpoints/step_XXXXXX/{model.safetensors, config.json, optimizer.safetensors, train_state.json},
RUN/checkpoints/last and RUN/metrics.json. ``--resume`` continues from the last checkpoint and reproduces the
uninterrupted run: batches are a pure function of (seed, step), and the RNG is re-seeded from (seed, step,
rank) before every step, so no generator state has to be saved.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import logging
import math
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader

from filic.data.collection import (
    camera_supersample_of,
    collection_path,
    load_collection,
    wrist_fovy_of,
)
from filic.data.lerobot import LeRobotDataset
from filic.data.protocol import LoopProtocol
from filic.errors import FilicError
from filic.outputs import prepare_out, progress, summary, write_metrics
from filic.policy import checkpoint as ckpt
from filic.policy.augment import random_blur, random_shift
from filic.policy.configuration_filic import PRESETS, VARIANT_CUE_KEYS, FilicConfig, make_config
from filic.policy.dataset import ChunkDataset, StepBatchSampler, check_features, config_for_dataset, split_episodes
from filic.policy.distributed import DistContext
from filic.policy.ema import WeightEMA
from filic.policy.modeling_filic import FilicModel, FilicOutput, count_parameters
from filic.settings import parse_set, parse_size

log = logging.getLogger(__name__)
LOSS_WINDOW = 20  # final_train_loss = mean of the last LOSS_WINDOW step losses
MOTION_STD_MIN_M = 1e-4  # the motion normaliser's std floor (m)
PRECISIONS = ("auto", "fp32", "bf16")  # --precision: the forward pass's arithmetic in training


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="filic train", description="Train a FILIC policy (ACT + contact-cue fusion).")
    p.add_argument("--dataset", required=True, help="LeRobotDataset v3.0 folder")
    p.add_argument("--variant", choices=sorted(VARIANT_CUE_KEYS), default=None, help="default pos_ef")
    p.add_argument("--preset", choices=PRESETS, default=None, help="default cpu")
    p.add_argument("--out", required=True, help="run folder RUN")
    p.add_argument("--steps", type=int, default=None, help="total optimiser steps (default: the preset's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=None, help="global batch, split over processes")
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--resume", action="store_true", help="continue RUN from its last checkpoint")
    p.add_argument("--val-every", type=int, default=500, help="steps between validations (0: only at the end)")
    p.add_argument("--val-batches", type=int, default=8, help="batches per validation")
    p.add_argument("--val-fraction", type=float, default=0.1, help="episodes held out")
    p.add_argument("--save-every", type=int, default=1000, help="steps between checkpoints (and at the end)")
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--num-workers", type=int, default=0)
    p.add_argument("--cue-indices", default=None, help="channels of the cue to keep, e.g. 0,1,2 (force only)")
    p.add_argument("--image-size", default=None, help="HxW override, e.g. 96x128")
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--precision", choices=PRECISIONS, default="auto",
                   help="the forward pass's arithmetic: fp32, or bf16 autocast (the loss, the optimiser and the "
                        "weights stay fp32); auto: bf16 on a CUDA GPU that supports it (with TF32 for what stays "
                        "fp32), fp32 on the CPU, so CPU runs reproduce bit for bit")
    p.add_argument("--threads", type=int, default=None,
                   help="torch CPU threads per process (default: torch's own, all cores); the trained weights "
                        "depend on it in the last bits, so a run is reproduced with the same count")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=JSON",
        help="override any policy config field, e.g. --set hidden_dim=64 --set dropout=0.0 (repeatable)",
    )
    return p


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if args.batch_size is not None:
        out["batch_size"] = args.batch_size
    if args.lr is not None:
        out["lr"] = args.lr
    if args.cue_indices:
        try:
            out["cue_indices"] = tuple(int(v) for v in args.cue_indices.split(","))
        except ValueError as exc:
            raise FilicError(f"--cue-indices must be comma-separated integers, got {args.cue_indices!r}") from exc
    if args.image_size:
        out["image_size"] = parse_size(args.image_size, "--image-size")
    out.update(parse_set(args.set))
    return out


def _set_stats(model: FilicModel, ds: LeRobotDataset, train_set: ChunkDataset) -> None:
    """Normalisation statistics of a new model: the dataset's (meta/stats.json) for state and cue; for the
    actions the dataset's, or with ``relative_actions`` those of the offsets a_t+i - s_t over the training split;
    the motion's (``motion_ticks``) over the training split."""
    cfg = model.config
    stats = ds.stats
    if cfg.relative_actions:
        model.action_norm.set_stats(train_set.relative_action_stats(), cfg.std_min, None, "relative actions")
    if model.motion_norm is not None:  # displacements of millimetres: a floor of 0.1 mm, not std_min
        model.motion_norm.set_stats(train_set.motion_stats(), MOTION_STD_MIN_M, None, "motion")
    for key, norm, idx in (
        (cfg.state_key, model.state_norm, None),
        (None if cfg.relative_actions else cfg.action_key, model.action_norm, None),
        (cfg.cue_key, model.cue_norm, cfg.cue_indices),
    ):
        if key is None or norm is None:
            continue
        if key not in stats:
            raise FilicError(f"dataset has no statistics for {key} (meta/stats.json)")
        norm.set_stats(stats[key], cfg.std_min, idx, key)


def _check_resume_args(args: argparse.Namespace, cfg: FilicConfig) -> None:
    pairs = [("--variant", args.variant, cfg.variant), ("--preset", args.preset, cfg.preset)]
    pairs += [(f"--{k.replace('_', '-')}", v, getattr(cfg, k)) for k, v in _overrides(args).items()]
    for flag, given, stored in pairs:
        if given is not None and given != stored:
            raise FilicError(f"--resume uses the checkpoint's settings: {flag} {given} differs from {stored}")


def _step_seed(seed: int, step: int, rank: int) -> int:
    return (seed * 1_000_003 + step * 131 + rank) % (2**62)


def resolve_precision(precision: str, device: torch.device) -> str:
    """``fp32`` or ``bf16`` for ``--precision`` on ``device`` (auto: bf16 on a CUDA GPU with bf16, else fp32)."""
    if precision not in PRECISIONS:
        raise FilicError(f"--precision must be one of {', '.join(PRECISIONS)}, not {precision!r}")
    if precision == "auto":
        return "bf16" if device.type == "cuda" and torch.cuda.is_bf16_supported() else "fp32"
    if precision == "bf16" and device.type == "cuda" and not torch.cuda.is_bf16_supported():
        raise FilicError(f"--precision bf16: {torch.cuda.get_device_name(device)} has no bfloat16; use fp32")
    return precision


def autocast(precision: str, device: torch.device) -> contextlib.AbstractContextManager[Any]:
    """The forward pass's context for a resolved precision: bf16 autocast, or nothing for fp32."""
    if precision == "bf16":
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def _fp32(out: FilicOutput) -> FilicOutput:
    """A forward output in float32, so that the loss is summed in fp32 whatever the forward's precision."""
    return FilicOutput(
        out.actions.float(),
        None if out.mu is None else out.mu.float(),
        None if out.logvar is None else out.logvar.float(),
    )


def _to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in batch.items()}


@torch.no_grad()
def evaluate(model: FilicModel, loader: Iterator[dict[str, torch.Tensor]], device: torch.device) -> dict[str, float]:
    """Validation: loss as in training (eval mode, z = posterior mean) and the L1 at inference (z = 0)."""
    was_training = model.training
    model.eval()
    sums = {"val_loss": 0.0, "val_l1": 0.0, "val_kl": 0.0, "val_l1_z0": 0.0}
    n = 0
    from filic.policy.modeling_filic import masked_l1

    for batch in loader:
        batch = _to_device(batch, device)
        losses = model.compute_loss(batch)
        pred = model(batch, use_posterior=False).actions
        l1_z0 = masked_l1(pred, model.normalize_actions(batch["action"], batch), batch["action_is_pad"])
        b = batch["state"].shape[0]
        for k, v in (("val_loss", losses["loss"]), ("val_l1", losses["l1"]), ("val_kl", losses["kl"])):
            sums[k] += float(v) * b
        sums["val_l1_z0"] += float(l1_z0) * b
        n += b
    model.train(was_training)
    return {k: v / max(n, 1) for k, v in sums.items()}


def _val_loader(val: ChunkDataset | None, cfg: FilicConfig, batches: int, seed: int, workers: int) -> DataLoader | None:
    if val is None or len(val) == 0 or batches <= 0:
        return None
    order = np.random.default_rng([seed, 7]).permutation(len(val))[: batches * cfg.batch_size]
    subset = torch.utils.data.Subset(val, [int(i) for i in order])
    return DataLoader(subset, batch_size=cfg.batch_size, shuffle=False, num_workers=workers)


def _append_log(path: Path, record: dict[str, Any]) -> None:
    with open(path, "a") as handle:
        handle.write(json.dumps(record) + "\n")


def _truncate_log(path: Path, step: int, log_every: int) -> None:
    """Drop log lines after ``step`` (written after the checkpoint a resume starts from) and the end-of-run
    training line at ``step`` when it is off the ``log_every`` grid (its window continues in this run)."""
    if not path.is_file():
        return

    def keep_row(row: dict[str, Any]) -> bool:
        s = int(row.get("step", 0))
        return s < step or (s == step and ("loss" not in row or s % log_every == 0))

    keep = [line for line in path.read_text().splitlines() if line.strip() and keep_row(json.loads(line))]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(line + "\n" for line in keep))
    os.replace(tmp, path)


def plot_losses(log_path: Path, out_png: Path, title: str) -> None:
    """Train loss (and L1) per logged step, validation points; log y-axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = (
        [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()] if log_path.is_file() else []
    )
    train = [r for r in rows if "loss" in r]
    val = [r for r in rows if "val_loss" in r]
    fig, ax = plt.subplots(figsize=(7, 4))
    if train:
        ax.plot([r["step"] for r in train], [r["loss"] for r in train], label="train loss (L1 + beta KL)")
        ax.plot([r["step"] for r in train], [r["l1"] for r in train], label="train L1", alpha=0.7)
    if val:
        ax.plot([r["step"] for r in val], [r["val_loss"] for r in val], "o-", label="val loss")
        ax.plot([r["step"] for r in val], [r["val_l1_z0"] for r in val], "s--", label="val L1 (z = 0)")
    if train or val:
        ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss (normalised action units)")
    ax.set_title(title)
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    tmp = out_png.with_name(out_png.name + ".tmp")
    fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    os.replace(tmp, out_png)


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    ctx = DistContext.from_env(args.device)
    try:
        return _train(args, ctx)
    finally:
        ctx.close()


def _train(args: argparse.Namespace, ctx: DistContext) -> int:
    logging.basicConfig(level=logging.INFO if ctx.is_main else logging.WARNING, format="%(message)s")
    if ctx.world > 1 and ctx.device.type == "cpu" and "OMP_NUM_THREADS" not in os.environ:
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // ctx.world))
    if args.threads is not None:
        if args.threads < 1:
            raise FilicError(f"--threads must be at least 1, got {args.threads}")
        torch.set_num_threads(args.threads)
    run = Path(args.out)
    overrides = _overrides(args)  # bad values refused before the dataset is read
    ds = LeRobotDataset.open(args.dataset)
    state: dict[str, Any] = {}
    if args.resume:
        step_dir = ckpt.resolve(run)
        cfg = ckpt.load_config(step_dir)
        _check_resume_args(args, cfg)
        model = ckpt.load_model(step_dir).train()
        served = ckpt.load_train_weights(step_dir, model)
        state = ckpt.load_train_state(step_dir)
        check_features(cfg, ds.features)
        seed = int(state.get("seed", args.seed))
    else:
        if (run / "checkpoints" / ckpt.LAST).exists():
            raise FilicError(f"{run} already holds a training run; pass --resume or choose another --out")
        base = make_config(args.preset or "cpu", args.variant or "pos_ef", **overrides)
        cfg = config_for_dataset(base, ds.features, ds.camera_keys)
        # a FILIC recording's simulation settings, so that `filic eval` renders, runs the loop and draws its trials
        # the same way (other datasets add nothing): the record read once
        record = load_collection(ds.root) if collection_path(ds.root).exists() else None
        if record is not None:
            extra = {"camera_supersample": camera_supersample_of(record), "wrist_fovy_deg": wrist_fovy_of(record),
                     **LoopProtocol.of(record).to_record()}
            cfg = dataclasses.replace(cfg, extra={**cfg.extra, **extra})
        seed = args.seed
        torch.manual_seed(seed)
        model = FilicModel(cfg)
        cfg = model.config
        served = None
    steps = args.steps if args.steps is not None else cfg.steps
    if steps < 1 or args.log_every < 1:
        raise FilicError("--steps and --log-every must be positive")
    start = int(state.get("step", 0))
    train_eps = state.get("train_episodes")
    val_eps = state.get("val_episodes")
    if train_eps is None or val_eps is None:
        train_eps, val_eps = split_episodes(ds.num_episodes, args.val_fraction, seed)
    if max([*train_eps, *val_eps]) >= ds.num_episodes:
        raise FilicError("the dataset has fewer episodes than the checkpoint's split; resume on the same dataset")
    cache = run / "cache"
    train_set = ChunkDataset(ds, train_eps, cfg, cache)
    if not args.resume:
        _set_stats(model, ds, train_set)
    val_set = ChunkDataset(ds, val_eps, cfg, cache) if val_eps else None

    if ctx.is_main:
        prepare_out(run)
        weights = (
            "ImageNet weights + frozen BN"
            if cfg.backbone_weights == "imagenet"
            else f"random init + {'GroupNorm' if cfg.backbone_norm == 'group_norm' else 'frozen BN'}"
            " (no ImageNet weights in the torch hub cache; nothing is downloaded)"
        )
        log.info(
            "filic train: %s/%s, %d params, backbone %s, %d train / %d val episodes, %d process(es) on %s",
            cfg.preset,
            cfg.variant,
            count_parameters(model),
            weights,
            len(train_eps),
            len(val_eps),
            ctx.world,
            ctx.device,
        )
        if args.resume:
            _truncate_log(run / "log.jsonl", start, int(state.get("log_every", args.log_every)))
        train_set.frames()  # decode / resize the camera caches once, before the other ranks read them
    ctx.barrier()

    model.to(ctx.device)
    precision = resolve_precision(args.precision, ctx.device)
    if ctx.device.type == "cuda":  # what stays fp32 (or all of it with --precision fp32) may use TF32 tensor cores
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    core = model
    ema = WeightEMA(model, cfg.ema_decay, updates=start) if cfg.ema_decay > 0 else None
    if ema is not None and served is not None:
        ema.load({k: v.to(ctx.device) for k, v in served.items()})
    net: torch.nn.Module = (
        DistributedDataParallel(model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)
        if ctx.world > 1
        else model
    )
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=ctx.device.type in ("cpu", "cuda")
    )
    if args.resume:
        ckpt.load_optimizer(ckpt.resolve(run), optimizer)

    sampler = StepBatchSampler(len(train_set), cfg.batch_size, seed, start, steps, ctx.rank, ctx.world)
    loader = DataLoader(
        train_set, batch_sampler=sampler, num_workers=args.num_workers, pin_memory=ctx.device.type == "cuda"
    )
    val_loader = _val_loader(val_set, cfg, args.val_batches, seed, args.num_workers)
    recent: list[float] = list(state.get("recent_losses", []))
    log_every = int(state.get("log_every", args.log_every))
    train_state: dict[str, Any] = {
        "seed": seed,
        "train_episodes": train_eps,
        "val_episodes": val_eps,
        "dataset": str(Path(args.dataset)),
        "log_every": log_every,
    }
    total_before = float(state.get("train_seconds", 0.0))
    last_val: dict[str, float] = dict(state.get("last_val", {}))
    window: list[torch.Tensor] = [torch.tensor(v) for v in state.get("log_window", [])]
    t0 = time.perf_counter()
    batches = iter(loader)
    for step in progress(range(start, steps), desc="train", total=steps - start):
        batch = _to_device(next(batches), ctx.device)
        torch.manual_seed(_step_seed(seed, step, ctx.rank))
        batch["images"] = random_blur(random_shift(batch["images"], cfg.image_shift_px), cfg.image_blur_sigma_px)
        with autocast(precision, ctx.device):
            out = net(batch, use_posterior=True)
        losses = core.loss(_fp32(out), batch)
        optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        if cfg.grad_clip_norm:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip_norm)
        optimizer.step()
        if ema is not None:
            ema.update(model)
        values = ctx.mean(torch.stack([losses["loss"].detach(), losses["l1"].detach(), losses["kl"].detach()]))
        if not math.isfinite(float(values[0])):
            raise FilicError(f"training diverged at step {step + 1} (loss is {float(values[0])}); lower --lr")
        recent = [*recent, float(values[0])][-LOSS_WINDOW:]
        window.append(values)
        done = step + 1
        if ctx.is_main and (done % log_every == 0 or done == steps):
            mean = torch.stack(window).mean(0)
            elapsed = time.perf_counter() - t0
            _append_log(
                run / "log.jsonl",
                {
                    "step": done,
                    "loss": float(mean[0]),
                    "l1": float(mean[1]),
                    "kl": float(mean[2]),
                    "lr": cfg.lr,
                    "elapsed_s": round(total_before + elapsed, 3),
                    "samples_per_s": round((done - start) * cfg.batch_size / max(elapsed, 1e-9), 2),
                },
            )
        if done % log_every == 0:
            window = []
        if args.val_every and done % args.val_every == 0 and done != steps:
            last_val = _validate(ctx, core, val_loader, run, done, ema)
        if done % args.save_every == 0 and done != steps:
            train_state["log_window"] = [w.tolist() for w in window]
            _save(
                ctx, run, done, core, optimizer, train_state, recent, total_before + time.perf_counter() - t0, last_val,
                ema,
            )
    seconds = time.perf_counter() - t0
    done = steps if steps > start else start
    if steps > start:
        last_val = _validate(ctx, core, val_loader, run, done, ema)
        train_state["log_window"] = [w.tolist() for w in window]
        path = _save(ctx, run, done, core, optimizer, train_state, recent, total_before + seconds, last_val, ema)
    else:
        path = ckpt.resolve(run)
    if not ctx.is_main:
        return 0
    plot_losses(run / "log.jsonl", run / "loss.png", f"FILIC {cfg.preset}/{cfg.variant}")
    trained = max(0, steps - start)
    metrics = {
        "variant": cfg.variant,
        "preset": cfg.preset,
        "steps": done,
        "final_train_loss": float(np.mean(recent)) if recent else None,
        "final_val_loss": last_val.get("val_loss"),
        "final_val_l1_z0": last_val.get("val_l1_z0"),
        "seconds": round(seconds, 3),
        "total_train_seconds": round(total_before + seconds, 3),
        "samples_per_s": round(trained * cfg.batch_size / seconds, 3) if trained and seconds > 0 else None,
        "params": count_parameters(core),
        "batch_size": cfg.batch_size,
        "lr": cfg.lr,
        "ema_decay": cfg.ema_decay,
        "world_size": ctx.world,
        "torch_threads": torch.get_num_threads(),
        # the CPU kernels' instruction set (AVX2, AVX512, ...): kernels of another width sum in another order, so
        # runs of one seed on machines with different ones can part in the last bits and then in their weights
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "device": str(ctx.device),
        "precision": precision,
        "backbone_weights": cfg.backbone_weights,
        "backbone_norm": cfg.backbone_norm,
        "image_size": list(cfg.image_size),
        "train_episodes": len(train_eps),
        "val_episodes": len(val_eps),
        "resumed_from_step": start if args.resume else None,
        "checkpoint": str(path),
    }
    write_metrics(run, metrics)
    val = metrics["final_val_loss"]
    summary(
        f"filic train: {cfg.preset}/{cfg.variant} {done} steps, train loss {metrics['final_train_loss']:.4f}, "
        f"val loss {'n/a' if val is None else f'{val:.4f}'}, {seconds:.1f} s -> {path}"
    )
    return 0


def _validate(
    ctx: DistContext, core: FilicModel, loader: DataLoader | None, run: Path, step: int, ema: WeightEMA | None
) -> dict[str, float]:
    """Validation of the weights a checkpoint serves (the EMA weights when there is an EMA)."""
    result: dict[str, float] = {}
    if ctx.is_main and loader is not None:
        with ema.applied(core) if ema is not None else contextlib.nullcontext():
            result = evaluate(core, iter(loader), ctx.device)
        _append_log(run / "log.jsonl", {"step": step, **result})
    ctx.barrier()
    return result


def _save(
    ctx: DistContext,
    run: Path,
    step: int,
    core: FilicModel,
    optimizer: torch.optim.Optimizer,
    train_state: dict[str, Any],
    recent: list[float],
    seconds: float,
    last_val: dict[str, float],
    ema: WeightEMA | None,
) -> Path:
    path = run / "checkpoints" / ckpt.step_name(step)
    if ctx.is_main:
        extra = {**train_state, "recent_losses": recent, "train_seconds": round(seconds, 3), "last_val": last_val}
        served = ema.state_dict(core) if ema is not None else None
        path = ckpt.save_checkpoint(run, step, core, optimizer, extra, served)
    ctx.barrier()
    return path
