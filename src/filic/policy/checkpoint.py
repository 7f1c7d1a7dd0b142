"""Checkpoints: ``RUN/checkpoints/step_XXXXXX/{model.safetensors, config.json, optimizer.safetensors,
train_state.json}`` and ``RUN/checkpoints/last`` (a text file naming the newest step folder).

``model.safetensors`` holds the weights inference uses: the exponential moving average when the config has
``ema_decay > 0``, and then the optimiser's own weights go to ``train_weights.safetensors`` for ``--resume``.

No pickle: weights and optimizer tensors are safetensors, everything else JSON. A checkpoint is written into
``step_XXXXXX.tmp`` and renamed, then ``last`` is replaced atomically, so a crash never leaves a half checkpoint
behind the pointer. Every problem a user can cause (missing or truncated file, config not matching the weights,
unknown variant) is a one-line FilicError.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from filic.errors import FilicError
from filic.outputs import write_json
from filic.policy.configuration_filic import FilicConfig
from filic.policy.modeling_filic import FilicModel

MODEL_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
OPTIMIZER_FILE = "optimizer.safetensors"
STATE_FILE = "train_state.json"
TRAIN_WEIGHTS_FILE = "train_weights.safetensors"
LAST = "last"


def step_name(step: int) -> str:
    return f"step_{step:06d}"


def save_checkpoint(
    run: Path,
    step: int,
    model: FilicModel,
    optimizer: torch.optim.Optimizer | None,
    train_state: dict[str, Any],
    served: dict[str, torch.Tensor] | None = None,
) -> Path:
    """Write a complete checkpoint for ``step`` and point ``last`` at it; returns its folder.

    ``served``: the state dict inference should use (the EMA weights) when it is not ``model``'s own; the
    model's own weights are then kept in ``train_weights.safetensors`` for resuming.
    """
    root = Path(run) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / step_name(step)
    tmp = root / (step_name(step) + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    def cpu(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.detach().cpu().contiguous() for k, v in state.items()}

    if served is not None:
        save_file(cpu(model.state_dict()), str(tmp / TRAIN_WEIGHTS_FILE), metadata={"format": "pt"})
    save_file(cpu(served if served is not None else model.state_dict()), str(tmp / MODEL_FILE),
              metadata={"format": "pt"})
    write_json(tmp / CONFIG_FILE, model.config.to_dict())
    if optimizer is not None:
        tensors, meta = _flatten_optimizer(optimizer.state_dict())
        save_file(tensors, str(tmp / OPTIMIZER_FILE), metadata=meta)
    write_json(tmp / STATE_FILE, {"step": step, **train_state})
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    pointer = root / (LAST + ".tmp")
    pointer.write_text(final.name + "\n")
    os.replace(pointer, root / LAST)
    return final


def resolve(path: str | os.PathLike[str]) -> Path:
    """A step folder from a run folder, its ``checkpoints`` folder, or a step folder itself."""
    p = Path(path)
    if (p / MODEL_FILE).is_file() or (p / CONFIG_FILE).is_file():
        return p
    for root in (p / "checkpoints", p):
        pointer = root / LAST
        if pointer.is_file():
            step = root / pointer.read_text().strip()
            if not step.is_dir():
                raise FilicError(f"{pointer} names {step.name}, which does not exist")
            return step
    if not p.exists():
        raise FilicError(f"checkpoint path {p} does not exist")
    raise FilicError(f"{p} holds no checkpoint (expected {MODEL_FILE} or checkpoints/{LAST})")


def load_config(step_dir: Path) -> FilicConfig:
    path = step_dir / CONFIG_FILE
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise FilicError(f"checkpoint {step_dir} has no {CONFIG_FILE}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FilicError(f"{path} is not valid JSON (truncated?)") from exc
    if not isinstance(data, dict):
        raise FilicError(f"{path} is not a JSON object")
    return FilicConfig.from_dict(data)


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise FilicError(f"checkpoint file {path} is missing")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise FilicError(f"checkpoint file {path} is truncated or corrupt ({first})") from exc


def load_model(path: str | os.PathLike[str]) -> FilicModel:
    """The model (weights and normalisation) of a checkpoint, in eval mode."""
    step_dir = resolve(path)
    config = load_config(step_dir)
    state = _load_tensors(step_dir / MODEL_FILE)
    model = FilicModel(config, load_pretrained=False)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = sorted(k for k in set(expected) & set(state) if expected[k].shape != state[k].shape)
    if missing or unexpected or wrong:
        parts = []
        if wrong:
            k = wrong[0]
            parts.append(f"{k} is {list(state[k].shape)} in the weights, {list(expected[k].shape)} by the config")
        if missing:
            parts.append(f"{len(missing)} tensors missing (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (e.g. {unexpected[0]})")
        raise FilicError(f"config of {step_dir} does not match its weights: {'; '.join(parts)}")
    model.load_state_dict(state, strict=True)
    return model.eval()


def load_train_weights(step_dir: Path, model: FilicModel) -> dict[str, torch.Tensor] | None:
    """For resuming: put the optimiser's weights into ``model`` when the checkpoint serves EMA weights.

    Returns the served (EMA) state dict in that case, None when the checkpoint has only one set of weights.
    """
    path = step_dir / TRAIN_WEIGHTS_FILE
    if not path.exists():
        return None
    served = {k: v.clone() for k, v in model.state_dict().items()}
    state = _load_tensors(path)
    if set(state) != set(served):
        raise FilicError(f"{path} does not match the checkpoint's model weights")
    model.load_state_dict(state, strict=True)
    return served


def load_optimizer(step_dir: Path, optimizer: torch.optim.Optimizer) -> None:
    tensors = _load_tensors(step_dir / OPTIMIZER_FILE)
    from safetensors import safe_open

    with safe_open(str(step_dir / OPTIMIZER_FILE), framework="pt") as handle:
        meta = handle.metadata() or {}
    optimizer.load_state_dict(_unflatten_optimizer(tensors, meta))


def load_train_state(step_dir: Path) -> dict[str, Any]:
    path = step_dir / STATE_FILE
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise FilicError(f"checkpoint {step_dir} has no {STATE_FILE}") from exc
    except json.JSONDecodeError as exc:
        raise FilicError(f"{path} is not valid JSON (truncated?)") from exc
    if not isinstance(data, dict) or not isinstance(data.get("step"), int):
        raise FilicError(f"{path} has no integer step")
    return data


def _flatten_optimizer(state: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Optimizer state_dict -> (tensors "state.<param>.<name>", metadata with JSON param groups/scalars)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, Any] = {}
    for idx, entry in state["state"].items():
        for name, value in entry.items():
            key = f"state.{idx}.{name}"
            if isinstance(value, torch.Tensor):
                tensors[key] = value.detach().cpu().contiguous()
            else:
                scalars[key] = value
    meta = {"param_groups": json.dumps(state["param_groups"]), "scalars": json.dumps(scalars)}
    return tensors, meta


def _unflatten_optimizer(tensors: dict[str, torch.Tensor], meta: dict[str, str]) -> dict[str, Any]:
    try:
        groups = json.loads(meta["param_groups"])
        scalars = json.loads(meta.get("scalars", "{}"))
    except (KeyError, json.JSONDecodeError) as exc:
        raise FilicError("optimizer checkpoint lacks its parameter groups") from exc
    for group in groups:
        for name, value in group.items():
            if name == "betas" and isinstance(value, list):  # JSON made the tuple a list
                group[name] = tuple(value)
    state: dict[int, dict[str, Any]] = {}
    for key, value in [*tensors.items(), *scalars.items()]:
        _, idx, name = key.split(".", 2)
        state.setdefault(int(idx), {})[name] = value
    return {"state": state, "param_groups": groups}
