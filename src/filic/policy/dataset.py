"""Training samples from a LeRobotDataset v3.0: (observation at t, action chunk t..t+k-1 with padding mask).

Past the end of an episode the chunk repeats the last action and ``action_is_pad`` is True there (the loss
and the CVAE encoder ignore padded entries). Camera frames come from the dataset's decoded memmap cache and
are resized to the preset's size when they differ. The validation split is by episode and seeded. With
``keyframe_weight`` > 0 each sample also carries its loss ``weight`` (``keyframe_weights``), with
``motion_ticks`` > 0 the EE's recent displacement ``motion`` (``state_motion``).
"""

from __future__ import annotations

import dataclasses
import fcntl
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from filic.data.lerobot import LeRobotDataset
from filic.errors import FilicError
from filic.policy.configuration_filic import FilicConfig
from filic.policy.preprocess import resize_chw, select, stack_cameras


def _feature_dim(features: Mapping[str, Any], key: str) -> int:
    shape = features[key].get("shape") if isinstance(features[key], Mapping) else None
    if not shape:
        raise FilicError(f"feature {key!r} has no shape")
    return int(np.prod(shape))


def check_features(config: FilicConfig, features: Mapping[str, Any], what: str = "dataset") -> None:
    """FilicError (one line) when ``features`` lack an input of the config's variant or its size differs."""
    missing = [k for k in config.required_keys if k not in features]
    if missing:
        raise FilicError(
            f"{what} lacks {', '.join(missing)} needed by the {config.variant} policy"
            f" (it has {', '.join(sorted(k for k in features if k.startswith('observation')))})"
        )
    have = _feature_dim(features, config.state_key)
    if have != config.state_dim:
        raise FilicError(f"{what} has {config.state_key} of size {have}, the policy expects {config.state_dim}")
    if config.cue_key is not None:
        have = _feature_dim(features, config.cue_key)
        idx = config.cue_indices
        ok = have == config.cue_dim if idx is None else max(idx) < have
        if not ok:
            need = config.cue_dim if idx is None else f"at least {max(idx) + 1}"
            raise FilicError(f"{what} has {config.cue_key} of size {have}, the policy expects {need}")


def config_for_dataset(config: FilicConfig, features: Mapping[str, Any], cameras: list[str]) -> FilicConfig:
    """The config with input/output sizes taken from the dataset; cameras: the default pair if present, else
    every camera of the dataset (in its order)."""
    cams = config.camera_keys if all(c in cameras for c in config.camera_keys) else tuple(cameras)
    if not cams:
        raise FilicError("dataset has no camera; the FILIC policy needs at least one")
    for key in (config.state_key, config.action_key, *(k for k in [config.cue_key] if k)):
        if key not in features:
            raise FilicError(f"dataset lacks {key} needed by the {config.variant} policy")
    cue_dim = config.cue_dim
    if config.cue_key is not None:
        cue_dim = _feature_dim(features, config.cue_key)
        if config.cue_indices is not None:
            if max(config.cue_indices) >= cue_dim or min(config.cue_indices) < 0:
                raise FilicError(f"cue indices {list(config.cue_indices)} out of range for {config.cue_key}")
            cue_dim = len(config.cue_indices)
    out = dataclasses.replace(
        config,
        camera_keys=tuple(cams),
        state_dim=_feature_dim(features, config.state_key),
        action_dim=_feature_dim(features, config.action_key),
        cue_dim=cue_dim,
    )
    check_features(out, features)
    return out.validate()


def split_episodes(num_episodes: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Seeded split by episode: (train, val); val has round(fraction * n) episodes, at least 1 when n >= 2."""
    if num_episodes < 1:
        raise FilicError("dataset has no episodes")
    order = np.random.default_rng(seed).permutation(num_episodes)
    n_val = 0 if num_episodes < 2 or val_fraction <= 0 else max(1, round(val_fraction * num_episodes))
    n_val = min(n_val, num_episodes - 1)
    return sorted(int(i) for i in order[n_val:]), sorted(int(i) for i in order[:n_val])


def policy_frames(ds: LeRobotDataset, key: str, size: tuple[int, int], cache_dir: Path | None) -> np.ndarray:
    """All frames of camera ``key`` at the policy's size, uint8 (N, h, w, 3) in global index order.

    The dataset's decoded memmap when the size matches; otherwise a resized copy memory-mapped from
    ``cache_dir/<key>@<h>x<w>.u8`` (built once under a file lock, rebuilt when the frame count changes), or
    None-cache: resized at every access by :class:`ChunkDataset` (``cache_dir`` None)."""
    src = ds.cached_frames(key)
    if tuple(src.shape[1:3]) == tuple(size) or cache_dir is None:
        return src
    h, w = size
    cache_dir.mkdir(parents=True, exist_ok=True)
    path = cache_dir / f"{key}@{h}x{w}.u8"
    shape = (src.shape[0], h, w, 3)
    with open(cache_dir / f"{key}@{h}x{w}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not (path.is_file() and path.stat().st_size == int(np.prod(shape))):
                tmp = path.with_name(path.name + ".partial")
                out = np.memmap(tmp, dtype=np.uint8, mode="w+", shape=shape)
                for lo in range(0, shape[0], 256):
                    chw = torch.from_numpy(np.array(src[lo : lo + 256])).permute(0, 3, 1, 2)
                    out[lo : lo + 256] = resize_chw(chw, size).permute(0, 2, 3, 1).numpy()
                out.flush()
                del out
                os.replace(tmp, path)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return np.memmap(path, dtype=np.uint8, mode="r", shape=shape)


class ChunkDataset(Dataset[dict[str, torch.Tensor]]):
    """One sample per frame of the given episodes (see the module docstring)."""

    def __init__(
        self, ds: LeRobotDataset, episodes: list[int], config: FilicConfig, cache_dir: Path | None = None
    ) -> None:
        self.config = config
        self.ds = ds
        self.cache_dir = cache_dir
        k = config.chunk_size
        states, cues, actions, frames, chunk_idx, pad, motions, times = [], [], [], [], [], [], [], []
        offset = 0
        for e in episodes:
            cols = ds.episode(e)
            meta = ds.episode_meta(e)
            length = int(meta["length"])
            lo = int(meta["dataset_from_index"])
            states.append(select(cols[config.state_key], None).reshape(length, -1))
            if config.motion_ticks:
                motions.append(state_motion(states[-1], config.motion_ticks))
            if config.episode_time:
                times.append((np.arange(length, dtype=np.float32) / np.float32(config.fps))[:, None])
            actions.append(select(cols[config.action_key], None).reshape(length, -1))
            if config.cue_key is not None:
                cues.append(select(cols[config.cue_key].reshape(length, -1), config.cue_indices))
            frames.append(np.arange(lo, lo + length))
            t = np.arange(length)[:, None] + np.arange(k)[None, :]
            pad.append(t >= length)
            chunk_idx.append(offset + np.minimum(t, length - 1))
            offset += length
        if offset == 0:
            raise FilicError("no frames to train on")
        self.state = torch.from_numpy(np.concatenate(states))
        self.action = torch.from_numpy(np.concatenate(actions))
        self.cue = torch.from_numpy(np.concatenate(cues)) if cues else None
        self.motion = torch.from_numpy(np.concatenate(motions)) if motions else None
        self.time = torch.from_numpy(np.concatenate(times)) if times else None  # (N, 1), s since the first frame
        self.frame_index = np.concatenate(frames)
        self.chunk_index = torch.from_numpy(np.concatenate(chunk_idx))
        self.is_pad = torch.from_numpy(np.concatenate(pad))
        self.weight = keyframe_weights(actions, states, config.keyframe_weight) if config.keyframe_weight else None
        self._frames: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.frame_index)

    def relative_action_stats(self) -> dict[str, list[float]]:
        """Mean and std (m) over every sample and chunk step of a_t+i - s_t, padded steps left out."""
        offsets = (self.action[self.chunk_index] - self.state[:, None, :]).double()[~self.is_pad]
        return {"mean": offsets.mean(0).tolist(), "std": offsets.std(0).tolist()}

    def motion_stats(self) -> dict[str, list[float]]:
        """Mean and std (m) over every sample of the EE's displacement s_t - s_t-k (``motion_ticks``)."""
        if self.motion is None:
            raise FilicError("motion statistics need motion_ticks > 0")
        motion = self.motion.double()
        return {"mean": motion.mean(0).tolist(), "std": motion.std(0).tolist()}

    def frames(self) -> dict[str, np.ndarray]:
        """camera key -> (N, h, w, 3) uint8 frames at the policy's size (opened lazily)."""
        if self._frames is None:  # opened lazily, once per worker process
            self._frames = {
                key: policy_frames(self.ds, key, self.config.image_size, self.cache_dir)
                for key in self.config.camera_keys
            }
        return self._frames

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        cams = self.frames()
        g = int(self.frame_index[i])
        images = stack_cameras([cams[key][g] for key in self.config.camera_keys], self.config.image_size)
        sample = {
            "images": images,
            "state": self.state[i],
            "action": self.action[self.chunk_index[i]],
            "action_is_pad": self.is_pad[i],
        }
        if self.cue is not None:
            sample["cue"] = self.cue[i]
        if self.motion is not None:
            sample["motion"] = self.motion[i]
        if self.time is not None:
            sample["time"] = self.time[i]
        if self.weight is not None:
            sample["weight"] = self.weight[i]
        return sample


def state_motion(states: np.ndarray, ticks: int) -> np.ndarray:
    """Per frame t of one episode (T, S), s_t - s_max(t - ticks, 0): the displacement over the last ``ticks``
    frames, the first frame standing in for those before it (as ``FilicPolicy`` does at an episode's start)."""
    past = states[np.maximum(np.arange(len(states)) - ticks, 0)]
    return (states - past).astype(np.float32)


def command_changes(action: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Per frame t of one episode, |(a_t - a_t-1) - (a_t-1 - a_t-2)| (the action's units per tick): how much the
    commanded step changes, i.e. how wrong "repeat the last command's step" is. Before the episode the arm rests
    at ``start`` (s_0): a_-1 = a_-2 = s_0, so the first command counts as a change from rest."""
    padded = np.concatenate([start[None], start[None], action])
    steps = np.diff(padded, axis=0)
    return np.linalg.norm(steps[1:] - steps[:-1], axis=1)


def keyframe_weights(actions: list[np.ndarray], states: list[np.ndarray], weight: float) -> torch.Tensor:
    """Loss weight per sample (episode by episode, concatenated): 1 + weight * e_t / mean(e) (``command_changes``,
    the mean over all the given frames), so the weights average 1 + weight."""
    changes = np.concatenate([command_changes(a, s[0]) for a, s in zip(actions, states, strict=True)])
    scale = float(changes.mean())
    rel = changes / scale if scale > 0.0 else np.zeros_like(changes)
    return torch.from_numpy((1.0 + weight * rel).astype(np.float32))


class StepBatchSampler(Sampler[list[int]]):
    """Deterministic batches by step: step s of a run always sees the same indices, whatever the resume point.

    Epoch e is a permutation seeded by (seed, e), cut into global batches of ``batch_size`` (the tail is
    dropped; a dataset smaller than a batch repeats permutations). Rank r takes every world-th item of each
    global batch, as DistributedSampler shards.
    """

    def __init__(
        self, n: int, batch_size: int, seed: int, start_step: int, end_step: int, rank: int = 0, world: int = 1
    ) -> None:
        if batch_size % world:
            raise FilicError(f"batch size {batch_size} is not divisible by the {world} processes")
        self.n, self.batch, self.seed = n, batch_size, seed
        self.start, self.end, self.rank, self.world = start_step, end_step, rank, world
        self.per_epoch = max(1, n // batch_size)
        self._epoch_cache: tuple[int, np.ndarray] | None = None

    def _epoch(self, e: int) -> np.ndarray:
        if self._epoch_cache is None or self._epoch_cache[0] != e:
            rng = np.random.default_rng([self.seed, e])
            reps = -(-self.batch // self.n) if self.n < self.batch else 1
            perm = np.concatenate([rng.permutation(self.n) for _ in range(reps)])
            self._epoch_cache = (e, perm)
        return self._epoch_cache[1]

    def batch_at(self, step: int) -> list[int]:
        e, j = divmod(step, self.per_epoch)
        batch = self._epoch(e)[j * self.batch : (j + 1) * self.batch]
        return [int(i) for i in batch[self.rank :: self.world]]

    def __iter__(self) -> Iterator[list[int]]:
        for step in range(self.start, self.end):
            yield self.batch_at(step)

    def __len__(self) -> int:
        return max(0, self.end - self.start)
