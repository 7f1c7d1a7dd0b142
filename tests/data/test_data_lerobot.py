"""LeRobotDataset v3.0 writer/reader: round trip, layout, stats, frame cache, independent readers."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from filic.data.lerobot import LeRobotDataset, LeRobotDatasetWriter
from filic.errors import FilicError


def test_non_image_columns_round_trip_exactly(dataset_root, episodes, synth):
    ds = LeRobotDataset.open(dataset_root)
    offset = 0
    task_of = {t: i for i, t in enumerate(dict.fromkeys(synth.TASKS))}
    for e, ep in enumerate(episodes):
        got = ds.episode(e)
        n = len(ep["action"])
        for key, want in ep.items():
            if key in synth.CAMERAS:
                assert key not in got
                continue
            assert got[key].dtype == want.dtype, key
            assert got[key].shape == want.shape, key
            np.testing.assert_array_equal(got[key], want, err_msg=key)
        np.testing.assert_array_equal(got["timestamp"], (np.arange(n) / synth.FPS).astype(np.float32))
        np.testing.assert_array_equal(got["frame_index"], np.arange(n))
        np.testing.assert_array_equal(got["episode_index"], np.full(n, e))
        np.testing.assert_array_equal(got["index"], np.arange(offset, offset + n))
        np.testing.assert_array_equal(got["task_index"], np.full(n, task_of[synth.TASKS[e]]))
        offset += n


def test_decoded_frames_are_close_and_complete(dataset_root, episodes, synth):
    ds = LeRobotDataset.open(dataset_root)
    for e, ep in enumerate(episodes):
        for key in synth.CAMERAS:
            frames = ds.frames(e, key)
            assert frames.dtype == np.uint8
            assert frames.shape == ep[key].shape
            err = np.abs(frames.astype(np.int16) - ep[key].astype(np.int16))
            # yuv420p halves chroma resolution: a few levels of error on 32x32 colour gradients at crf 20
            assert err.mean() < 4.5, (e, key, err.mean())
            assert np.percentile(err, 99) <= 20, (e, key)


def test_metadata_and_layout(dataset_root, synth):
    ds = LeRobotDataset.open(dataset_root)
    assert ds.fps == synth.FPS
    assert ds.num_episodes == len(synth.LENGTHS)
    assert ds.num_frames == sum(synth.LENGTHS) == len(ds)
    assert ds.camera_keys == list(synth.CAMERAS)
    assert ds.robot_type == "airbot_play"
    assert ds.tasks == ["insert the peg into the hole", "wipe the table"]
    for key, spec in synth.FEATURES.items():
        assert ds.features[key]["dtype"] == spec["dtype"]
        assert ds.features[key]["shape"] == spec["shape"]
        assert ds.features[key]["names"] == spec["names"]
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert key in ds.features
    meta = ds.episode_meta(1)
    assert meta["length"] == synth.LENGTHS[1]
    assert meta["task"] == synth.TASKS[1]
    assert meta["corrective"] is True and meta["seed"] == 1
    assert ds.episode_meta(0)["corrective"] is False
    assert meta["dataset_from_index"] == synth.LENGTHS[0]
    assert meta["duration_s"] == pytest.approx(synth.LENGTHS[1] / synth.FPS)

    info = json.loads((dataset_root / "meta/info.json").read_text())
    for key in (
        "codebase_version",
        "fps",
        "features",
        "total_episodes",
        "total_frames",
        "total_tasks",
        "chunks_size",
        "data_files_size_in_mb",
        "video_files_size_in_mb",
        "data_path",
        "video_path",
        "robot_type",
        "splits",
    ):
        assert key in info, key
    assert info["codebase_version"] == "v3.0"
    assert info["total_episodes"] == 3 and info["total_frames"] == sum(synth.LENGTHS) and info["total_tasks"] == 2
    assert info["splits"] == {"train": "0:3"}
    assert info["features"][synth.CAMERAS[0]]["info"]["video.codec"] in ("h264", "mpeg4")
    assert info["features"][synth.CAMERAS[0]]["info"]["video.pix_fmt"] == "yuv420p"

    tasks = pq.read_table(dataset_root / "meta/tasks.parquet").to_pydict()
    assert tasks == {"task_index": [0, 1], "task": ["insert the peg into the hole", "wipe the table"]}
    rows = pq.read_table(dataset_root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [r["episode_index"] for r in rows] == [0, 1, 2]
    for col in (
        "tasks",
        "length",
        "dataset_from_index",
        "dataset_to_index",
        "data/chunk_index",
        "data/file_index",
        "meta/episodes/chunk_index",
        "meta/episodes/file_index",
    ):
        assert col in rows[0], col
    for cam in synth.CAMERAS:
        for col in ("chunk_index", "file_index", "from_timestamp", "to_timestamp"):
            assert f"videos/{cam}/{col}" in rows[0]
        span = rows[2][f"videos/{cam}/to_timestamp"] - rows[2][f"videos/{cam}/from_timestamp"]
        assert span == pytest.approx(synth.LENGTHS[2] / synth.FPS)
    assert rows[1]["stats/observation.state/mean"] is not None
    for e in range(3):
        assert (dataset_root / f"data/chunk-000/file-{e:03d}.parquet").is_file()
        for cam in synth.CAMERAS:
            assert (dataset_root / f"videos/{cam}/chunk-000/file-{e:03d}.mp4").is_file()


def test_stats_match_numpy(dataset_root, episodes, synth):
    ds = LeRobotDataset.open(dataset_root)
    stats = ds.stats
    total = sum(synth.LENGTHS)
    for key in synth.FEATURES:
        if key in synth.CAMERAS:
            continue
        x = np.concatenate([ep[key] for ep in episodes]).astype(np.float64)
        np.testing.assert_allclose(stats[key]["mean"], x.mean(axis=0), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(stats[key]["std"], x.std(axis=0), rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(stats[key]["min"], x.min(axis=0))
        np.testing.assert_array_equal(stats[key]["max"], x.max(axis=0))
        assert stats[key]["count"].tolist() == [total]
    for key in synth.CAMERAS:
        px = np.concatenate([ep[key] for ep in episodes]).reshape(-1, 3).astype(np.float64) / 255.0
        assert stats[key]["mean"].shape == (3, 1, 1)
        np.testing.assert_allclose(stats[key]["mean"].ravel(), px.mean(axis=0), rtol=1e-9)
        np.testing.assert_allclose(stats[key]["std"].ravel(), px.std(axis=0), rtol=1e-9)
        np.testing.assert_allclose(stats[key]["min"].ravel(), px.min(axis=0))
        np.testing.assert_allclose(stats[key]["max"].ravel(), px.max(axis=0))
        assert stats[key]["count"].tolist() == [total]
    fi = np.concatenate([np.arange(n) for n in synth.LENGTHS]).astype(np.float64)
    np.testing.assert_allclose(stats["frame_index"]["mean"], [fi.mean()])
    np.testing.assert_allclose(stats["frame_index"]["std"], [fi.std()])


def test_cached_frames_equal_decoded_and_rebuild_when_stale(fresh_copy, synth):
    root = fresh_copy()
    ds = LeRobotDataset.open(root)
    key = synth.CAMERAS[1]
    cache = ds.cached_frames(key)
    assert isinstance(cache, np.memmap)
    assert cache.shape == (sum(synth.LENGTHS), synth.H, synth.W, 3)
    np.testing.assert_array_equal(cache, np.concatenate([ds.frames(e, key) for e in range(ds.num_episodes)]))
    meta_file = root / ".cache" / f"{key}.json"
    first = meta_file.stat().st_mtime_ns
    ds.cached_frames(key)
    assert meta_file.stat().st_mtime_ns == first, "a fresh cache must not be rebuilt"
    video = root / f"videos/{key}/chunk-000/file-001.mp4"
    os.utime(video, ns=(video.stat().st_atime_ns, video.stat().st_mtime_ns + 10**9))
    again = LeRobotDataset.open(root).cached_frames(key)
    assert json.loads(meta_file.read_text())["fingerprint"] != ""
    assert meta_file.stat().st_mtime_ns != first, "a stale cache must be rebuilt"
    np.testing.assert_array_equal(again, cache)


def test_rerun_lerobot_reader_parses_our_dataset(dataset_root, synth):
    """rerun's own LeRobot v3 reader (independent implementation) reads every episode and camera."""
    reader_mod = pytest.importorskip("rerun.experimental")
    reader = reader_mod.LeRobotReader(dataset_root)
    assert reader.version == "v3"
    assert reader.episodes() == [0, 1, 2]
    frames: dict[str, set[int]] = {}
    for chunk in reader.stream(1).to_chunks():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "frame_index" in names and any(n.endswith(("Scalars:scalars", "VideoStream:sample")) for n in names):
            frames.setdefault(chunk.entity_path, set()).update(batch.column(names.index("frame_index")).to_pylist())
    expected = set(range(synth.LENGTHS[1]))
    assert frames["/observation.state"] == expected
    assert frames["/observation.wrench"] == expected
    for cam in synth.CAMERAS:
        assert frames[f"/{cam}"] == expected, cam


def test_lerobot_package_loads_our_dataset(dataset_root, episodes, synth):
    lerobot_dataset = pytest.importorskip("lerobot.datasets.lerobot_dataset")
    ds = lerobot_dataset.LeRobotDataset("local/filic_test", root=dataset_root)
    assert ds.num_episodes == 3
    assert ds.num_frames == sum(synth.LENGTHS)
    item = ds[synth.LENGTHS[0] + 2]
    np.testing.assert_allclose(np.asarray(item["observation.state"]), episodes[1]["observation.state"][2])
    assert tuple(item[synth.CAMERAS[0]].shape) == (3, synth.H, synth.W)


def test_writer_rejects_bad_input(tmp_path, synth):
    with pytest.raises(FilicError, match="even"):
        LeRobotDatasetWriter.create(
            tmp_path / "odd",
            fps=25,
            features={"cam": {"dtype": "video", "shape": [33, 32, 3], "names": None}},
        )
    with pytest.raises(FilicError, match="fps"):
        LeRobotDatasetWriter.create(tmp_path / "fps", fps=0, features=synth.FEATURES)
    w = LeRobotDatasetWriter.create(tmp_path / "ds", fps=25, features=synth.FEATURES)
    ep = synth.make_episode(3, 0)
    frame = {k: v[0] for k, v in ep.items()}
    w.add_frame(frame)
    bad_frames = [
        ({**frame, "observation.typo": np.zeros(3)}, "unknown"),
        ({k: v for k, v in frame.items() if k != "observation.wrench"}, "missing"),
        ({**frame, "observation.state": np.zeros(4)}, "shape"),
        ({**frame, "observation.wrench": np.array([0, 0, np.nan, 0, 0, 0])}, "non-finite"),
        ({**frame, synth.CAMERAS[0]: frame[synth.CAMERAS[0]].astype(np.float32)}, "uint8"),
        ({**frame, synth.CAMERAS[0]: np.zeros((32, 30, 3), np.uint8)}, "uint8"),
    ]
    for bad, message in bad_frames:
        with pytest.raises(FilicError, match=message):
            w.add_frame(bad)
    assert w.buffered_frames == 1, "a rejected frame must not disturb the buffered ones"
    with pytest.raises(FilicError, match="reserved"):
        w.save_episode(task="t", extra={"length": 3})
    with pytest.raises(FilicError, match="JSON"):
        w.save_episode(task="t", extra={"bad": object()})
    with pytest.raises(FilicError, match="task"):
        w.save_episode()
    assert w.save_episode(task="t") == 0
    with pytest.raises(FilicError, match="no frames"):
        w.save_episode(task="t")
    w.finalize()
    with pytest.raises(FilicError, match="not empty"):
        LeRobotDatasetWriter.create(tmp_path / "ds", fps=25, features=synth.FEATURES)
    assert LeRobotDataset.open(tmp_path / "ds").num_episodes == 1


def test_open_rejects_what_is_not_a_dataset(tmp_path):
    with pytest.raises(FilicError) as err:
        LeRobotDataset.open(tmp_path)
    assert "\n" not in str(err.value) and "info.json" in str(err.value)
    with pytest.raises(FilicError) as err:
        LeRobotDataset.open(tmp_path / "absent")
    assert str(err.value) == f"{tmp_path / 'absent'}: no such folder"  # the path once


def test_task_from_frames_and_empty_dataset_is_valid(tmp_path):
    features = {"observation.state": {"dtype": "float32", "shape": [2], "names": ["a", "b"]}}
    root = tmp_path / "ds"
    w = LeRobotDatasetWriter.create(root, fps=10, features=features, use_videos=False)
    assert LeRobotDataset.open(root).num_episodes == 0
    for i in range(4):
        w.add_frame({"observation.state": [i, -i], "task": "from frames"})
    w.save_episode()
    w.finalize()
    ds = LeRobotDataset.open(root)
    assert ds.episode_meta(0)["task"] == "from frames"
    assert ds.camera_keys == []
    np.testing.assert_array_equal(ds.episode(0)["observation.state"][:, 1], [0, -1, -2, -3])
    assert Path(root / "meta/info.json").is_file()
