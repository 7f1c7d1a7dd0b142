"""Random-shift augmentation: each image is an edge-padded crop of itself, offsets differ, draws follow the seed."""

from __future__ import annotations

import pytest
import torch

from filic.errors import FilicError
from filic.policy.augment import random_shift
from filic.policy.configuration_filic import make_config


def _offsets(images: torch.Tensor, shifted: torch.Tensor, pad: int) -> list[tuple[int, int]]:
    """The (dy, dx) crop offset of every (sample, camera) image, found by exhaustive matching."""
    b, n, c, h, w = images.shape
    padded = torch.nn.functional.pad(images.reshape(b * n, c, h, w).float(), (pad,) * 4, mode="replicate")
    found = []
    for i, out in enumerate(shifted.reshape(b * n, c, h, w).float()):
        hits = [
            (y, x) for y in range(2 * pad + 1) for x in range(2 * pad + 1)
            if torch.equal(padded[i, :, y : y + h, x : x + w], out)
        ]
        assert len(hits) == 1, f"image {i} is not a unique shifted crop"
        found.append(hits[0])
    return found


def test_every_image_is_a_shifted_crop_of_itself() -> None:
    torch.manual_seed(0)
    images = torch.randint(0, 256, (4, 2, 3, 12, 16), dtype=torch.uint8)
    shifted = random_shift(images, 3)
    assert shifted.shape == images.shape and shifted.dtype == torch.uint8
    offsets = _offsets(images, shifted, 3)
    assert all(0 <= y <= 6 and 0 <= x <= 6 for y, x in offsets)
    assert len(set(offsets)) > 1  # 8 images drawn independently: not all the same offset
    assert any(o != (3, 3) for o in offsets)  # (3, 3) is no shift at all


def test_zero_pad_is_the_identity_and_draws_follow_the_seed() -> None:
    images = torch.randint(0, 256, (2, 2, 3, 8, 8), dtype=torch.uint8)
    assert random_shift(images, 0) is images
    torch.manual_seed(5)
    a = random_shift(images, 2)
    torch.manual_seed(5)
    b = random_shift(images, 2)
    assert torch.equal(a, b)


def test_config_rejects_a_shift_as_large_as_half_the_image() -> None:
    assert make_config("cpu", image_shift_px=4).image_shift_px == 4
    with pytest.raises(FilicError, match="image_shift_px"):
        make_config("cpu", image_size=(8, 8), image_shift_px=4)
    with pytest.raises(FilicError, match="image_shift_px"):
        make_config("cpu", image_shift_px=-1)
