"""Training data, the ``filic train`` command, resume equivalence and torchrun with 2 processes (gloo, CPU)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from policy_fixtures import TINY, tiny_set_args, write_dataset
from safetensors.torch import load_file

from filic.cli import main as cli_main
from filic.data.lerobot import LeRobotDataset
from filic.errors import FilicError
from filic.policy import train
from filic.policy.configuration_filic import make_config
from filic.policy.dataset import ChunkDataset, StepBatchSampler, config_for_dataset, split_episodes


def _train(dataset: Path, out: Path, *extra: str) -> int:
    return train.main(["--dataset", str(dataset), "--out", str(out), *tiny_set_args(), *extra])


def _log(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]


def test_chunks_pad_past_episode_end(tiny_dataset: Path) -> None:
    ds = LeRobotDataset.open(tiny_dataset)
    cfg = config_for_dataset(make_config("cpu", "pos_jt", **TINY), ds.features, ds.camera_keys)
    data = ChunkDataset(ds, [1, 2], cfg)
    ep = ds.episode(1)
    length = len(ep["action"])
    assert len(data) == length + len(ds.episode(2)["action"])
    s = data[length - 3]  # third-last frame of episode 1
    assert s["action_is_pad"].tolist() == [False] * 3 + [True] * 22
    np.testing.assert_allclose(s["action"][:3].numpy(), ep["action"][-3:])
    np.testing.assert_allclose(s["action"][3:].numpy(), np.repeat(ep["action"][-1:], 22, 0))
    np.testing.assert_allclose(s["cue"].numpy(), ep["observation.effort"][length - 3])
    np.testing.assert_allclose(data[0]["state"].numpy(), ep["observation.state"][0])
    frame = ds.frames(1, "observation.images.eye_side")[5]
    assert np.array_equal(data[5]["images"][1].permute(1, 2, 0).numpy(), frame)
    first_of_next = data[length]
    np.testing.assert_allclose(first_of_next["state"].numpy(), ds.episode(2)["observation.state"][0])


def test_resized_frames_cache(tiny_dataset: Path, tmp_path: Path) -> None:
    ds = LeRobotDataset.open(tiny_dataset)
    cfg = config_for_dataset(make_config("cpu", "pos", **{**TINY, "image_size": (16, 20)}), ds.features, ds.camera_keys)
    data = ChunkDataset(ds, [0], cfg, tmp_path / "cache")
    img = data[3]["images"]
    assert img.shape == (2, 3, 16, 20)
    assert len(list((tmp_path / "cache").glob("*.u8"))) == 2
    full = ds.frames(0, "observation.images.eye_arm")[3].astype(float)
    # channel c of camera c is constant (the goal colour): an area average keeps it
    assert abs(float(img[0, 0].float().mean()) - full[..., 0].mean()) < 3.0


def test_sampler_is_a_function_of_step_and_shards_ranks() -> None:
    full = list(StepBatchSampler(50, 8, seed=3, start_step=0, end_step=20))
    tail = list(StepBatchSampler(50, 8, seed=3, start_step=12, end_step=20))
    assert tail == full[12:]
    assert all(len(b) == 8 for b in full) and len(set(full[0]) | set(full[1])) == 16
    r0 = list(StepBatchSampler(50, 8, 3, 0, 20, rank=0, world=2))
    r1 = list(StepBatchSampler(50, 8, 3, 0, 20, rank=1, world=2))
    for a, b, g in zip(r0, r1, full):
        assert len(a) == len(b) == 4 and sorted(a + b) == sorted(g)
    small = list(StepBatchSampler(5, 8, 0, 0, 3))
    assert all(len(b) == 8 and set(b) == set(range(5)) for b in small)
    with pytest.raises(FilicError, match="not divisible"):
        StepBatchSampler(50, 7, 0, 0, 1, world=2)


def test_split_by_episode_is_seeded_and_disjoint() -> None:
    tr, va = split_episodes(20, 0.1, seed=5)
    assert (tr, va) == split_episodes(20, 0.1, seed=5)
    assert len(va) == 2 and not set(tr) & set(va) and sorted(tr + va) == list(range(20))
    assert split_episodes(20, 0.1, seed=6) != (tr, va)
    assert split_episodes(1, 0.1, 0) == ([0], [])


def test_train_writes_run_and_loss_decreases(tiny_dataset: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert (
        _train(tiny_dataset, run, "--steps", "60", "--val-every", "30", "--log-every", "5", "--variant", "pos_ef") == 0
    )
    for rel in (
        "log.jsonl",
        "loss.png",
        "metrics.json",
        "checkpoints/last",
        "checkpoints/step_000060/model.safetensors",
        "checkpoints/step_000060/config.json",
        "checkpoints/step_000060/optimizer.safetensors",
        "checkpoints/step_000060/train_state.json",
    ):
        assert (run / rel).is_file(), rel
    metrics = json.loads((run / "metrics.json").read_text())
    for key in ("variant", "preset", "steps", "final_train_loss", "final_val_loss", "seconds", "samples_per_s"):
        assert metrics[key] is not None, key
    assert (metrics["variant"], metrics["preset"], metrics["steps"]) == ("pos_ef", "cpu", 60)
    rows = [r for r in _log(run) if "loss" in r]
    assert [r["step"] for r in rows] == list(range(5, 61, 5))
    first, last = rows[0], rows[-1]
    assert last["loss"] < 0.5 * first["loss"]
    assert last["l1"] < first["l1"]
    assert [r["step"] for r in _log(run) if "val_loss" in r] == [30, 60]


def test_bf16_autocast_trains_fp32_weights(tiny_dataset: Path, tmp_path: Path) -> None:
    """--precision bf16 (the default on a CUDA GPU): the forward pass in bfloat16, the loss, optimiser and
    checkpoint in float32; it learns as the fp32 run does. auto on the CPU is fp32."""
    runs = {}
    for precision in ("bf16", "auto"):
        run = tmp_path / precision
        assert _train(tiny_dataset, run, "--steps", "40", "--val-every", "0", "--log-every", "5",
                      "--precision", precision) == 0
        runs[precision] = run
    metrics = {k: json.loads((r / "metrics.json").read_text()) for k, r in runs.items()}
    assert metrics["bf16"]["precision"] == "bf16" and metrics["auto"]["precision"] == "fp32"
    weights = load_file(str(runs["bf16"] / "checkpoints" / "step_000040" / "model.safetensors"))
    assert {str(t.dtype) for t in weights.values() if t.is_floating_point()} == {"torch.float32"}
    rows = {k: [x for x in _log(r) if "loss" in x] for k, r in runs.items()}
    assert rows["bf16"][-1]["loss"] < 0.5 * rows["bf16"][0]["loss"]
    # the same batches and initial weights: the bf16 run's losses follow the fp32 run's, not merely go down
    assert rows["bf16"][0]["loss"] == pytest.approx(rows["auto"][0]["loss"], rel=0.05)
    assert rows["bf16"][-1]["loss"] == pytest.approx(rows["auto"][-1]["loss"], rel=0.5)


def test_precision_is_checked_in_one_line() -> None:
    assert train.resolve_precision("auto", torch.device("cpu")) == "fp32"
    with pytest.raises(FilicError, match="--precision must be one of"):
        train.resolve_precision("fp16", torch.device("cpu"))


def test_resume_equals_uninterrupted_run(tiny_dataset: Path, tmp_path: Path) -> None:
    args = ("--steps", "12", "--val-every", "0", "--log-every", "3", "--variant", "pos_jt", "--seed", "4",
            "--set", "image_shift_px=2")  # the resumed run must draw the same shifts
    assert _train(tiny_dataset, tmp_path / "a", *args) == 0
    assert _train(tiny_dataset, tmp_path / "b", *args[:1], "7", *args[2:]) == 0
    assert train.main(["--dataset", str(tiny_dataset), "--out", str(tmp_path / "b"), "--steps", "12", "--resume"]) == 0
    a = load_file(str(tmp_path / "a/checkpoints/step_000012/model.safetensors"))
    b = load_file(str(tmp_path / "b/checkpoints/step_000012/model.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] - b[k]).abs().max().item() <= 1e-6, k
    ta = load_file(str(tmp_path / "a/checkpoints/step_000012/train_weights.safetensors"))  # the cpu preset has EMA
    tb = load_file(str(tmp_path / "b/checkpoints/step_000012/train_weights.safetensors"))
    assert all((ta[k] - tb[k]).abs().max().item() <= 1e-6 for k in ta)
    assert any((ta[k] - a[k]).abs().max().item() > 1e-6 for k in ta)  # served weights are the average
    oa = load_file(str(tmp_path / "a/checkpoints/step_000012/optimizer.safetensors"))
    ob = load_file(str(tmp_path / "b/checkpoints/step_000012/optimizer.safetensors"))
    assert all((oa[k] - ob[k]).abs().max().item() <= 1e-6 for k in oa)
    la = [r["loss"] for r in _log(tmp_path / "a") if "loss" in r]
    lb = [r["loss"] for r in _log(tmp_path / "b") if "loss" in r]
    assert len(lb) == len(la) == 4 and np.allclose(la, lb, rtol=1e-6)
    ma = json.loads((tmp_path / "a/metrics.json").read_text())
    mb = json.loads((tmp_path / "b/metrics.json").read_text())
    assert ma["final_train_loss"] == pytest.approx(mb["final_train_loss"], rel=1e-6)
    assert mb["resumed_from_step"] == 7


def test_train_errors_are_one_line(tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    no_wrench = write_dataset(tmp_path / "nw", episodes=2, length=6, drop="observation.wrench")
    code = cli_main(
        [
            "train",
            "--dataset",
            str(no_wrench),
            "--out",
            str(tmp_path / "r1"),
            "--variant",
            "pos_ef",
            *tiny_set_args(),
            "--steps",
            "2",
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and "observation.wrench" in err and "\n" not in err
    with pytest.raises(FilicError, match=r"holds no checkpoint|does not exist"):
        train.main(["--dataset", str(tiny_dataset), "--out", str(tmp_path / "r2"), "--resume"])
    assert _train(tiny_dataset, tmp_path / "r3", "--steps", "2", "--val-every", "0") == 0
    with pytest.raises(FilicError, match="already holds"):
        _train(tiny_dataset, tmp_path / "r3", "--steps", "2")
    with pytest.raises(FilicError, match="differs"):
        train.main(["--dataset", str(tiny_dataset), "--out", str(tmp_path / "r3"), "--resume", "--variant", "pos"])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_torchrun_two_processes_gloo(tiny_dataset: Path, tmp_path: Path) -> None:
    run = tmp_path / "ddp"
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc_per_node=2",
        "--master_addr=127.0.0.1",
        f"--master_port={_free_port()}",
        "-m",
        "filic",
        "train",
        "--dataset",
        str(tiny_dataset),
        "--out",
        str(run),
        "--steps",
        "4",
        "--log-every",
        "2",
        "--val-every",
        "0",
        "--variant",
        "pos",
        "--device",
        "cpu",
        *tiny_set_args(),
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["world_size"] == 2 and metrics["steps"] == 4
    assert [r["step"] for r in _log(run) if "loss" in r] == [2, 4]  # one writer only
    assert (run / "checkpoints/step_000004/model.safetensors").is_file()
    assert proc.stdout.count("filic train:") == 1


def test_training_keeps_the_recordings_simulation_settings(tmp_path: Path) -> None:
    """A FILIC recording's camera model, inner-loop friction feed-forward and wrench estimator go into the
    checkpoint's config, so that `filic eval` renders and runs the loop as the demonstrations were made; other
    datasets add nothing."""
    import shutil

    from filic.data.collection import collection_path
    from filic.policy import checkpoint as ckpt

    root = write_dataset(tmp_path / "ds", episodes=3, length=12)
    plain = tmp_path / "plain"
    shutil.copytree(root, plain)
    collection_path(root).write_text(json.dumps({"attempts": [{"attempt": 0}], "camera_supersample": 2,
                                                 "friction_compensation": 0.8,
                                                 "estimator": "momentum_observer", "block_height_m": 0.003,
                                                 "compliance_decoupling": True, "payload_kg": 0.2,
                                                 "tare_load": True, "load_feedforward": True,
                                                 "tare_settle_s": 0.5}))
    for ds, run in ((root, tmp_path / "run"), (plain, tmp_path / "run_plain")):
        assert _train(ds, run, "--steps", "2", "--val-every", "2", "--log-every", "1") == 0
    extra = ckpt.load_config(ckpt.resolve(tmp_path / "run")).extra
    assert extra["camera_supersample"] == 2 and extra["friction_compensation"] == 0.8
    assert extra["estimator"] == "momentum_observer" and extra["block_height_m"] == 0.003
    assert extra["compliance_decoupling"] is True and extra["payload_kg"] == 0.2 and extra["tare_load"] is True
    assert extra["load_feedforward"] is True and extra["tare_settle_s"] == 0.5
    extra = ckpt.load_config(ckpt.resolve(tmp_path / "run_plain")).extra
    assert not {"camera_supersample", "friction_compensation", "estimator", "block_height_m",
                "compliance_decoupling", "payload_kg", "tare_load", "load_feedforward", "tare_settle_s"} & set(extra)
