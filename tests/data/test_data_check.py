"""`filic dataset check`: a sound dataset passes; each injected corruption is named."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from filic.cli import main as filic_main
from filic.data.check import check_dataset
from filic.data.video import VideoEncoder

CAM = "observation.images.eye_arm"


def _rewrite_column(path: Path, key: str, make: Callable[[pa.Table], pa.Array]) -> None:
    table = pq.read_table(path)
    pq.write_table(table.set_column(table.column_names.index(key), key, make(table)), path)


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _edit_json(path: Path, edit: Callable[[dict], None]) -> None:
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _write_video(path: Path, frames: int, size: int) -> None:
    enc = VideoEncoder(path, size, size, 25)
    for i in range(frames):
        enc.add(np.full((size, size, 3), 8 * i, np.uint8))
    enc.close()


def truncated_parquet(root: Path) -> None:
    _truncate(root / "data/chunk-000/file-001.parquet")


def missing_column(root: Path) -> None:
    path = root / "data/chunk-000/file-001.parquet"
    pq.write_table(pq.read_table(path).drop_columns(["observation.wrench"]), path)


def missing_info_key(root: Path) -> None:
    _edit_json(root / "meta/info.json", lambda d: d.pop("fps"))


def malformed_stats_json(root: Path) -> None:
    (root / "meta/stats.json").write_text('{"observation.state": ')


def missing_tasks_file(root: Path) -> None:
    (root / "meta/tasks.parquet").unlink()


def wrong_shape(root: Path) -> None:
    def two_values(table: pa.Table) -> pa.Array:
        flat = pa.array(np.zeros(2 * table.num_rows, np.float32))
        return pa.FixedSizeListArray.from_arrays(flat, 2)

    _rewrite_column(root / "data/chunk-000/file-002.parquet", "observation.state", two_values)


def nan_value(root: Path) -> None:
    def with_nan(table: pa.Table) -> pa.Array:
        values = np.stack(table.column("observation.wrench").to_pylist()).astype(np.float32)
        values[3, 2] = np.nan
        return pa.FixedSizeListArray.from_arrays(pa.array(values.ravel()), 6)

    _rewrite_column(root / "data/chunk-000/file-000.parquet", "observation.wrench", with_nan)


def fps_mismatch(root: Path) -> None:
    _edit_json(root / "meta/info.json", lambda d: d.update(fps=30))


def deleted_video(root: Path) -> None:
    (root / "videos/observation.images.eye_side/chunk-000/file-002.mp4").unlink()


def truncated_video(root: Path) -> None:
    _truncate(root / f"videos/{CAM}/chunk-000/file-001.mp4")


def short_video(root: Path) -> None:
    _write_video(root / f"videos/{CAM}/chunk-000/file-000.mp4", frames=5, size=32)


def wrong_video_size(root: Path) -> None:
    _write_video(root / f"videos/{CAM}/chunk-000/file-000.mp4", frames=12, size=64)


def episode_gap(root: Path) -> None:
    path = root / "meta/episodes/chunk-000/file-000.parquet"
    table = pq.read_table(path)
    pq.write_table(table.filter(pa.compute.not_equal(table["episode_index"], 1)), path)


def shifted_timestamps(root: Path) -> None:
    _rewrite_column(
        root / "data/chunk-000/file-001.parquet",
        "timestamp",
        lambda t: pa.array(t.column("timestamp").to_numpy() * 1.5, type=pa.float32()),
    )


def orphan_file(root: Path) -> None:
    (root / "data/chunk-000/file-009.parquet").write_bytes(b"junk")


CORRUPTIONS = [
    (truncated_parquet, "file-001.parquet: unreadable parquet"),
    (missing_column, "missing column 'observation.wrench'"),
    (missing_info_key, "info.json: missing key 'fps'"),
    (malformed_stats_json, "stats.json: malformed"),
    (missing_tasks_file, "tasks.parquet: missing"),
    (wrong_shape, "column 'observation.state' has 2 values a frame, feature shape is [3]"),
    (nan_value, "column 'observation.wrench' has 1 non-finite values"),
    (fps_mismatch, "timestamps do not match fps 30"),
    (fps_mismatch, "video fps 25 != info.json fps 30"),
    (deleted_video, "eye_side/chunk-000/file-002.mp4: missing file"),
    (truncated_video, "file-001.mp4"),
    (short_video, "has 5 video frames, data has 12 (frame count mismatch)"),
    (wrong_video_size, "frames are 64x64"),
    (episode_gap, "episode_index is not 0..1"),
    (shifted_timestamps, "timestamps do not match fps 25"),
    (orphan_file, "file-009.parquet: not in the episodes table"),
]


def test_sound_dataset_passes(dataset_root, capsys):
    assert check_dataset(dataset_root) == []
    assert check_dataset(dataset_root, decode_videos=False) == []
    assert filic_main(["dataset", "check", str(dataset_root)]) == 0
    assert "ok" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("corrupt", "expected"), CORRUPTIONS, ids=[f"{c.__name__}-{i}" for i, (c, _) in enumerate(CORRUPTIONS)]
)
def test_each_corruption_is_named(fresh_copy, corrupt, expected, capsys):
    root = fresh_copy()
    corrupt(root)
    problems = check_dataset(root)
    assert any(expected in p for p in problems), problems
    assert all("\n" not in p for p in problems)
    assert filic_main(["dataset", "check", str(root)]) == 1
    out = capsys.readouterr().out
    assert expected in out


def test_truncated_video_is_reported_as_unreadable(fresh_copy):
    root = fresh_copy()
    truncated_video(root)
    problems = [p for p in check_dataset(root) if "file-001.mp4" in p]
    assert problems and any(w in problems[0] for w in ("unreadable", "cannot decode", "frame count")), problems


def test_missing_folder_is_a_problem(tmp_path, capsys):
    assert check_dataset(tmp_path / "absent") == ["no such folder"]
    (tmp_path / "file").write_text("")
    assert check_dataset(tmp_path / "file") == ["not a folder"]
    assert filic_main(["dataset", "check", str(tmp_path)]) == 1
    assert "meta/info.json: missing" in capsys.readouterr().out
