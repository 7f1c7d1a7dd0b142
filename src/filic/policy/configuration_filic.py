"""Configuration of the FILIC policy (outer loop, 25 Hz), LeRobot style: one dataclass, named presets.

Variants differ only in the contact cue fed to the fusion path (paper Sec. V, Table II):

- ``pos``: no cue; state = EE position. The fusion path still exists: a learned constant query replaces the
  cue input layer, so parameter counts differ from the other variants only by that layer.
- ``pos_jt``: cue = ``observation.effort`` (joint torque, Nm, 6).
- ``pos_ef``: cue = ``observation.wrench`` (estimated EE wrench, N and Nm, 6; ``cue_indices=(0, 1, 2)`` keeps the
  force only, as the authors' simulator config does).

Presets:

- ``paper``: Table I exactly: lr 2e-5, batch 16, 4 encoder layers, 7 decoder layers, feed-forward 3200, hidden 512,
  8 heads, chunk 25, beta (KL weight) 10, dropout 0.1; images 240x320; one full ResNet18 (layer4 features) per
  camera, as the authors' code does: 97.9M parameters (``shared_backbone=True``, ACT's layout: 86.5M).
- ``cpu``: sized to train a useful policy in <= 20 minutes on a 2-core CPU (measured 107-150 samples/s there,
  so the default 3500 steps of batch 32 take 12-17 minutes): images 96x128, the ResNet18 layout at quarter width
  (16-32-64-128 channels, all four stages, stride 32 -> 3x4 tokens per camera), hidden 128, 4 heads,
  feed-forward 512, 2 encoder / 2 decoder / 2 CVAE-encoder layers, chunk 25, beta 10, dropout 0.1, batch 32,
  lr 2e-4, checkpoints serving an exponential moving average of the weights (decay 0.999; ``policy/ema.py``:
  the last weights of a constant-lr run scored 4/20 insertions where the same run's step-3000 weights scored
  14/20). The visual trunk is most of the cost; fewer tokens (layer4 rather than layer3) keep the
  Transformer cheap. Everything else (fusion, CVAE, loss, ensembling) is the same code path. ``paper`` keeps
  Table I (no EMA); ``--set ema_decay=0.999`` adds it.

Backbone weights: ImageNet weights are used only if already in the torch hub cache (never downloaded) and only
for the full-width ResNet18; otherwise the backbone starts from random init. With ImageNet weights the batch norm
is frozen (as ACT does); with random init it is replaced by GroupNorm (16 channels a group): frozen BN with
random statistics would not normalise at all, and trainable BN would make training depend on the per-process
batch size under DDP. The resolved choice is stored in the checkpoint's config.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any

from filic.errors import FilicError

VARIANT_CUE_KEYS: dict[str, str | None] = {
    "pos": None,
    "pos_jt": "observation.effort",
    "pos_ef": "observation.wrench",
}
PRESETS = ("paper", "cpu")
# the CVAE latent at inference (``FilicPolicy``): "zero" is ACT's z = 0, "episode" one draw from the prior per episode
LATENT_MODES = ("zero", "episode")
CONFIG_VERSION = 1

DEFAULT_CAMERAS = ("observation.images.eye_arm", "observation.images.eye_side")


@dataclass
class FilicConfig:
    """Every hyperparameter of the policy, its inputs and its training. Units: images pixels (H, W)."""

    variant: str = "pos_ef"
    preset: str = "paper"
    # inputs and outputs (dims are filled in from the dataset's features at training time)
    camera_keys: tuple[str, ...] = DEFAULT_CAMERAS
    state_key: str = "observation.state"
    state_dim: int = 3
    cue_dim: int = 6
    cue_indices: tuple[int, ...] | None = None
    action_key: str = "action"
    action_dim: int = 3
    # True: the network predicts the chunk relative to the current EE position (a_t+i - s_t, m, robot base frame;
    # normalised with the training split's statistics of that offset) and inference adds s_t back; the lead
    # of a command over the peg is then the output itself, not a small difference of two 0.3 m numbers
    relative_actions: bool = False
    # > 0: the policy also reads the EE's displacement over the last ``motion_ticks`` outer ticks, s_t - s_t-k (m,
    # robot base frame; before the episode's first frame, s_0 stands in), as one more encoder token (beyond the
    # paper; the same for every variant). A memoryless policy cannot tell where in a demonstrated motion it is
    # (a blind spiral's phase); its recent motion shows it. 0: ACT's single observation
    motion_ticks: int = 0
    # True: the policy also reads the time since the episode's first frame (s), as sines and cosines of periods
    # 0.5..32 s (``time_features``), one more encoder token (beyond the paper; the same for every variant). A
    # memoryless policy whose peg is stuck sees the same observation tick after tick and so commands the same
    # target for ever; the time changes. False: ACT's single observation
    episode_time: bool = False
    # the clock's periods (s; ``time_features``). The default's five shortest all come round at 8 s, so at 8-9 s
    # they read as at 0-1 s, and only the 16 and 32 s ones tell the two apart; a policy that has met few
    # demonstrations that long reads its start there (measured: docs/experiments.md, thirtieth session). Periods
    # all longer than an episode (e.g. [16, 32, 64]) never come round within one, but lose the spiral's phase
    # (measured worse for every variant there)
    time_periods_s: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    image_size: tuple[int, int] = (240, 320)
    fps: float = 25.0
    # vision backbone
    backbone_width: int = 64
    backbone_last_stage: int = 4
    backbone_weights: str = "auto"  # "auto" | "imagenet" | "none"
    backbone_norm: str = "auto"  # "auto" | "frozen_bn" | "group_norm"
    shared_backbone: bool = False
    # transformer (ACT)
    hidden_dim: int = 512
    n_heads: int = 8
    dim_feedforward: int = 3200
    n_encoder_layers: int = 4
    n_decoder_layers: int = 7
    n_vae_encoder_layers: int = 4
    latent_dim: int = 32
    dropout: float = 0.1
    chunk_size: int = 25
    # contact-cue fusion
    fusion_heads: int = 8
    fusion_tokens: str = "pooled"  # "pooled" (one token per camera, as the authors) | "all"
    fusion_residual: bool = True
    # loss and optimisation
    kl_weight: float = 10.0
    # > 0: keyframe-focused loss (Wen et al. 2021): sample t weighs 1 + keyframe_weight * e_t / mean(e), e_t the
    # change of the expert's commanded step at t (m per tick; |(a_t - a_t-1) - (a_t-1 - a_t-2)|, the arm at rest
    # at s_0 before the episode), the mean over the split. The moments where the last command does not predict
    # the next (the start, the corrections) count more than the frames a copycat policy gets right. 0: off
    keyframe_weight: float = 0.0
    lr: float = 2e-5
    weight_decay: float = 1e-4
    batch_size: int = 16
    steps: int = 100_000
    grad_clip_norm: float | None = 10.0
    ema_decay: float = 0.0  # > 0: checkpoints serve an exponential moving average of the weights (policy/ema.py)
    image_shift_px: int = 0  # > 0: training shifts each camera image by up to this many pixels (policy/augment.py)
    image_blur_sigma_px: float = 0.0  # > 0: training blurs each camera image, sigma U(0, this) pixels
    # normalisation and inference
    std_min: float = 1e-2
    temporal_ensemble_coeff: float = 0.01
    extra: dict[str, Any] = field(default_factory=dict)

    # ---- derived ------------------------------------------------------------------------------------------
    @property
    def cue_key(self) -> str | None:
        """The dataset key of the contact cue, or None for ``pos``."""
        return VARIANT_CUE_KEYS[self.variant]

    @property
    def required_keys(self) -> tuple[str, ...]:
        """Observation keys the policy reads at every tick."""
        keys = [self.state_key]
        if self.cue_key is not None:
            keys.append(self.cue_key)
        return (*keys, *self.camera_keys)

    def validate(self) -> FilicConfig:
        """Raise FilicError on an unknown variant or preset or an inconsistent setting; return self."""
        if self.variant not in VARIANT_CUE_KEYS:
            raise FilicError(f"unknown variant {self.variant!r} (choose from {', '.join(VARIANT_CUE_KEYS)})")
        if self.preset not in PRESETS:
            raise FilicError(f"unknown preset {self.preset!r} (choose from {', '.join(PRESETS)})")
        checks = [
            (self.backbone_weights in ("auto", "imagenet", "none"), "backbone_weights"),
            (self.backbone_norm in ("auto", "frozen_bn", "group_norm"), "backbone_norm"),
            (self.backbone_last_stage in (3, 4), "backbone_last_stage"),
            (self.fusion_tokens in ("pooled", "all"), "fusion_tokens"),
            (self.hidden_dim % self.n_heads == 0 and self.hidden_dim % self.fusion_heads == 0, "hidden_dim/heads"),
            (self.hidden_dim % 4 == 0 and self.backbone_width % 16 == 0, "hidden_dim/backbone_width"),
            (self.chunk_size >= 1 and len(self.camera_keys) >= 1, "chunk_size/camera_keys"),
            (0.0 <= self.ema_decay < 1.0, "ema_decay"),
            (0 <= self.image_shift_px < min(self.image_size) // 2, "image_shift_px"),
            (0.0 <= self.image_blur_sigma_px <= 3.0, "image_blur_sigma_px"),
            (not self.relative_actions or self.state_dim == self.action_dim, "relative_actions needs state_dim == "
             "action_dim (the action and the state both the EE position)"),
            (self.keyframe_weight >= 0.0, "keyframe_weight (>= 0)"),
            (0 <= self.motion_ticks <= 250, "motion_ticks (0..250)"),
            (len(self.time_periods_s) >= 1 and all(isinstance(p, (int, float)) and p > 0 for p in self.time_periods_s),
             "time_periods_s (> 0 s)"),
            (self.keyframe_weight == 0.0 or self.state_dim == self.action_dim, "keyframe_weight needs state_dim == "
             "action_dim (the arm's start pose is the command before the first)"),
        ]
        bad = [name for ok, name in checks if not ok]
        if bad:
            raise FilicError(f"invalid policy config: {', '.join(bad)}")
        return self

    # ---- JSON ---------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["config_version"] = CONFIG_VERSION
        return data

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FilicConfig:
        """Build from JSON data; FilicError on unknown or mistyped fields."""
        data = dict(data)
        version = data.pop("config_version", CONFIG_VERSION)
        if version != CONFIG_VERSION:
            raise FilicError(f"policy config version {version} is not supported (expected {CONFIG_VERSION})")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise FilicError(f"policy config has unknown fields: {', '.join(unknown)}")
        for key in ("camera_keys", "image_size", "cue_indices", "time_periods_s"):
            if data.get(key) is not None:
                data[key] = tuple(data[key])
        try:
            cfg = cls(**data)
        except TypeError as exc:
            raise FilicError(f"bad policy config: {exc}") from exc
        return cfg.validate()


_PAPER: dict[str, Any] = {}  # the dataclass defaults are Table I

_CPU: dict[str, Any] = {
    "image_size": (96, 128),
    "backbone_width": 16,
    "backbone_last_stage": 4,
    "hidden_dim": 128,
    "n_heads": 4,
    "fusion_heads": 4,
    "dim_feedforward": 512,
    "n_encoder_layers": 2,
    "n_decoder_layers": 2,
    "n_vae_encoder_layers": 2,
    "lr": 2e-4,
    "batch_size": 32,
    "steps": 3500,
    "ema_decay": 0.999,
}


def make_config(preset: str = "paper", variant: str = "pos_ef", **overrides: Any) -> FilicConfig:
    """The config of a named preset and variant, with field overrides (FilicError on unknown names)."""
    if preset not in PRESETS:
        raise FilicError(f"unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    names = {f.name for f in dataclasses.fields(FilicConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise FilicError(f"unknown policy config fields: {', '.join(unknown)}")
    values = dict(_PAPER if preset == "paper" else _CPU)
    values.update(overrides)
    return FilicConfig(variant=variant, preset=preset, **values).validate()
