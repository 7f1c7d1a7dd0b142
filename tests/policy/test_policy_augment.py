"""Training augmentations: a shifted image is an edge-padded crop of itself (offsets differ, draws follow the seed);
a blurred one keeps its peak and its mass."""

from __future__ import annotations

import pytest
import torch

from filic.errors import FilicError
from filic.policy.augment import random_blur, random_shift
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
    with pytest.raises(FilicError, match="image_blur_sigma_px"):
        make_config("cpu", image_blur_sigma_px=4.0)


def test_blur_keeps_mean_and_positions_and_smooths() -> None:
    torch.manual_seed(1)
    images = torch.zeros(3, 2, 3, 16, 16, dtype=torch.uint8)
    images[..., 8, 8] = 250  # a point: blurring spreads it around the same pixel
    assert random_blur(images, 0.0) is images
    out = random_blur(images, 1.5)
    assert out.shape == images.shape and out.dtype == torch.uint8
    flat = out.reshape(6, 3, 16, 16).float()
    assert all(int(torch.argmax(f[0])) == 8 * 16 + 8 for f in flat)  # the peak stays where it was
    peaks = flat[:, 0, 8, 8]
    assert peaks.min() < 250 and len(set(peaks.tolist())) > 1  # blurred, each image by its own width
    assert (flat.sum(dim=(2, 3)) - 250).abs().max() <= 25 * 0.5 + 1e-6  # mass kept up to rounding (25 taps)
    flat_image = torch.full((1, 1, 3, 8, 8), 77, dtype=torch.uint8)
    assert torch.equal(random_blur(flat_image, 2.0), flat_image)  # a uniform image is left alone
