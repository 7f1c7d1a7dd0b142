"""Durability: a crash mid-episode loses only that episode; resume cleans up and continues."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pyarrow.parquet as pq
import pytest

from filic.data.check import check_dataset
from filic.data.layout import tasks_table
from filic.data.lerobot import LeRobotDataset, LeRobotDatasetWriter
from filic.errors import FilicError

CRASHING_RECORDER = textwrap.dedent(
    """
    import os, sys
    import numpy as np
    from filic.data.lerobot import LeRobotDatasetWriter

    features = {
        "observation.state": {"dtype": "float32", "shape": [3], "names": ["x", "y", "z"]},
        "observation.images.eye_arm": {"dtype": "video", "shape": [16, 16, 3], "names": None},
    }
    w = LeRobotDatasetWriter.create(sys.argv[1], fps=25, features=features)
    for e in range(3):
        for i in range(10 if e < 2 else 60):
            w.add_frame({"observation.state": np.full(3, 100 * e + i, np.float32),
                         "observation.images.eye_arm": np.full((16, 16, 3), 4 * i, np.uint8)})
            if e == 2 and i == 50:
                os._exit(3)  # killed mid-episode: no cleanup, encoders left open
        w.save_episode(task="peg")
    """
)


def test_resume_after_a_killed_recorder_keeps_completed_episodes(tmp_path):
    root = tmp_path / "ds"
    proc = subprocess.run([sys.executable, "-c", CRASHING_RECORDER, str(root)], capture_output=True, timeout=60)
    assert proc.returncode == 3, proc.stderr.decode()
    leftovers = list((root / "videos").rglob("*.partial"))
    assert leftovers, "the killed recorder should leave a partial video behind"
    assert any("leftover" in p or "not in the episodes table" in p for p in check_dataset(root))

    w = LeRobotDatasetWriter.resume(root)
    assert w.num_episodes == 2 and w.num_frames == 20
    assert not any(p.exists() for p in leftovers)
    assert check_dataset(root) == []
    for i in range(5):
        w.add_frame(
            {
                "observation.state": np.full(3, 900 + i, np.float32),
                "observation.images.eye_arm": np.full((16, 16, 3), 50, np.uint8),
            }
        )
    assert w.save_episode(task="peg") == 2
    w.finalize()

    ds = LeRobotDataset.open(root)
    assert [ds.episode_meta(e)["length"] for e in range(3)] == [10, 10, 5]
    np.testing.assert_array_equal(ds.episode(1)["observation.state"][:, 0], 100 + np.arange(10))
    np.testing.assert_array_equal(ds.episode(2)["observation.state"][:, 0], 900 + np.arange(5))
    np.testing.assert_array_equal(ds.episode(2)["index"], 20 + np.arange(5))
    assert ds.frames(2, "observation.images.eye_arm").shape == (5, 16, 16, 3)
    assert check_dataset(root) == []


def test_resume_repairs_an_interrupted_commit(fresh_copy, synth):
    """Crashes between renaming episode 3's files and the episodes table, and between the table and info."""
    root = fresh_copy()
    orphan_data = root / "data/chunk-000/file-003.parquet"
    orphan_data.write_bytes((root / "data/chunk-000/file-002.parquet").read_bytes())
    orphan_video = root / f"videos/{synth.CAMERAS[0]}/chunk-000/file-003.mp4"
    orphan_video.write_bytes(b"half an mp4")
    (root / "data/chunk-000/file-004.parquet.partial").write_bytes(b"partial")
    (root / "meta/stats.json.tmp").write_text("{")
    info = json.loads((root / "meta/info.json").read_text())
    info["total_episodes"], info["total_frames"] = 2, sum(synth.LENGTHS[:2])
    (root / "meta/info.json").write_text(json.dumps(info))
    pq.write_table(
        tasks_table([*dict.fromkeys(synth.TASKS), "a task of the lost episode"]), root / "meta/tasks.parquet"
    )
    problems = check_dataset(root)
    assert any("total_episodes 2 != 3" in p for p in problems)
    assert any("file-003.parquet" in p for p in problems)
    with pytest.raises(FilicError, match="total_episodes"):
        LeRobotDataset.open(root)

    w = LeRobotDatasetWriter.resume(root)
    assert w.num_episodes == 3
    assert not orphan_data.exists() and not orphan_video.exists()
    assert not (root / "meta/stats.json.tmp").exists()
    assert check_dataset(root) == []
    ds = LeRobotDataset.open(root)
    assert ds.tasks == list(dict.fromkeys(synth.TASKS))
    assert ds.num_frames == sum(synth.LENGTHS)
    w.finalize()


def test_discard_and_finalize_drop_unsaved_frames(tmp_path, synth):
    root = tmp_path / "ds"
    w = LeRobotDatasetWriter.create(root, fps=synth.FPS, features=synth.FEATURES)
    long = synth.make_episode(40, 0)
    for i in range(35):
        w.add_frame({k: v[i] for k, v in long.items()})
    assert list(root.rglob("*.partial")), "videos are encoded while recording"
    w.discard_episode()
    assert w.buffered_frames == 0 and not list(root.rglob("*.partial"))
    ep = synth.make_episode(6, 0)
    synth.record(w, ep, "peg")
    for i in range(3):
        w.add_frame({k: v[i] for k, v in ep.items()})
    w.finalize()
    assert not list(root.rglob("*.partial"))
    assert w.num_episodes == 1
    assert check_dataset(root) == []
    assert LeRobotDataset.open(root).num_frames == 6


def test_resume_refuses_a_damaged_dataset(fresh_copy, tmp_path):
    with pytest.raises(FilicError, match="cannot resume"):
        LeRobotDatasetWriter.resume(tmp_path / "nothing")
    root = fresh_copy()
    (root / "data/chunk-000/file-001.parquet").unlink()
    with pytest.raises(FilicError, match="episode 1"):
        LeRobotDatasetWriter.resume(root)


def test_resume_keeps_the_video_quality_the_recording_began_with(tmp_path):
    from filic.data.video import probe, video_config
    from filic.teleop.collect import dataset_features, open_writer

    root = tmp_path / "ds"
    w = open_writer(root, (16, 16), "lossless")
    frame = {k: np.zeros(v["shape"], np.uint8 if v["dtype"] == "video" else np.float32)
             for k, v in dataset_features((16, 16)).items()}
    for _ in range(3):
        w.add_frame(frame)
    w.save_episode(task="peg")
    w.finalize()
    resumed = LeRobotDatasetWriter.resume(root)
    assert resumed.video_quality == "lossless"
    for _ in range(3):
        resumed.add_frame(frame)
    resumed.save_episode(task="peg")
    resumed.finalize()
    videos = sorted((root / "videos").rglob("*.mp4"))
    assert len(videos) == 2 * 2 and {probe(v).pix_fmt for v in videos} == {video_config("lossless").pix_fmt}
    with pytest.raises(FilicError, match="recorded with lossless video, not compact"):
        open_writer(root, (16, 16), "compact")
    assert open_writer(tmp_path / "new", (16, 16), None).video_quality == "compact"
