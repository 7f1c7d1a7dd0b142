"""Offscreen RGB cameras of a simulated scene (MUJOCO_GL=egl headless).

Shadows and multisampling are off in the robot file (``<quality shadowsize="0" offsamples="0"/>``): two
96x128 frames render in a few ms on a CPU.

Each pixel is the mean of ``supersample`` x ``supersample`` point samples (rendered at that multiple of the
size, then box-filtered), as a camera pixel integrates the light over its area. Point sampling (``supersample=1``)
moves an edge in whole-pixel steps: at 96x128 the wrist camera sees 1.45 mm of the block per pixel, more than the
peg's 0.5 mm clearance, so a 1 mm misalignment is often invisible; with area sampling an edge's sub-pixel
position shows in the grey level of the pixels it crosses. Two cameras at 96x128: 7.8 ms point-sampled,
10.9 ms with ``supersample=2`` (this machine, median of 50 frames).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from collections.abc import Sequence

import mujoco
import numpy as np

from filic.errors import FilicError


def preload_triton() -> None:
    """Import triton (if installed) before the first GL context.

    Mesa's llvmpipe (EGL on a CPU) and triton (which torch and torchvision pull in) bundle different LLVMs: when
    Mesa loads first, a later ``import torchvision`` segfaults in the same process. Triton first is fine.
    """
    if importlib.util.find_spec("triton") is not None:
        try:
            importlib.import_module("triton")
        except Exception:  # a broken triton only matters to torch.compile users; rendering goes on
            pass


class CameraRig:
    """Renders named cameras at one resolution (H, W) into uint8 (H, W, 3) arrays."""

    def __init__(self, model: mujoco.MjModel, cameras: Sequence[str], height: int, width: int,
                 supersample: int = 2) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        preload_triton()
        for name in cameras:
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) < 0:
                raise FilicError(f"unknown camera {name!r} in the scene")
        if height < 8 or width < 8 or height % 2 or width % 2:
            raise FilicError(f"camera size must be even and at least 8x8, got {height}x{width}")
        if not 1 <= int(supersample) <= 4:
            raise FilicError(f"camera supersample must be 1 to 4, got {supersample}")
        self.supersample = int(supersample)
        full_h, full_w = height * self.supersample, width * self.supersample
        model.vis.global_.offheight = max(model.vis.global_.offheight, full_h)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, full_w)
        try:
            self.renderer = mujoco.Renderer(model, full_h, full_w)
        except Exception as exc:  # no GL context: a clear message, not a raw traceback
            raise FilicError(f"cannot render offscreen ({exc}); set MUJOCO_GL=egl and install libegl1") from exc
        self.cameras = tuple(cameras)
        self.height, self.width = height, width
        self.scene_option = mujoco.MjvOption()

    def render(self, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """One frame per camera at the data's present state."""
        frames = {}
        s = self.supersample
        for name in self.cameras:
            self.renderer.update_scene(data, camera=name, scene_option=self.scene_option)
            image = self.renderer.render()
            if s > 1:  # box filter: each pixel averages its s x s samples (rounded to the nearest level)
                sums = image.reshape(self.height, s, self.width, s, 3).sum(axis=(1, 3), dtype=np.uint16)
                image = ((sums + (s * s) // 2) // (s * s)).astype(np.uint8)
            frames[name] = image.copy() if s == 1 else image
        return frames

    def close(self) -> None:
        self.renderer.close()
