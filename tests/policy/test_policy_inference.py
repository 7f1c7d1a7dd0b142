"""FilicPolicy: load from a run, one tick = preprocessing + forward + ensembling, torch vs ONNX backends."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import onnx
import pytest
import torch
from policy_fixtures import TINY, tiny_set_args

from filic.data.lerobot import LeRobotDataset
from filic.errors import FilicError
from filic.policy import train
from filic.policy.configuration_filic import FilicConfig, make_config
from filic.policy.export import export_onnx
from filic.policy.inference import FilicPolicy
from filic.policy.modeling_filic import FilicModel

KEYS = ("observation.state", "observation.effort", "observation.wrench")


@pytest.fixture(scope="module")
def tiny_run(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("policy_run") / "run"
    args = ["--dataset", str(tiny_dataset), "--out", str(run), "--steps", "15", "--val-every", "0", *tiny_set_args()]
    assert train.main(args) == 0
    return run


def _episode_obs(ds_root: Path, episode: int = 0) -> list[dict[str, Any]]:
    ds = LeRobotDataset.open(ds_root)
    cols = ds.episode(episode)
    frames = {k: ds.frames(episode, k) for k in ds.camera_keys}
    n = len(cols["action"])
    return [{**{k: cols[k][t] for k in KEYS}, **{k: frames[k][t] for k in frames}} for t in range(n)]


def _offline_ensemble(chunks: np.ndarray, m: float) -> np.ndarray:
    k = chunks.shape[1]
    out = []
    for t in range(len(chunks)):
        preds = np.stack([chunks[s, t - s] for s in range(max(0, t - k + 1), t + 1)])
        w = np.exp(-m * np.arange(len(preds)))
        out.append((w[:, None] * preds).sum(0) / w.sum())
    return np.stack(out)


def test_act_is_forward_plus_temporal_ensembling(tiny_run: Path, tiny_dataset: Path) -> None:
    policy = FilicPolicy.load(tiny_run, backend="torch")
    assert policy.variant == "pos_ef" and policy.backend == "torch"
    assert policy.required_keys == (
        "observation.state",
        "observation.wrench",
        "observation.images.eye_arm",
        "observation.images.eye_side",
    )
    obs = _episode_obs(tiny_dataset)
    chunks = np.stack([policy.predict_chunk(o) for o in obs])
    assert chunks.shape == (len(obs), 25, 3)
    policy.reset()
    acted = np.stack([policy.act(o) for o in obs])
    np.testing.assert_allclose(acted, _offline_ensemble(chunks, 0.01), rtol=1e-6, atol=1e-9)
    policy.reset()
    np.testing.assert_allclose(policy.act(obs[0]), chunks[0, 0], rtol=1e-6)
    # the output is in dataset units (EE target, m): near the recorded targets, not normalised values
    assert np.all(np.abs(acted - np.stack([o["observation.state"] for o in obs])) < 0.5)


def test_action_steps_execute_the_chunk_open_loop(tiny_run: Path, tiny_dataset: Path) -> None:
    """action_steps=n: ticks 0..n-1 are the first chunk's targets 0..n-1 whatever the observations; tick n runs
    the policy again on its own observation; reset drops the rest of the chunk."""
    obs = _episode_obs(tiny_dataset)
    policy = FilicPolicy.load(tiny_run, backend="torch", ensemble=False, action_steps=4)
    chunks = [policy.predict_chunk(o) for o in obs[:6]]
    acted = np.stack([policy.act(o) for o in obs[:6]])
    np.testing.assert_allclose(acted[:4], chunks[0][:4], rtol=1e-6)
    np.testing.assert_allclose(acted[4:6], chunks[4][:2], rtol=1e-6)
    assert not np.allclose(chunks[0][1], chunks[1][0])  # open loop is not the receding horizon here
    policy.reset()
    np.testing.assert_allclose(policy.act(obs[3]), chunks[3][0], rtol=1e-6)
    receding = FilicPolicy.load(tiny_run, backend="torch", ensemble=False)
    np.testing.assert_allclose(np.stack([receding.act(o) for o in obs[:3]]), np.stack([c[0] for c in chunks[:3]]),
                               rtol=1e-6)
    for bad in (0, 26):
        with pytest.raises(FilicError, match="action steps"):
            FilicPolicy.load(tiny_run, backend="torch", ensemble=False, action_steps=bad)
    with pytest.raises(FilicError, match="ensembling"):
        FilicPolicy.load(tiny_run, backend="torch", ensemble=True, action_steps=2)


def test_onnx_backend_matches_torch(tiny_run: Path, tiny_dataset: Path) -> None:
    torch_policy = FilicPolicy.load(tiny_run, backend="torch")
    onnx_policy = FilicPolicy.load(tiny_run, backend="onnx")
    assert onnx_policy.backend == "onnx" and FilicPolicy.load(tiny_run).backend == "onnx"  # auto on CPU
    for o in _episode_obs(tiny_dataset, 1)[:4]:
        np.testing.assert_allclose(onnx_policy.predict_chunk(o), torch_policy.predict_chunk(o), atol=1e-5)
    q = FilicPolicy.load(tiny_run, backend="onnx", quantize=True)
    o = _episode_obs(tiny_dataset, 1)[0]
    std = q.model.action_norm.std.numpy()
    assert np.max(np.abs(q.predict_chunk(o) - torch_policy.predict_chunk(o)) / std) < 0.5


def test_compiled_torch_backend_matches_eager(tiny_run: Path, tiny_dataset: Path) -> None:
    eager = FilicPolicy.load(tiny_run, backend="torch")
    compiled = FilicPolicy.load(tiny_run, backend="torch", compile=True)  # compiles in the constructor
    assert compiled.compiled and not eager.compiled
    with torch._dynamo.config.patch(error_on_recompile=True):  # compiled once, for exactly what act() passes
        for o in _episode_obs(tiny_dataset, 1)[:3]:
            np.testing.assert_allclose(compiled.predict_chunk(o), eager.predict_chunk(o), atol=1e-5)


def test_camera_frames_of_another_size_are_resized(tiny_run: Path, tiny_dataset: Path) -> None:
    policy = FilicPolicy.load(tiny_run, backend="torch")
    o = _episode_obs(tiny_dataset)[2]
    big = {**o}
    for k in ("observation.images.eye_arm", "observation.images.eye_side"):
        big[k] = np.repeat(np.repeat(o[k], 2, axis=0), 2, axis=1)  # 64x80, same content
    np.testing.assert_allclose(policy.predict_chunk(big), policy.predict_chunk(o), atol=0.05)
    assert policy.inputs(big)["images"].shape == (1, 2, 3, 32, 40)


def test_pos_variant_graph_has_no_cue_input(tmp_path: Path) -> None:
    model = FilicModel(make_config("cpu", "pos", **TINY)).eval()
    path = export_onnx(model, tmp_path / "pos.onnx")
    names = [i.name for i in onnx.load(str(path)).graph.input]
    assert names == ["images", "state", "latent"]


def test_relative_actions_train_serve_and_export(tiny_dataset: Path, tmp_path: Path) -> None:
    """``relative_actions``: the network predicts a_t+i - s_t, normalised with that offset's statistics, and
    serving adds the EE position back (torch and ONNX alike)."""
    from filic.policy.dataset import ChunkDataset, split_episodes

    run = tmp_path / "rel"
    args = ["--dataset", str(tiny_dataset), "--out", str(run), "--steps", "3", "--val-every", "0",
            *tiny_set_args(), "--set", "relative_actions=true"]
    assert train.main(args) == 0
    policy = FilicPolicy.load(run, backend="torch", ensemble=False)
    model = policy.model
    assert model.config.relative_actions
    ds = LeRobotDataset.open(tiny_dataset)
    train_eps, _ = split_episodes(ds.num_episodes, 0.1, 0)
    stats = ChunkDataset(ds, train_eps, model.config).relative_action_stats()
    np.testing.assert_allclose(model.action_norm.mean.numpy(), stats["mean"], atol=1e-6)
    np.testing.assert_allclose(model.action_norm.std.numpy(), np.maximum(stats["std"], 1e-2), atol=1e-6)
    assert np.all(np.abs(stats["mean"]) < 0.05)  # offsets, not positions (the EE is near x = 0.3 m)
    # the EE position is added back exactly: with a silent head the chunk is s_t + mean, wherever the EE is
    with torch.no_grad():
        model.action_head.weight.zero_()
        model.action_head.bias.zero_()
    o = _episode_obs(tiny_dataset)[0]
    shifted = {**o, "observation.state": o["observation.state"] + np.float32(0.01)}
    for obs in (o, shifted):
        np.testing.assert_allclose(policy.predict_chunk(obs)[0], obs["observation.state"] + stats["mean"], atol=1e-6)
    # the ONNX graph serves the same chunks as torch
    onnx_policy = FilicPolicy.load(run, backend="onnx", ensemble=False)
    torch_policy = FilicPolicy.load(run, backend="torch", ensemble=False)
    for obs in _episode_obs(tiny_dataset, 1)[:3]:
        np.testing.assert_allclose(onnx_policy.predict_chunk(obs), torch_policy.predict_chunk(obs), atol=1e-5)


def test_motion_ticks_train_serve_and_export(tiny_dataset: Path, tmp_path: Path) -> None:
    """``motion_ticks``: the samples carry s_t - s_t-k (the episode's first state before it), normalised with the
    training split's statistics; serving keeps the states ``act`` saw (queued ticks too) and computes the same
    displacement; torch and ONNX agree; a policy without it keeps ACT's inputs."""
    from filic.policy.dataset import ChunkDataset, split_episodes, state_motion

    states = np.arange(12, dtype=np.float32).reshape(4, 3)
    np.testing.assert_array_equal(state_motion(states, 2), [[0] * 3, [3] * 3, [6] * 3, [6] * 3])
    run = tmp_path / "motion"
    args = ["--dataset", str(tiny_dataset), "--out", str(run), "--steps", "3", "--val-every", "0",
            *tiny_set_args(), "--set", "motion_ticks=3"]
    assert train.main(args) == 0
    policy = FilicPolicy.load(run, backend="torch", ensemble=False, action_steps=2)
    model = policy.model
    assert model.config.motion_ticks == 3 and model.motion_norm is not None
    ds = LeRobotDataset.open(tiny_dataset)
    train_eps, _ = split_episodes(ds.num_episodes, 0.1, 0)
    chunks = ChunkDataset(ds, train_eps, model.config)
    stats = chunks.motion_stats()
    np.testing.assert_allclose(model.motion_norm.mean.numpy(), stats["mean"], atol=1e-6)
    np.testing.assert_allclose(model.motion_norm.std.numpy(), np.maximum(stats["std"], 1e-4), atol=1e-6)
    ep = ds.episode(train_eps[0])["observation.state"]
    np.testing.assert_allclose(chunks[5]["motion"].numpy(), ep[5] - ep[2], atol=1e-7)
    obs = _episode_obs(tiny_dataset)[:6]
    seen = []
    original = policy.predict_chunk
    policy.predict_chunk = lambda o: (seen.append(policy.inputs(o)["motion"][0].copy()), original(o))[1]  # type: ignore[method-assign]
    for o in obs:  # forward passes at ticks 0, 2, 4 (two targets each); ticks 1, 3, 5 are served from the queue
        policy.act(o)
    s = np.array([o["observation.state"] for o in obs])
    np.testing.assert_allclose(seen, [s[0] - s[0], s[2] - s[0], s[4] - s[1]], atol=1e-7)
    policy.reset()
    assert np.all(policy.inputs(obs[4])["motion"] == 0.0)  # a new episode: no motion yet
    _onnx_serves_as_torch(run, obs[:4], "motion")
    plain = FilicModel(make_config("cpu", "pos_ef", **TINY))
    assert plain.motion_proj is None and plain.extra_pos.num_embeddings == 2


def test_episode_time_train_serve_and_export(tiny_dataset: Path, tmp_path: Path) -> None:
    """``episode_time``: the samples carry the frame's time since the episode's first (s); serving counts the
    ticks ``act`` served (queued ones too) and ``reset`` restarts the clock; the time changes the chunk (a stuck
    observation no longer gives the same target for ever); torch and ONNX agree; a policy without it keeps ACT's
    inputs."""
    from filic.policy.dataset import ChunkDataset, split_episodes
    from filic.policy.modeling_filic import TIME_PERIODS_S, time_features

    features = time_features(torch.tensor([[0.0], [0.25]]))
    assert features.shape == (2, 2 * len(TIME_PERIODS_S))
    np.testing.assert_allclose(features[0].numpy(), [0.0] * len(TIME_PERIODS_S) + [1.0] * len(TIME_PERIODS_S))
    assert features[1, 0].item() == pytest.approx(0.0, abs=1e-6) and features[1, 1].item() == pytest.approx(1.0)
    run = tmp_path / "time"
    args = ["--dataset", str(tiny_dataset), "--out", str(run), "--steps", "3", "--val-every", "0",
            *tiny_set_args(), "--set", "episode_time=true"]
    assert train.main(args) == 0
    policy = FilicPolicy.load(run, backend="torch", ensemble=False, action_steps=2)
    model = policy.model
    assert model.config.episode_time and model.time_proj is not None and model.extra_pos.num_embeddings == 3
    ds = LeRobotDataset.open(tiny_dataset)
    train_eps, _ = split_episodes(ds.num_episodes, 0.1, 0)
    chunks = ChunkDataset(ds, train_eps, model.config)
    assert chunks[5]["time"].item() == pytest.approx(5 / model.config.fps)
    obs = _episode_obs(tiny_dataset)[:6]
    seen = []
    original = policy.predict_chunk
    policy.predict_chunk = lambda o: (seen.append(policy.inputs(o)["time"][0, 0]), original(o))[1]  # type: ignore[method-assign]
    for o in obs:  # forward passes at ticks 0, 2, 4 (two targets each); ticks 1, 3, 5 are served from the queue
        policy.act(o)
    np.testing.assert_allclose(seen, [0.0, 2 / 25, 4 / 25], atol=1e-7)
    policy.reset()
    assert policy.inputs(obs[4])["time"][0, 0] == 0.0  # a new episode: its clock starts again
    policy.predict_chunk = original  # type: ignore[method-assign]
    at_start = policy.predict_chunk(obs[0])
    for _ in range(11):
        policy.act(obs[0])  # the same observation, ten ticks on
    assert not np.allclose(policy.predict_chunk(obs[0]), at_start, atol=1e-6)
    _onnx_serves_as_torch(run, obs[:4], "time")
    # a clock limit: the time read runs on to the limit (s) and stays there; a negative one is refused
    held = FilicPolicy.load(run, backend="torch", ensemble=False, action_steps=1, clock_limit_s=2 / 25)
    read, chunk_of = [], held.predict_chunk
    held.predict_chunk = lambda o: (read.append(held.inputs(o)["time"][0, 0]), chunk_of(o))[1]  # type: ignore[method-assign]
    for o in obs:
        held.act(o)
    np.testing.assert_allclose(read, [0.0, 1 / 25, 2 / 25, 2 / 25, 2 / 25, 2 / 25], atol=1e-7)
    with pytest.raises(FilicError, match="clock limit"):
        FilicPolicy.load(run, backend="torch", clock_limit_s=-1.0)
    plain = FilicModel(make_config("cpu", "pos_ef", **TINY))
    assert plain.time_proj is None and plain.extra_pos.num_embeddings == 2
    with pytest.raises(FilicError, match="reads no clock"):  # a limit for a policy without the clock
        FilicPolicy(plain, backend="torch", clock_limit_s=7.0)
    # other periods: as many features, a checkpoint keeps them; none <= 0 s
    slow = make_config("cpu", "pos_ef", **TINY, episode_time=True, time_periods_s=[16, 32, 64])
    assert FilicModel(slow).time_proj.in_features == 6  # type: ignore[union-attr]
    assert FilicConfig.from_dict(slow.to_dict()).time_periods_s == (16, 32, 64)
    np.testing.assert_allclose(time_features(torch.tensor([[8.0]]), (16.0,)).numpy(), [[0.0, -1.0]], atol=1e-6)
    assert model.config.time_periods_s == TIME_PERIODS_S  # the default, and that of checkpoints before the field
    for bad in ([], [0.0], ["a"]):
        with pytest.raises(FilicError, match="time_periods_s"):
            make_config("cpu", "pos_ef", time_periods_s=bad)


def _onnx_serves_as_torch(run: Path, obs: list[dict[str, Any]], input_name: str) -> None:
    """Both backends, fed the same ticks through ``act``, give the same chunks; the ONNX graph has the input."""
    onnx_policy = FilicPolicy.load(run, backend="onnx", ensemble=False)
    torch_policy = FilicPolicy.load(run, backend="torch", ensemble=False)
    for o in obs:
        onnx_policy.act(o)
        torch_policy.act(o)
        np.testing.assert_allclose(onnx_policy.predict_chunk(o), torch_policy.predict_chunk(o), atol=1e-5)
    assert input_name in [i.name for i in onnx.load(str(onnx_policy._run.path)).graph.input]


def test_latent_episode_draws_once_per_episode_and_exports(tiny_dataset: Path, tmp_path: Path) -> None:
    """``latent="episode"``: ``reset(seed)`` draws z from N(0, I), the same for the same seed, kept for every tick
    of the episode and fed to the decoder (the chunk differs from z = 0's); ``zero`` feeds zeros whatever the seed;
    torch and ONNX agree on a drawn z; an unknown mode is refused."""
    run = tmp_path / "latent"
    args = ["--dataset", str(tiny_dataset), "--out", str(run), "--steps", "3", "--val-every", "0",
            *tiny_set_args(), "--set", "kl_weight=0.001"]
    assert train.main(args) == 0
    obs = _episode_obs(tiny_dataset)[:4]
    zero = FilicPolicy.load(run, backend="torch", ensemble=False)
    zero.reset(seed=3)
    assert np.all(zero.inputs(obs[0])["latent"] == 0.0)
    drawn = FilicPolicy.load(run, backend="torch", ensemble=False, latent="episode")
    drawn.reset(seed=3)
    z = drawn.inputs(obs[0])["latent"].copy()
    assert z.shape == (1, drawn.config.latent_dim) and np.std(z) > 0.3
    for o in obs:
        drawn.act(o)
    np.testing.assert_array_equal(drawn.inputs(obs[3])["latent"], z)  # one z for the whole episode
    assert not np.allclose(drawn.predict_chunk(obs[0]), zero.predict_chunk(obs[0]), atol=1e-6)
    drawn.reset(seed=4)
    assert not np.allclose(drawn.inputs(obs[0])["latent"], z)
    drawn.reset(seed=3)
    np.testing.assert_array_equal(drawn.inputs(obs[0])["latent"], z)
    onnx_policy = FilicPolicy.load(run, backend="onnx", ensemble=False, latent="episode")
    onnx_policy.reset(seed=3)
    np.testing.assert_allclose(onnx_policy.predict_chunk(obs[1]), drawn.predict_chunk(obs[1]), atol=1e-5)
    assert "latent" in [i.name for i in onnx.load(str(onnx_policy._run.path)).graph.input]
    with pytest.raises(FilicError, match="unknown latent mode"):
        FilicPolicy.load(run, backend="torch", latent="sampled")
