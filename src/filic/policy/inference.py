"""Running a trained FILIC policy at 25 Hz: ``FilicPolicy.load(run_or_checkpoint)``, ``reset()``, ``act(obs)``.

One tick = validate and stack the observation (camera frames uint8 (H, W, 3), resized if the camera differs
from the policy's size), one forward pass at batch 1, temporal ensembling of the chunk -> the next EE target
(A,), same units and frame as the dataset's ``action`` (EE position in m, robot base frame).

The CVAE latent (``latent``): ``zero`` is ACT's inference, z = 0, the prior's mean, every tick; ``episode``
(beyond the paper) draws z once per episode from the prior N(0, I) at ``reset(seed)`` (z = 0 until the first
reset) and keeps it, so that a
policy whose demonstrations choose among several ways (a blind search's first direction) commits to one of them
rather than averaging them. It only matters where training kept the latent in use (a small ``kl_weight``: at
ACT's 10 the KL falls to ~1e-5 nats within 30 steps here and the decoder ignores z).

Backends: ``torch`` (fp32, or ``precision="bf16"``: body cast to bfloat16 with channels-last convolutions,
normalisers and action head kept float32; fast on AMX / AVX512-BF16 CPUs; the model passed in is converted;
``compile=True`` adds ``torch.compile`` with Inductor's freezing: weights pre-packed for oneDNN once, BatchNorm
folded, element-wise ops fused, and on CPU a C++ wrapper around the kernels; it compiles for the policy's
input shapes at construction, tens of seconds, cached by Inductor across processes),
``onnx`` (onnxruntime on the exported graph, optionally int8-quantised), ``auto`` (onnx on CPU when
onnxruntime imports, else torch).
"""

from __future__ import annotations

import logging
import os
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from filic.errors import FilicError
from filic.policy import checkpoint as ckpt
from filic.policy.configuration_filic import LATENT_MODES, FilicConfig
from filic.policy.dataset import check_features
from filic.policy.ensembling import TemporalEnsembler
from filic.policy.export import cached_onnx, input_names
from filic.policy.modeling_filic import FilicModel
from filic.policy.preprocess import resize_chw, select

log = logging.getLogger(__name__)
BACKENDS = ("torch", "onnx", "auto")


class _TorchRunner:
    def __init__(self, model: FilicModel, device: torch.device, compile: bool = False) -> None:
        self.model = model.to(device).eval()
        self.device = device
        self.forward: Any = model.predict
        if compile:
            self.forward = torch.compile(model.predict, dynamic=False)

    def __call__(self, inputs: dict[str, np.ndarray]) -> np.ndarray:
        batch = {k: torch.from_numpy(v).to(self.device) for k, v in inputs.items()}
        with torch.inference_mode():
            out = self.forward(batch)
        return out.float().cpu().numpy()[0]


def _inductor_options(device: torch.device) -> Any:
    """Inductor's settings for the one compilation, read when a graph is compiled (so only the compiling call
    needs them; patching them on every tick cost 24 us):

    - freezing: weights as constants, pre-packed for oneDNN, BatchNorm folded. Set through the config itself:
      ``torch.compile(options={"freezing": True})`` leaves the weights unpacked (measured with torch 2.15:
      aten::addmm instead of mkldnn::_linear_pointwise, 1.5x slower at batch 1);
    - on CPU also a C++ wrapper (the graph's kernels called from generated C++, no Python between them):
      ``paper`` preset, 240x320, bf16, one run of 4 interleaved rounds of 50 ticks, p50 33.1 -> 30.5 ms, p95
      36.5 -> 32.8 ms, results identical. Not used: Inductor's autotuned C++ GEMM templates
      (``max_autotune``), a further 2 ms there, gave wrong results for the ``cpu`` preset in fp32 (0.62
      action std off eager; torch 2.15)."""
    from torch._inductor import config as inductor_config

    options: dict[str, Any] = {"freezing": True}
    if device.type == "cpu":
        options["cpp_wrapper"] = True
    return inductor_config.patch(**options)


class _OnnxRunner:
    def __init__(self, path: Path, names: list[str], num_threads: int | None) -> None:
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        if num_threads:
            opts.intra_op_num_threads = num_threads
            opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        self.names = names
        self.path = path

    def __call__(self, inputs: dict[str, np.ndarray]) -> np.ndarray:
        out = self.session.run(["actions"], {k: inputs[k] for k in self.names})[0]
        return np.asarray(out)[0]


class FilicPolicy:
    """A loaded policy; ``act`` is one 25 Hz tick. Not thread-safe (it holds the ensembling state).

    ``ensemble``: ACT's temporal ensembling of every chunk that covers the tick (a forward pass per tick).
    Otherwise ``action_steps`` (LeRobot's ``n_action_steps``): each forward pass's chunk gives the next
    ``action_steps`` ticks' targets, executed open loop; 1 is a receding horizon (a forward pass per tick)."""

    def __init__(
        self,
        model: FilicModel,
        backend: str = "auto",
        num_threads: int | None = None,
        device: str = "cpu",
        precision: str = "fp32",
        quantize: bool = False,
        cache_dir: Path | None = None,
        ensemble: bool = True,
        compile: bool = False,
        action_steps: int = 1,
        latent: str = "zero",
        clock_limit_s: float | None = None,
    ) -> None:
        if clock_limit_s is not None and not clock_limit_s >= 0:
            raise FilicError(f"the clock limit must be a time of at least 0 s, got {clock_limit_s}")
        if latent not in LATENT_MODES:
            raise FilicError(f"unknown latent mode {latent!r} (choose from {', '.join(LATENT_MODES)})")
        if backend not in BACKENDS:
            raise FilicError(f"unknown backend {backend!r} (choose from {', '.join(BACKENDS)})")
        if precision not in ("fp32", "bf16"):
            raise FilicError(f"unknown precision {precision!r} (fp32 or bf16)")
        self.model = model.eval()
        self.config: FilicConfig = model.config
        if clock_limit_s is not None and not self.config.episode_time:
            raise FilicError("a clock limit only applies to policies trained with the episode clock (episode_time); "
                             "this one reads no clock")
        dev = torch.device(device)
        backend = auto_backend(dev) if backend == "auto" else backend
        if num_threads is not None and dev.type == "cpu":
            torch.set_num_threads(num_threads)
        self.backend = backend
        self.quantized = quantize and backend == "onnx"
        self.precision = precision if backend == "torch" else ("int8" if self.quantized else "fp32")
        if backend == "onnx":
            path = cached_onnx(model, cache_dir, quantize=quantize)
            self._run: Any = _OnnxRunner(path, input_names(model), num_threads)
        else:
            if precision == "bf16":
                model.for_inference(torch.bfloat16, channels_last=dev.type == "cpu")
            self._run = _TorchRunner(model, dev, compile=compile)
        self.compiled = compile and backend == "torch"
        if not 1 <= action_steps <= self.config.chunk_size:
            raise FilicError(f"action steps must be in 1..{self.config.chunk_size} (the chunk), got {action_steps}")
        if ensemble and action_steps != 1:
            raise FilicError("temporal ensembling runs the policy every tick: action steps must be 1 with it")
        self.ensembler = TemporalEnsembler(self.config.chunk_size, self.config.temporal_ensemble_coeff)
        self.ensemble = ensemble
        self.action_steps = action_steps
        self._queue: list[np.ndarray] = []  # the chunk's targets still to execute (action_steps > 1)
        # the states of this episode's last motion_ticks + 1 ticks (``motion_ticks``), oldest first
        self._states: deque[np.ndarray] = deque(maxlen=self.config.motion_ticks + 1)
        self._ticks = 0  # the ticks ``act`` has served this episode (``episode_time``)
        self.clock_limit_s = clock_limit_s  # ``episode_time``: the time read stops here (s; None: it runs on)
        self.latent = latent
        self._z = np.zeros((1, self.config.latent_dim), np.float32)  # this episode's CVAE latent
        if self.compiled:
            self._compile_now()

    def _compile_now(self) -> None:
        """Compile for this policy's input shapes now, so that no 25 Hz tick pays for it."""
        cfg = self.config
        h, w = cfg.image_size
        obs: dict[str, Any] = {key: np.zeros((h, w, 3), np.uint8) for key in cfg.camera_keys}
        obs[cfg.state_key] = np.zeros(cfg.state_dim)
        if cfg.cue_key is not None:
            obs[cfg.cue_key] = np.zeros(max(cfg.cue_indices) + 1 if cfg.cue_indices else cfg.cue_dim)
        dummy = self.inputs(obs)  # the very layout (strides included) that act() hands to the compiled graph
        log.info("compiling the %s policy with torch.compile (tens of seconds, once per process)", cfg.preset)
        try:
            with _inductor_options(self._run.device):  # the only compilation: act() gets this layout (tested)
                self._run(dummy)
        except Exception as exc:  # Inductor needs a working C++ compiler; say so in one line
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise FilicError(f"torch.compile failed ({first}); run without compile or install a C++ compiler") from exc

    # ---- construction -------------------------------------------------------------------------------------
    @classmethod
    def load(cls, path: str | os.PathLike[str], backend: str = "auto", **kwargs: Any) -> FilicPolicy:
        """From a run folder (its last checkpoint), its ``checkpoints`` folder, or a step folder."""
        if backend not in BACKENDS:
            raise FilicError(f"unknown backend {backend!r} (choose from {', '.join(BACKENDS)})")
        step_dir = ckpt.resolve(path)
        model = ckpt.load_model(step_dir)
        kwargs.setdefault("cache_dir", step_dir)
        return cls(model, backend=backend, **kwargs)

    # ---- description --------------------------------------------------------------------------------------
    @property
    def variant(self) -> str:
        return self.config.variant

    @property
    def required_keys(self) -> tuple[str, ...]:
        return self.config.required_keys

    @property
    def fps(self) -> float:
        return self.config.fps

    def check_features(self, features: Mapping[str, Any], what: str = "environment") -> None:
        """FilicError when a dataset's or environment's features lack this policy's inputs."""
        check_features(self.config, features, what)

    # ---- running ------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (clears the temporal ensemble, the open-loop queue, the motion history and the
        episode's clock); with ``latent="episode"`` draw its z from N(0, I), seeded by ``seed`` (None: fresh)."""
        self.ensembler.reset()
        self._queue.clear()
        self._states.clear()
        self._ticks = 0
        if self.latent == "episode":
            self._z = np.random.default_rng(seed).standard_normal((1, self.config.latent_dim)).astype(np.float32)

    def inputs(self, obs: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Validated batch-1 arrays for the backend: images uint8 (1, n, 3, h, w), state, cue float32 (1, .), and
        with ``motion_ticks`` the motion (1, S): the state minus the oldest that ``act`` kept (this one's, if
        none); with ``episode_time`` the time (1, 1), s: this tick's since the episode's first (0 before ``act``;
        held at ``clock_limit_s`` once past it);
        the latent (1, latent_dim): the episode's z (zeros unless ``latent="episode"``)."""
        cfg = self.config
        missing = [k for k in self.required_keys if k not in obs]
        if missing:
            raise FilicError(f"observation lacks {', '.join(missing)} needed by the {cfg.variant} policy")
        frames = []
        for key in cfg.camera_keys:
            img = obs[key]
            if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                got = f"{img.dtype} {list(img.shape)}" if isinstance(img, np.ndarray) else type(img).__name__
                raise FilicError(f"observation {key} must be uint8 (H, W, 3), got {got}")
            frames.append(img)
        shapes = {f.shape for f in frames}
        if len(shapes) == 1:
            chw = torch.from_numpy(np.ascontiguousarray(np.stack(frames))).permute(0, 3, 1, 2)
            images = resize_chw(chw, cfg.image_size)
        else:
            images = torch.stack([resize_chw(torch.from_numpy(f).permute(2, 0, 1), cfg.image_size) for f in frames])
        out = {"images": np.ascontiguousarray(images.numpy())[None]}
        out["state"] = self._vector(obs, cfg.state_key, None, cfg.state_dim)
        if cfg.cue_key is not None:
            out["cue"] = self._vector(obs, cfg.cue_key, cfg.cue_indices, cfg.cue_dim)
        if cfg.motion_ticks:
            out["motion"] = out["state"] - (self._states[0] if self._states else out["state"])
        if cfg.episode_time:
            t = max(self._ticks - 1, 0) / cfg.fps
            out["time"] = np.array([[t if self.clock_limit_s is None else min(t, self.clock_limit_s)]], np.float32)
        out["latent"] = self._z
        return out

    @staticmethod
    def _vector(obs: Mapping[str, Any], key: str, indices: Any, dim: int) -> np.ndarray:
        try:
            raw = np.array(obs[key], dtype=np.float32).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise FilicError(f"observation {key} is not numeric") from exc
        if indices is not None and raw.size > max(indices):
            raw = raw[list(indices)]
        if raw.size != dim:
            raise FilicError(f"observation {key} has {raw.size} values, the policy expects {dim}")
        if not np.all(np.isfinite(raw)):
            raise FilicError(f"observation {key} has non-finite values")
        return select(raw, None)[None]

    @property
    def needs_frames(self) -> bool:
        """Whether the next ``act`` runs a forward pass and so reads the camera frames (with ``action_steps`` > 1
        the ticks between serve queued targets and read only the state)."""
        return not self._queue

    def predict_chunk(self, obs: Mapping[str, Any]) -> np.ndarray:
        """The raw action chunk (k, A) for this observation (no ensembling)."""
        return np.asarray(self._run(self.inputs(obs)), dtype=np.float64)

    def act(self, obs: Mapping[str, Any]) -> np.ndarray:
        """One policy tick: the next EE target (A,), ensembled, or the next of the chunk's ``action_steps``.
        Call it every tick, as it keeps the state history of ``motion_ticks`` and the episode's clock
        (``episode_time``), also on ticks served from the queue; ``reset`` at each episode's start."""
        if self.config.motion_ticks:
            self._states.append(self._vector(obs, self.config.state_key, None, self.config.state_dim))
        self._ticks += 1
        if self._queue:
            return self._queue.pop(0)
        chunk = self.predict_chunk(obs)
        if self.ensemble:
            return self.ensembler.update(chunk)
        self._queue = list(chunk[1:self.action_steps])
        return chunk[0]


def auto_backend(device: torch.device | str = "cpu") -> str:
    """The backend ``auto`` resolves to: onnx on CPU when onnxruntime imports, torch otherwise."""
    return "onnx" if torch.device(device).type == "cpu" and _has_onnxruntime() else "torch"


def _has_onnxruntime() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True
