"""Keyframe-focused loss (``keyframe_weight``): where the expert's command changes, the sample counts more."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from policy_fixtures import tiny_set_args

from filic.data.lerobot import LeRobotDataset
from filic.errors import FilicError
from filic.policy import checkpoint as ckpt
from filic.policy import train
from filic.policy.configuration_filic import make_config
from filic.policy.dataset import ChunkDataset, command_changes, keyframe_weights, split_episodes
from filic.policy.modeling_filic import masked_l1


def test_command_changes_mark_the_start_from_rest_and_the_corners_only() -> None:
    start = np.array([0.3, 0.0, 0.1])
    step = np.array([0.002, 0.0, 0.0])
    down = np.array([0.0, 0.0, -0.001])
    straight = start + step * np.arange(1, 6)[:, None]  # t = 0..4: constant steps of 2 mm in x
    turned = straight[-1] + down * np.arange(1, 5)[:, None]  # t = 5..8: 1 mm steps down
    e = command_changes(np.concatenate([straight, turned]), start)
    expected = np.zeros(9)
    expected[0] = 0.002  # the first command leaves the rest pose
    expected[5] = np.hypot(0.002, 0.001)  # the corner
    np.testing.assert_allclose(e, expected, atol=1e-12)


def test_weights_average_one_plus_the_weight_and_follow_the_changes() -> None:
    rng = np.random.default_rng(0)
    actions = [np.cumsum(rng.normal(0, 1e-3, (n, 3)), 0) for n in (7, 11)]
    states = [a - 1e-3 for a in actions]
    w = keyframe_weights(actions, states, 3.0).numpy()
    assert w.shape == (18,)
    assert w.mean() == pytest.approx(4.0, rel=1e-5)
    changes = np.concatenate([command_changes(a, s[0]) for a, s in zip(actions, states, strict=True)])
    assert np.argmax(w) == np.argmax(changes) and w.min() >= 1.0
    # a still arm commanded still: no change anywhere, every sample weighs 1
    still = [np.zeros((5, 3))]
    np.testing.assert_array_equal(keyframe_weights(still, still, 3.0).numpy(), np.ones(5, dtype=np.float32))


def test_a_weight_counts_like_repeating_the_sample() -> None:
    g = torch.Generator().manual_seed(0)
    pred, target = torch.randn(3, 4, 2, generator=g), torch.randn(3, 4, 2, generator=g)
    pad = torch.tensor([[False] * 4, [False, False, True, True], [False] * 4])
    assert masked_l1(pred, target, pad, torch.ones(3)).item() == pytest.approx(masked_l1(pred, target, pad).item())
    weighted = masked_l1(pred, target, pad, torch.tensor([1.0, 3.0, 1.0]))
    rep = [0, 1, 1, 1, 2]
    assert weighted.item() == pytest.approx(masked_l1(pred[rep], target[rep], pad[rep]).item(), rel=1e-6)


def test_config_rejects_a_negative_weight_and_mismatched_dims() -> None:
    with pytest.raises(FilicError, match="keyframe_weight"):
        make_config("cpu", "pos_ef", keyframe_weight=-1.0)
    with pytest.raises(FilicError, match="keyframe_weight needs state_dim"):
        make_config("cpu", "pos_ef", keyframe_weight=1.0, state_dim=6)


def test_training_with_keyframe_weights_uses_them(tiny_dataset: Path, tmp_path: Path) -> None:
    run = tmp_path / "kf"
    args = ["--dataset", str(tiny_dataset), "--out", str(run), "--steps", "2", "--val-every", "0",
            *tiny_set_args(), "--set", "keyframe_weight=2.0"]
    assert train.main(args) == 0
    cfg = ckpt.load_config(ckpt.resolve(run))
    assert cfg.keyframe_weight == 2.0
    ds = LeRobotDataset.open(tiny_dataset)
    train_eps, _ = split_episodes(ds.num_episodes, 0.1, 0)
    data = ChunkDataset(ds, train_eps, cfg)
    sample = data[0]
    assert sample["weight"].item() > 1.0  # frame 0 of an episode: the command leaves the rest pose
    assert data.weight is not None and data.weight.mean().item() == pytest.approx(3.0, rel=1e-5)
    off = ChunkDataset(ds, train_eps, make_config("cpu", "pos_ef"))
    assert "weight" not in off[0]
    # the training loss reads the batch's weights
    model = ckpt.load_model(ckpt.resolve(run)).eval()
    batch = torch.utils.data.default_collate([data[i] for i in (0, 1, 5, 9)])
    torch.manual_seed(0)
    weighted = model.compute_loss(batch)["l1"]
    torch.manual_seed(0)
    plain = model.compute_loss({k: v for k, v in batch.items() if k != "weight"})["l1"]
    assert weighted.item() != pytest.approx(plain.item(), rel=1e-4)
