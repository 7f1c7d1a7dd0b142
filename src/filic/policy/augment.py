"""Training-time image augmentation: random shifts (DrQ, Kostrikov et al. 2020; Diffusion Policy's crops) and
random Gaussian blur.

Shifts: each camera image of each sample is padded by ``pad`` pixels on every side (edge pixels repeated) and
cropped back to its size at a uniformly random offset, i.e. shifted by -pad..+pad pixels in x and y
independently. Blur: a Gaussian of its own random width per image. Draws come from torch's global RNG, which
training re-seeds before every step, so a resumed run draws the same ones. Inference never augments.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def random_shift(images: torch.Tensor, pad: int) -> torch.Tensor:
    """uint8 (B, n, 3, H, W) -> uint8 (B, n, 3, H, W), every (sample, camera) shifted by its own integer offset
    in [-pad, pad] pixels; ``pad`` 0 returns the input itself."""
    if pad <= 0:
        return images
    b, n, c, h, w = images.shape
    flat = images.reshape(b * n, c, h, w)
    padded = F.pad(flat.float(), (pad, pad, pad, pad), mode="replicate")
    dy = torch.randint(0, 2 * pad + 1, (b * n,)).tolist()
    dx = torch.randint(0, 2 * pad + 1, (b * n,)).tolist()
    out = torch.stack([padded[i, :, y : y + h, x : x + w] for i, (y, x) in enumerate(zip(dy, dx))])
    return out.to(torch.uint8).reshape(b, n, c, h, w)


def random_blur(images: torch.Tensor, max_sigma: float) -> torch.Tensor:
    """uint8 (B, n, 3, H, W) -> uint8, every (sample, camera) image blurred by a Gaussian of its own standard
    deviation drawn uniformly from [0, max_sigma] pixels (separable 5x5 kernel, edges reflected; the kernel
    ends at ±2 px, so widths above about 1 px are truncated Gaussians); ``max_sigma`` 0 returns the input
    itself. Positions are unchanged, unlike :func:`random_shift`."""
    if max_sigma <= 0:
        return images
    b, n, c, h, w = images.shape
    flat = images.reshape(b * n, c, h, w).float()
    sigma = torch.rand(b * n, device=images.device) * max_sigma
    taps = torch.arange(-2, 3, dtype=torch.float32, device=images.device)
    kernel = torch.exp(-0.5 * (taps[None, :] / sigma.clamp(min=1e-3)[:, None]) ** 2)
    kernel = kernel / kernel.sum(dim=1, keepdim=True)  # (b*n, 5); sigma -> 0 gives the identity tap
    x = F.pad(flat, (2, 2, 2, 2), mode="reflect").reshape(1, b * n * c, h + 4, w + 4)
    k = kernel.repeat_interleave(c, dim=0)  # one separable kernel per channel of each image
    x = F.conv2d(x, k[:, None, None, :], groups=b * n * c)  # along x
    x = F.conv2d(x, k[:, None, :, None], groups=b * n * c)  # along y
    return x.reshape(b, n, c, h, w).round_().clamp_(0, 255).to(torch.uint8)
