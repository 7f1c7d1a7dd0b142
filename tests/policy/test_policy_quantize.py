"""int8 Transformer (``filic.policy.quantize``): same answers as float within int8 error, every layer replaced."""

from __future__ import annotations

import pytest
import torch
from policy_fixtures import TINY
from torch import nn

from filic.errors import FilicError
from filic.policy.configuration_filic import make_config
from filic.policy.inference import FilicPolicy
from filic.policy.modeling_filic import FilicModel
from filic.policy.quantize import Int8Attention, Int8Linear, quantize_transformer


def _tiny_model() -> FilicModel:
    torch.manual_seed(0)
    model = FilicModel(make_config("cpu", "pos_ef", backbone_weights="none", **TINY), load_pretrained=False)
    model.action_norm.std.fill_(0.05)
    return model.eval()


def _batch() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    h, w = TINY["image_size"]
    return {"images": torch.randint(0, 256, (1, 2, 3, h, w), generator=g, dtype=torch.uint8),
            "state": torch.randn(1, 3, generator=g), "cue": torch.randn(1, 6, generator=g)}


def test_int8_attention_matches_multihead_attention_with_a_padding_mask() -> None:
    torch.manual_seed(0)
    mha = nn.MultiheadAttention(64, 4, batch_first=True).eval()
    q, k, v = torch.randn(2, 5, 64), torch.randn(2, 9, 64), torch.randn(2, 9, 64)
    pad = torch.zeros(2, 9, dtype=torch.bool)
    pad[1, 6:] = True  # the second sequence has 6 valid keys
    with torch.inference_mode():
        ref = mha(q, k, v, key_padding_mask=pad, need_weights=False)[0]
        out, weights = Int8Attention(mha)(q, k, v, key_padding_mask=pad)
    assert weights is None
    assert (out - ref).abs().max() < 0.03 * ref.abs().max()
    with torch.inference_mode():  # the mask matters: without it the second sequence changes
        unmasked = Int8Attention(mha)(q, k, v)[0]
    assert (unmasked[1] - ref[1]).abs().max() > 0.05 * ref.abs().max()


def test_int8_linear_keeps_the_input_dtype() -> None:
    lin = nn.Linear(32, 16)
    x = torch.randn(3, 32)
    with torch.inference_mode():
        y = Int8Linear(lin)(x.bfloat16())
        assert y.dtype == torch.bfloat16
        assert (y.float() - lin(x)).abs().max() < 0.05


def test_quantize_transformer_replaces_every_encoder_and_decoder_layer() -> None:
    model = _tiny_model()
    assert quantize_transformer(model) > 0
    for part in (model.encoder, model.decoder):
        kinds = {type(m) for m in part.modules()}
        assert nn.MultiheadAttention not in kinds and nn.Linear not in kinds
        assert Int8Linear in kinds and Int8Attention in kinds
    assert any(isinstance(m, nn.MultiheadAttention) for m in model.vae_encoder.modules())  # training-only part


def test_int8_policy_is_close_to_fp32_and_cpu_only() -> None:
    batch = _batch()
    with torch.inference_mode():
        ref = _tiny_model().predict(batch)
    int8 = FilicPolicy(_tiny_model(), backend="torch", precision="int8", ensemble=False)
    assert int8.precision == "int8"
    with torch.inference_mode():
        out = int8.model.predict(batch)
    err = float((out.float() - ref).abs().max()) / 0.05
    assert 0 < err < 0.1  # in action std: close, and not the float model by mistake
    with pytest.raises(FilicError, match="CPU only"):
        FilicPolicy(_tiny_model(), backend="torch", precision="int8", device="cuda")
