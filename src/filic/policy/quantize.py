"""int8 Transformer for CPU inference: the encoder's and decoder's linear layers (attention projections and
feed-forward) as int8 matrix products with per-output-channel int8 weights and activations quantised on the fly
(PyTorch's dynamic quantisation, oneDNN / fbgemm kernels: VNNI / AMX on x86).

Why: at batch 1 the paper-size Transformer streams 55 M weights per tick through 25-163 tokens; in bfloat16 that
is 110 MB a tick, and the decoder's 25-token products wait on memory, not on arithmetic. int8 halves the bytes.
The convolutions (ResNet18 trunks, compute-bound) stay bfloat16; normalisers and the action head stay float32.

The quantised products are opaque to ``torch.compile`` (their packed weights are TorchScript objects), so each
runs eagerly between compiled pieces (``torch.compiler.disable``). PyTorch has deprecated these quantised tensor
types in favour of ``torchao``; they still work in torch 2.15 (the deprecation warning is silenced here, once,
while the weights are quantised) and ``precision="bf16"`` does not use them.
"""

from __future__ import annotations

import warnings

import torch
import torch.nn.functional as F
from torch import nn
from torch.ao.nn.quantized.dynamic import Linear as DynamicInt8Linear
from torch.ao.quantization import per_channel_dynamic_qconfig

from filic.errors import FilicError


def quantized_engine() -> str:
    """The int8 kernel library to use here: oneDNN where PyTorch has it (x86), else fbgemm / qnnpack."""
    engines = torch.backends.quantized.supported_engines
    for name in ("onednn", "fbgemm", "qnnpack"):
        if name in engines:
            return name
    raise FilicError("this PyTorch build has no int8 kernels (no onednn, fbgemm or qnnpack engine)")


class Int8Linear(nn.Module):
    """``nn.Linear`` as an int8 product: y = x W^T + b with W int8 per output channel, x quantised per call."""

    def __init__(self, linear: nn.Linear) -> None:
        super().__init__()
        ref = nn.Linear(linear.in_features, linear.out_features, bias=linear.bias is not None)
        ref.weight.data.copy_(linear.weight.detach().float())
        if linear.bias is not None:
            ref.bias.data.copy_(linear.bias.detach().float())
        ref.qconfig = per_channel_dynamic_qconfig
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*quantized tensor creation functions.*deprecated")
            self.q = DynamicInt8Linear.from_float(ref)
        self.in_features, self.out_features = linear.in_features, linear.out_features

    @torch.compiler.disable
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.q(x.float()).to(x.dtype)


class Int8Attention(nn.Module):
    """Drop-in for a batch-first ``nn.MultiheadAttention`` at inference (``need_weights=False``), its four
    projections int8; returns ``(output, None)`` like the original."""

    def __init__(self, mha: nn.MultiheadAttention) -> None:
        super().__init__()
        if not mha.batch_first or mha.in_proj_weight is None:
            raise FilicError("int8 attention needs a batch-first nn.MultiheadAttention with a packed in_proj")
        d = mha.embed_dim
        self.heads = mha.num_heads
        w, b = mha.in_proj_weight.detach(), mha.in_proj_bias
        projections = []
        for i in range(3):
            lin = nn.Linear(d, d, bias=b is not None)
            lin.weight.data.copy_(w[i * d : (i + 1) * d].float())
            if b is not None:
                lin.bias.data.copy_(b.detach()[i * d : (i + 1) * d].float())
            projections.append(Int8Linear(lin))
        self.q_proj, self.k_proj, self.v_proj = projections
        self.out_proj = Int8Linear(mha.out_proj)

    def forward(
        self,
        query: torch.Tensor,
        key: torch.Tensor,
        value: torch.Tensor,
        key_padding_mask: torch.Tensor | None = None,
        need_weights: bool = False,
    ) -> tuple[torch.Tensor, None]:
        b, lq, d = query.shape
        h = self.heads

        def heads(x: torch.Tensor) -> torch.Tensor:
            return x.reshape(b, -1, h, d // h).transpose(1, 2)

        q, k, v = heads(self.q_proj(query)), heads(self.k_proj(key)), heads(self.v_proj(value))
        mask = None if key_padding_mask is None else ~key_padding_mask[:, None, None, :]
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.out_proj(out.transpose(1, 2).reshape(b, lq, d)), None


def quantize_transformer(model: nn.Module) -> int:
    """Replace, in place, every ``nn.MultiheadAttention`` and ``nn.Linear`` of ``model.encoder`` and
    ``model.decoder`` by its int8 version. Sets PyTorch's quantised engine. Returns the number of int8 weights."""
    torch.backends.quantized.engine = quantized_engine()
    count = 0
    for part in (model.encoder, model.decoder):
        for parent in list(part.modules()):
            if isinstance(parent, nn.MultiheadAttention):  # replaced whole, out_proj included
                continue
            for name, child in list(parent.named_children()):
                if isinstance(child, nn.MultiheadAttention):
                    setattr(parent, name, Int8Attention(child))
                    count += 4 * child.embed_dim * child.embed_dim
                elif isinstance(child, nn.Linear):
                    setattr(parent, name, Int8Linear(child))
                    count += child.in_features * child.out_features
    return count
