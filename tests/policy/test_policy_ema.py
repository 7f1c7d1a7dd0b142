"""The weight EMA: the update formula with its warm-up, the temporary swap, and what checkpoints serve."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file
from tests.policy.policy_fixtures import tiny_set_args

from filic.policy import checkpoint as ckpt
from filic.policy import train
from filic.policy.ema import WeightEMA


def test_update_follows_the_warmed_up_decay() -> None:
    net = torch.nn.Linear(3, 2)
    ema = WeightEMA(net, decay=0.9)
    ref = {n: p.detach().clone() for n, p in net.named_parameters()}
    for t in range(30):
        with torch.no_grad():
            for p in net.parameters():
                p.add_(torch.randn_like(p))
        d = min(0.9, (1 + t) / (10 + t))
        ref = {n: d * ref[n] + (1 - d) * p.detach() for n, p in net.named_parameters()}
        ema.update(net)
    state = ema.state_dict(net)
    for n in ref:
        torch.testing.assert_close(state[n], ref[n])
    assert ema.updates == 30 and ema.current_decay() == pytest.approx(31 / 40)


def test_applied_swaps_in_the_average_and_restores_the_weights() -> None:
    net = torch.nn.Linear(3, 2)
    ema = WeightEMA(net, decay=0.5)
    with torch.no_grad():
        net.weight.add_(1.0)
    trained = net.weight.detach().clone()
    with ema.applied(net):
        torch.testing.assert_close(net.weight, trained - 1.0)
    torch.testing.assert_close(net.weight, trained)
    with pytest.raises(ValueError):
        WeightEMA(net, decay=1.0)


def test_checkpoint_serves_ema_and_plain_runs_keep_one_weight_file(tiny_dataset: Path, tmp_path: Path) -> None:
    base = ["--dataset", str(tiny_dataset), "--steps", "6", "--val-every", "0", *tiny_set_args()]
    assert train.main([*base, "--out", str(tmp_path / "ema")]) == 0
    assert train.main([*base, "--out", str(tmp_path / "plain"), "--set", "ema_decay=0"]) == 0
    step = tmp_path / "ema/checkpoints/step_000006"
    served, own = load_file(str(step / ckpt.MODEL_FILE)), load_file(str(step / ckpt.TRAIN_WEIGHTS_FILE))
    model = ckpt.load_model(step)
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, served[k])
    assert any((served[k] - own[k]).abs().max() > 0 for k in own)
    assert not (tmp_path / "plain/checkpoints/step_000006" / ckpt.TRAIN_WEIGHTS_FILE).exists()
    plain = load_file(str(tmp_path / "plain/checkpoints/step_000006" / ckpt.MODEL_FILE))
    assert any((plain[k] - served[k]).abs().max() > 0 for k in plain)
