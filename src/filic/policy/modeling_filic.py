"""The FILIC policy network: ACT (CVAE + Transformer encoder-decoder + action chunking) with a contact-cue
fusion path for the proprioceptive token (paper Sec. IV-A, Fig. 2).

Data path of one forward pass (B = batch, n = cameras, k = chunk size, all normalisation inside the model):

images uint8 (B, n, 3, H, W) -> /255, ImageNet mean/std -> ResNet18 trunk (one per camera, or shared) ->
1x1 conv to hidden -> one token per feature-map cell + 2-D sine position + learned camera embedding;
state (EE position, m) and cue (wrench N/Nm, or joint torque Nm) -> dataset mean/std -> ContactFusion ->
proprio token; with ``motion_ticks`` > 0, the EE's displacement over those ticks (m) -> mean/std -> linear ->
motion token; with ``episode_time``, the time since the episode's first frame (s) -> sines/cosines -> linear ->
time token; CVAE latent z (training: posterior over [CLS, state, actions]; inference: z = 0, or the batch's
``latent`` (B, latent_dim), a draw from the prior N(0, I)) -> latent token;
encoder over [latent, proprio, (motion,) (time,) visual tokens]; decoder with k learned queries, ALL decoder layers in
sequence (the original ACT feeds only the first decoder layer's output to the head; not here); linear head ->
normalised actions (B, k, A), de-normalised by ``predict``.

Loss: L1 over the chunk, averaged over the valid (non-padded) entries, + beta * KL(q(z|s,a) || N(0, I)) with
the KL summed over latent dims and averaged over the batch.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn

from filic.policy.backbone import build_trunk, feature_size, resolve_backbone
from filic.policy.configuration_filic import FilicConfig
from filic.policy.fusion import ContactFusion
from filic.policy.normalize import ImageNormalizer, Normalizer
from filic.policy.transformer import Decoder, Encoder, sine_2d, sinusoid_table

# the default periods (s) of ``time_features`` (``FilicConfig.time_periods_s``): from a blind spiral's half turn to
# beyond an episode (12 s); jointly they tell every time of an episode apart
TIME_PERIODS_S = FilicConfig.time_periods_s

Batch = dict[str, torch.Tensor]


class FilicOutput(NamedTuple):
    actions: torch.Tensor  # (B, k, A), normalised
    mu: torch.Tensor | None  # (B, latent) or None without posterior
    logvar: torch.Tensor | None


def masked_l1(pred: torch.Tensor, target: torch.Tensor, is_pad: torch.Tensor,
              weight: torch.Tensor | None = None) -> torch.Tensor:
    """Mean absolute error over the non-padded chunk entries; pred/target (B, k, A), is_pad (B, k) bool.
    ``weight`` (B,): every entry of sample b counts weight[b] times (None: all once)."""
    valid = (~is_pad).unsqueeze(-1).to(pred.dtype)
    if weight is not None:
        valid = valid * weight.to(pred.dtype)[:, None, None]
    count = valid.sum() * pred.shape[-1]
    return ((pred - target).abs() * valid).sum() / count.clamp(min=1.0)


def kl_to_standard_normal(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)), summed over latent dims, averaged over the batch."""
    return (-0.5 * (1.0 + logvar - mu.pow(2) - logvar.exp())).sum(dim=-1).mean()


class FilicModel(nn.Module):
    """The network. ``config`` holds the resolved backbone settings (weights, norm) after construction."""

    vae_pos: torch.Tensor

    def __init__(self, config: FilicConfig, load_pretrained: bool = True) -> None:
        super().__init__()
        config.validate()
        weights, norm = resolve_backbone(config.backbone_weights, config.backbone_norm, config.backbone_width)
        self.config = dataclasses.replace(config, backbone_weights=weights, backbone_norm=norm)
        cfg = self.config
        d = cfg.hidden_dim
        n_cam = len(cfg.camera_keys)
        n_trunks = 1 if cfg.shared_backbone else n_cam
        init_weights = weights if load_pretrained else "none"
        trunks = [build_trunk(cfg.backbone_width, cfg.backbone_last_stage, init_weights, norm) for _ in range(n_trunks)]
        self.backbones = nn.ModuleList(trunks)
        channels = trunks[0].out_channels
        self.input_proj = nn.ModuleList(nn.Conv2d(channels, d, kernel_size=1) for _ in range(n_trunks))
        self.camera_embed = nn.Parameter(torch.randn(n_cam, d) * 0.02)
        has_cue = cfg.cue_key is not None
        self.fusion = ContactFusion(
            cfg.state_dim, cfg.cue_dim if has_cue else None, d, cfg.fusion_heads, cfg.dropout, cfg.fusion_residual
        )
        self.latent_proj = nn.Linear(cfg.latent_dim, d)
        # the EE's recent displacement (``motion_ticks``): one more token; None keeps ACT's layout (and old weights)
        self.motion_proj = nn.Linear(cfg.state_dim, d) if cfg.motion_ticks else None
        # the time since the episode started (``episode_time``): one more token, from its sinusoidal features
        self.time_proj = nn.Linear(2 * len(cfg.time_periods_s), d) if cfg.episode_time else None
        # latent token, proprio token (, motion) (, time)
        self.extra_pos = nn.Embedding(2 + bool(cfg.motion_ticks) + cfg.episode_time, d)
        self.encoder = Encoder(cfg.n_encoder_layers, d, cfg.n_heads, cfg.dim_feedforward, cfg.dropout)
        self.decoder = Decoder(cfg.n_decoder_layers, d, cfg.n_heads, cfg.dim_feedforward, cfg.dropout)
        self.query_embed = nn.Embedding(cfg.chunk_size, d)
        self.action_head = nn.Linear(d, cfg.action_dim)
        # CVAE encoder over [CLS, state, a_1..a_k]
        self.vae_cls = nn.Embedding(1, d)
        self.vae_state_proj = nn.Linear(cfg.state_dim, d)
        self.vae_action_proj = nn.Linear(cfg.action_dim, d)
        self.vae_encoder = Encoder(cfg.n_vae_encoder_layers, d, cfg.n_heads, cfg.dim_feedforward, cfg.dropout)
        self.vae_latent = nn.Linear(d, 2 * cfg.latent_dim)
        self.register_buffer("vae_pos", sinusoid_table(2 + cfg.chunk_size, d)[None], persistent=False)
        # normalisation (buffers: saved with the weights)
        self.image_norm = ImageNormalizer()
        self.state_norm = Normalizer(cfg.state_dim)
        self.cue_norm = Normalizer(cfg.cue_dim) if has_cue else None
        self.motion_norm = Normalizer(cfg.state_dim) if cfg.motion_ticks else None
        self.action_norm = Normalizer(cfg.action_dim)
        # filled here for the configured image size, so that forward passes only read it (a compiled graph guards
        # on this dict: filling it during the first call would force a recompilation on the second)
        fh, fw = (feature_size(s, cfg.backbone_last_stage) for s in cfg.image_size)
        self._pos_cache: dict[tuple[int, int], torch.Tensor] = {(fh, fw): sine_2d(fh, fw, d)}
        self._channels_last = False

    @property
    def has_cue(self) -> bool:
        return self.cue_norm is not None

    @property
    def compute_dtype(self) -> torch.dtype:
        """dtype of the network body (float32, or bfloat16 after :meth:`for_inference`)."""
        return self.latent_proj.weight.dtype

    def for_inference(self, dtype: torch.dtype = torch.float32, channels_last: bool = False) -> FilicModel:
        """Cast the body to ``dtype`` (e.g. bfloat16 for AMX CPUs) and optionally use channels-last convs.

        The normalisers and the action head stay float32: an EE position of 0.3 m in bfloat16 would be off by
        about 1 mm. Returns self (eval mode)."""
        keep = {"state_norm", "cue_norm", "motion_norm", "action_norm", "action_head", "image_norm"}
        for name, child in self.named_children():
            if name not in keep:
                child.to(dtype)
        self.camera_embed.data = self.camera_embed.data.to(dtype)
        self._channels_last = channels_last
        if channels_last:
            for bb in self.backbones:
                bb.to(memory_format=torch.channels_last)
        return self.eval()

    # ---- parts ---------------------------------------------------------------------------------------------
    def _sine(self, h: int, w: int, device: torch.device) -> torch.Tensor:
        key = (h, w)
        if key not in self._pos_cache:
            self._pos_cache[key] = sine_2d(h, w, self.config.hidden_dim)
        return self._pos_cache[key].to(device)

    def encode_images(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """images (B, n, 3, H, W) uint8 -> tokens (B, n*h*w, d), their positions (1, n*h*w, d), pooled (B, n, d)."""
        b, n = images.shape[:2]
        x = self.image_norm(images).to(self.compute_dtype)
        fmt = torch.channels_last if self._channels_last else torch.contiguous_format
        if len(self.backbones) == 1:
            feat = self.input_proj[0](self.backbones[0](x.flatten(0, 1).contiguous(memory_format=fmt)))
            feat = feat.reshape(b, n, *feat.shape[1:])
        else:
            feat = torch.stack(
                [
                    proj(bb(x[:, i].contiguous(memory_format=fmt)))
                    for i, (bb, proj) in enumerate(zip(self.backbones, self.input_proj))
                ],
                1,
            )
        d, h, w = feat.shape[2:]
        tokens = feat.flatten(3).transpose(2, 3)  # (B, n, h*w, d)
        pos = self._sine(h, w, images.device).to(feat.dtype)[None] + self.camera_embed[:, None, :]  # (n, h*w, d)
        pooled = tokens.mean(dim=2)
        return tokens.reshape(b, n * h * w, d), pos.reshape(1, n * h * w, d), pooled

    def encode_latent(
        self, state: torch.Tensor, actions: torch.Tensor, is_pad: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """CVAE posterior (mu, logvar), each (B, latent), from normalised state (B, S) and actions (B, k, A)."""
        b = state.shape[0]
        cls = self.vae_cls.weight.expand(b, 1, -1)
        tokens = torch.cat((cls, self.vae_state_proj(state)[:, None], self.vae_action_proj(actions)), dim=1)
        pad = torch.cat((torch.zeros(b, 2, dtype=torch.bool, device=is_pad.device), is_pad), dim=1)
        out = self.vae_encoder(tokens, self.vae_pos, key_padding_mask=pad)
        mu, logvar = self.vae_latent(out[:, 0]).chunk(2, dim=-1)
        return mu, logvar

    def action_origin(self, batch: Batch) -> torch.Tensor | float:
        """What the actions are predicted relative to: the current EE position (B, 1, A) with
        ``relative_actions``, else 0 (absolute targets, m, robot base frame)."""
        return batch["state"].float()[:, None, :] if self.config.relative_actions else 0.0

    def normalize_actions(self, actions: torch.Tensor, batch: Batch) -> torch.Tensor:
        """Action chunk (B, k, A), m -> the network's normalised units."""
        return self.action_norm(actions.float() - self.action_origin(batch))

    def denormalize_actions(self, out: torch.Tensor, batch: Batch) -> torch.Tensor:
        """The network's normalised chunk (B, k, A) -> EE targets (m, robot base frame)."""
        return self.action_norm.inverse(out.float()) + self.action_origin(batch)

    # ---- forward -------------------------------------------------------------------------------------------
    def forward(self, batch: Batch, use_posterior: bool | None = None) -> FilicOutput:
        """Normalised action chunk. Posterior latent when actions are given (and by default in training);
        sampled in training mode, its mean in eval mode; otherwise (inference) the batch's ``latent`` (B, latent_dim)
        where it has one, else z = 0 (ACT's inference)."""
        dt = self.compute_dtype
        state = self.state_norm(batch["state"].float()).to(dt)
        cue = self.cue_norm(batch["cue"].float()).to(dt) if self.cue_norm is not None else None
        b = state.shape[0]
        if use_posterior is None:
            use_posterior = self.training and "action" in batch
        mu = logvar = None
        if use_posterior:
            actions = self.normalize_actions(batch["action"], batch).to(dt)
            mu, logvar = self.encode_latent(state, actions, batch["action_is_pad"].bool())
            z = mu + (0.5 * logvar).exp() * torch.randn_like(mu) if self.training else mu
        elif "latent" in batch:
            z = batch["latent"].to(dt)
        else:
            z = torch.zeros(b, self.config.latent_dim, device=state.device, dtype=dt)
        tokens, pos, pooled = self.encode_images(batch["images"])
        if self.config.fusion_tokens == "pooled":
            keys, values = pooled + self.camera_embed[None], pooled
        else:
            keys, values = tokens + pos, tokens
        proprio = self.fusion(state, cue, keys, values)
        extra = [self.latent_proj(z)[:, None], proprio[:, None]]
        if self.motion_proj is not None and self.motion_norm is not None:
            extra.append(self.motion_proj(self.motion_norm(batch["motion"].float()).to(dt))[:, None])
        if self.time_proj is not None:
            clock = time_features(batch["time"].float(), self.config.time_periods_s)
            extra.append(self.time_proj(clock.to(dt))[:, None])
        memory = torch.cat((*extra, tokens), dim=1)
        memory_pos = torch.cat((self.extra_pos.weight[None], pos), dim=1)
        memory = self.encoder(memory, memory_pos)
        tgt = torch.zeros(b, self.config.chunk_size, self.config.hidden_dim, device=state.device, dtype=dt)
        hs = self.decoder(tgt, memory, self.query_embed.weight[None], memory_pos)
        return FilicOutput(self.action_head(hs.to(self.action_head.weight.dtype)), mu, logvar)

    def compute_loss(self, batch: Batch) -> dict[str, torch.Tensor]:
        """{"loss": l1 + beta * kl, "l1", "kl"}; batch needs "action" (B, k, A) and "action_is_pad" (B, k)."""
        return self.loss(self(batch, use_posterior=True), batch)

    def loss(self, out: FilicOutput, batch: Batch) -> dict[str, torch.Tensor]:
        """The loss of a forward output computed with the posterior (also used through a DDP wrapper)."""
        if out.mu is None or out.logvar is None:
            raise ValueError("the loss needs the posterior latent (forward with use_posterior=True)")
        target = self.normalize_actions(batch["action"], batch)
        l1 = masked_l1(out.actions, target, batch["action_is_pad"].bool(), batch.get("weight"))
        kl = kl_to_standard_normal(out.mu, out.logvar)
        return {"loss": l1 + self.config.kl_weight * kl, "l1": l1, "kl": kl}

    @torch.no_grad()
    def predict(self, batch: Batch) -> torch.Tensor:
        """De-normalised action chunk (B, k, A) with z = 0 or the batch's ``latent`` (the caller sets eval mode)."""
        return self.denormalize_actions(self(batch, use_posterior=False).actions, batch)


def time_features(time_s: torch.Tensor, periods_s: Sequence[float] = TIME_PERIODS_S) -> torch.Tensor:
    """Time since the episode's first frame (B, 1), s -> (B, 2 P): sin and cos of 2 pi t / T for each period T of
    ``periods_s`` (s; a phase, as a diffusion timestep's embedding, rather than one raw number)."""
    angles = 2.0 * math.pi * time_s / torch.tensor(tuple(periods_s), dtype=time_s.dtype, device=time_s.device)
    return torch.cat((angles.sin(), angles.cos()), dim=-1)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
