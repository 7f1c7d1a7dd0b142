"""ONNX export of the inference graph (no CVAE encoder) and optional int8 dynamic quantisation.

Graph inputs: ``images`` uint8 (B, n, 3, H, W) at the policy's size, ``state`` float32 (B, S) raw, for the
cue variants ``cue`` float32 (B, C) raw, with ``motion_ticks`` ``motion`` float32 (B, S) (m), with
``episode_time`` ``time`` float32 (B, 1) (s), and ``latent`` float32 (B, latent_dim), the CVAE's z (zeros for
ACT's inference). Output:
``actions`` float32 (B, k, A), de-normalised (EE target position in m for the peg task). Normalisation is
inside the graph, so a runtime only stacks camera frames.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import warnings
from pathlib import Path

import torch
from torch import nn

from filic.errors import FilicError
from filic.outputs import write_json
from filic.policy.modeling_filic import FilicModel

log = logging.getLogger(__name__)
OPSET = 17
GRAPH_VERSION = 2  # part of the cache fingerprint: 2 added the ``latent`` input


class InferenceGraph(nn.Module):
    """Positional-argument wrapper of :meth:`FilicModel.predict` for tracing."""

    def __init__(self, model: FilicModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, images: torch.Tensor, state: torch.Tensor, *rest: torch.Tensor) -> torch.Tensor:
        """``rest``: the further inputs in ``input_names`` order (cue, motion, time where it reads them; latent)."""
        batch = {"images": images, "state": state, **dict(zip(input_names(self.model)[2:], rest, strict=True))}
        out = self.model(batch, use_posterior=False).actions
        return self.model.denormalize_actions(out, batch)


def example_inputs(model: FilicModel, batch: int = 1) -> tuple[torch.Tensor, ...]:
    cfg = model.config
    h, w = cfg.image_size
    images = torch.zeros(batch, len(cfg.camera_keys), 3, h, w, dtype=torch.uint8)
    state = torch.zeros(batch, cfg.state_dim)
    cue = (torch.zeros(batch, cfg.cue_dim),) if model.has_cue else ()
    motion = (torch.zeros(batch, cfg.state_dim),) if model.motion_proj is not None else ()
    time = (torch.zeros(batch, 1),) if model.time_proj is not None else ()
    return images, state, *cue, *motion, *time, torch.zeros(batch, cfg.latent_dim)


def input_names(model: FilicModel) -> list[str]:
    """The graph's inputs in order: images, state, then cue, motion and time where the model reads them, latent."""
    cue = ["cue"] if model.has_cue else []
    motion = ["motion"] if model.motion_proj is not None else []
    return ["images", "state", *cue, *motion, *(["time"] if model.time_proj is not None else []), "latent"]


def export_onnx(model: FilicModel, path: str | os.PathLike[str]) -> Path:
    """Trace the inference graph to ONNX (legacy TorchScript exporter: no onnxscript needed); atomic write."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(target.name + ".tmp")
    graph = InferenceGraph(model).eval()
    names = input_names(model)
    dynamic = {name: {0: "batch"} for name in names} | {"actions": {0: "batch"}}
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph,
            example_inputs(model),
            str(tmp),
            input_names=names,
            output_names=["actions"],
            dynamic_axes=dynamic,
            opset_version=OPSET,
            dynamo=False,
        )
    os.replace(tmp, target)
    return target


def quantize_onnx(src: Path, dst: Path) -> Path:
    """Dynamic int8 quantisation of the MatMul/Gemm weights (activations quantised on the fly)."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    tmp = dst.with_name(dst.name + ".tmp.onnx")
    quantize_dynamic(str(src), str(tmp), op_types_to_quantize=["MatMul", "Gemm"], weight_type=QuantType.QInt8)
    os.replace(tmp, dst)
    return dst


def _fingerprint(model: FilicModel) -> str:
    h = hashlib.sha256(f"graph {GRAPH_VERSION}".encode() + model.config.to_json().encode())
    for name, tensor in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes()[:4096])
        h.update(str(tuple(tensor.shape)).encode())
    return h.hexdigest()[:24]


def cached_onnx(model: FilicModel, folder: Path | None, quantize: bool = False) -> Path:
    """The model's ONNX file under ``folder/onnx`` (re-exported when the weights or config change), or in a
    temporary folder when ``folder`` is None or not writable."""
    stamp = _fingerprint(model)
    suffix = "int8" if quantize else "fp32"
    base = folder / "onnx" if folder is not None else None
    if base is not None:
        try:
            base.mkdir(parents=True, exist_ok=True)
            probe = base / ".write_test"
            probe.write_text("")
            probe.unlink()
        except OSError:
            base = None
    if base is None:
        base = Path(tempfile.gettempdir()) / f"filic_onnx_{stamp}"
        base.mkdir(parents=True, exist_ok=True)
    path = base / f"model_{suffix}.onnx"
    stamp_file = base / f"model_{suffix}.json"
    if path.is_file() and stamp_file.is_file() and stamp in stamp_file.read_text():
        return path
    try:
        fp32 = base / "model_fp32.onnx"
        fp32_stamp = base / "model_fp32.json"
        if not (fp32.is_file() and fp32_stamp.is_file() and stamp in fp32_stamp.read_text()):
            export_onnx(model, fp32)
            write_json(fp32_stamp, {"fingerprint": stamp})
        if quantize:
            quantize_onnx(fp32, path)
            write_json(stamp_file, {"fingerprint": stamp})
    except (RuntimeError, OSError, ValueError) as exc:
        raise FilicError(f"ONNX export failed: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from exc
    return path
