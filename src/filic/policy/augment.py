"""Training-time image augmentation: random shifts (DrQ, Kostrikov et al. 2020; Diffusion Policy's crops).

Each camera image of each sample is padded by ``pad`` pixels on every side (edge pixels repeated) and cropped
back to its size at a uniformly random offset, i.e. shifted by -pad..+pad pixels in x and y independently.
Offsets come from torch's global RNG, which training re-seeds before every step, so a resumed run draws the
same shifts. Inference never augments.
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
