"""LeRobotDataset v3.0 writer and reader (pyarrow + PyAV; the ``lerobot`` package is not needed).

Writing: ``LeRobotDatasetWriter.create(...)``, ``add_frame`` per control tick (cameras are encoded as they
arrive), ``save_episode`` commits the episode atomically, ``finalize`` at the end. Each episode has its own
data parquet and one mp4 per camera, written under ``.partial`` names and renamed; then tasks, the episodes
table (the commit point), stats.json and info.json are replaced atomically. A crash loses at most the episode
being recorded; ``LeRobotDatasetWriter.resume`` removes its leftovers and continues.

Reading: ``LeRobotDataset.open(root)`` validates the metadata; ``episode(i)`` gives the non-camera columns,
``frames(i, key)`` the decoded camera frames, ``cached_frames(key)`` all frames of a camera as a memmap.
"""

from __future__ import annotations

import copy
import fcntl
import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from filic.data import layout
from filic.data.features import (
    DEFAULT_FEATURES,
    Feature,
    from_arrow,
    is_video,
    normalize_features,
    shape_of,
    to_arrow,
)
from filic.data.meta import DatasetMeta, load_episodes, load_info, load_meta, load_tasks
from filic.data.stats import STAT_NAMES, ImageStats, Stats, aggregate, array_stats, to_json
from filic.data.video import VideoConfig, VideoEncoder, decode, decode_into, probe, quality_of, video_config
from filic.errors import FilicError
from filic.outputs import write_json

RESERVED_META = (
    "episode_index",
    "length",
    "task",
    "tasks",
    "dataset_from_index",
    "dataset_to_index",
    "duration_s",
)


def _episode_files(root: Path, info: dict[str, Any], row: dict[str, Any]) -> dict[str, Path]:
    """'data' and each camera key -> the file holding this episode."""
    files = {"data": layout.data_file(root, info, row["data/chunk_index"], row["data/file_index"])}
    for key, feature in info["features"].items():
        if is_video(feature):
            files[key] = layout.video_file(
                root, info, key, row[f"videos/{key}/chunk_index"], row[f"videos/{key}/file_index"]
            )
    return files


def _row_stats(row: dict[str, Any], features: dict[str, Feature]) -> dict[str, Stats]:
    """Per-episode statistics stored as ``stats/<key>/<name>`` columns of the episodes table."""
    out: dict[str, Stats] = {}
    for key in features:
        cols = {name: row.get(f"stats/{key}/{name}") for name in STAT_NAMES}
        if all(v is not None for v in cols.values()):
            out[key] = {n: np.asarray(v, dtype=np.int64 if n == "count" else np.float64) for n, v in cols.items()}
    return out


class LeRobotDatasetWriter:
    """Records episodes into a LeRobotDataset v3.0 folder; see the module docstring for durability."""

    def __init__(
        self,
        root: Path,
        info: dict[str, Any],
        episodes: list[dict[str, Any]],
        tasks: list[str],
        video: VideoConfig | None,
    ) -> None:
        self.root = root
        self._info = info
        self._features: dict[str, Feature] = info["features"]
        self._episodes = episodes
        self._tasks = tasks
        self._video = video or VideoConfig()
        self._video_keys = [k for k, f in self._features.items() if is_video(f)]
        self._data_keys = [k for k, f in self._features.items() if not is_video(f) and k not in DEFAULT_FEATURES]
        self._episode_stats = [_row_stats(r, self._features) for r in episodes]
        self._buffer: dict[str, list[np.ndarray]] = {}
        self._timestamps: list[float] = []
        self._frame_task: str | None = None
        self._encoders: dict[str, VideoEncoder] = {}
        self._image_stats: dict[str, ImageStats] = {}

    @property
    def video_quality(self) -> str:
        """``lossless`` or ``compact``: how this writer encodes the camera streams (``data.video``)."""
        return quality_of(self._video.pix_fmt)

    # -- opening -------------------------------------------------------------------------------------------
    @classmethod
    def create(
        cls,
        root: str | os.PathLike[str],
        fps: int,
        features: dict[str, Feature],
        robot_type: str | None = None,
        use_videos: bool = True,
        video: VideoConfig | None = None,
        chunks_size: int = layout.DEFAULT_CHUNKS_SIZE,
    ) -> LeRobotDatasetWriter:
        """Start a new dataset at ``root`` (absent or an empty folder); fps in frames per second."""
        path = Path(root)
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise FilicError(f"{path} already exists and is not empty (use LeRobotDatasetWriter.resume to continue it)")
        if isinstance(fps, bool) or not isinstance(fps, int) or fps <= 0:
            raise FilicError(f"fps must be a positive integer, got {fps!r}")
        feats = normalize_features(features)
        cameras = [k for k, f in feats.items() if is_video(f)]
        if cameras and not use_videos:
            raise FilicError(f"video features {cameras} need use_videos=True")
        info: dict[str, Any] = {
            "codebase_version": layout.CODEBASE_VERSION,
            "robot_type": robot_type,
            "total_episodes": 0,
            "total_frames": 0,
            "total_tasks": 0,
            "chunks_size": int(chunks_size),
            "data_files_size_in_mb": layout.DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": layout.VIDEO_FILES_SIZE_IN_MB,
            "fps": fps,
            "splits": {},
            "data_path": layout.DATA_PATH,
            "video_path": layout.VIDEO_PATH if use_videos else None,
            "features": feats,
        }
        try:
            (path / "meta").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise FilicError(f"cannot create dataset folder {path}: {exc.strerror}") from exc
        writer = cls(path, info, [], [], video)
        writer._write_meta(tasks_changed=True, episodes_changed=True)
        return writer

    @classmethod
    def resume(cls, root: str | os.PathLike[str], video: VideoConfig | None = None) -> LeRobotDatasetWriter:
        """Open an existing dataset to append episodes; removes leftovers of an interrupted episode."""
        path = Path(root)
        problems: list[str] = []
        info = load_info(path, problems) if path.is_dir() else None
        if info is None:
            raise FilicError(f"cannot resume {path}: {problems[0] if problems else 'not a folder'}")
        rows = load_episodes(path, info, problems)
        tasks = load_tasks(path, problems)
        if rows is None or problems:
            raise FilicError(f"cannot resume {path}: {problems[0]}")
        if len(layout.episodes_files(path)) > 1:
            raise FilicError(f"cannot resume {path}: several episodes tables (not written by FILIC)")
        if video is None:  # go on as the recording began
            recorded = [f.get("info", {}).get("video.pix_fmt") for f in info["features"].values() if is_video(f)]
            video = video_config(quality_of(recorded[0])) if recorded and recorded[0] else None
        referenced: set[Path] = set()
        for row in rows:
            for what, file in _episode_files(path, info, row).items():
                if not file.is_file():
                    raise FilicError(f"cannot resume {path}: episode {row['episode_index']} has no {what} file {file}")
                referenced.add(file.resolve())
        for top in ("data", "videos"):
            for file in sorted((path / top).rglob("*")) if (path / top).is_dir() else []:
                if file.is_file() and file.resolve() not in referenced:
                    file.unlink()
        for file in list((path / "meta").rglob("*.tmp")) + list((path / "meta").rglob("*" + layout.PARTIAL)):
            file.unlink()
        used = {t for r in rows for t in (r.get("tasks") or [])}
        missing = used - set(tasks)
        if missing:
            raise FilicError(f"cannot resume {path}: task {sorted(missing)[0]!r} is not in {layout.TASKS_PATH}")
        while tasks and tasks[-1] not in used:
            tasks.pop()
        writer = cls(path, info, rows, tasks, video)
        writer._write_meta(tasks_changed=True, episodes_changed=False)
        return writer

    # -- state ---------------------------------------------------------------------------------------------
    @property
    def num_episodes(self) -> int:
        """Committed episodes."""
        return len(self._episodes)

    @property
    def num_frames(self) -> int:
        """Committed frames."""
        return int(self._episodes[-1]["dataset_to_index"]) if self._episodes else 0

    @property
    def buffered_frames(self) -> int:
        """Frames of the episode being recorded (not yet saved)."""
        return len(self._timestamps)

    @property
    def fps(self) -> int:
        return int(self._info["fps"])

    @property
    def features(self) -> dict[str, Feature]:
        return copy.deepcopy(self._features)

    # -- recording -----------------------------------------------------------------------------------------
    def add_frame(self, frame: dict[str, Any]) -> None:
        """Buffer one frame: every feature (cameras uint8 ``(H, W, 3)`` RGB), optional "task", "timestamp".

        Camera frames are encoded at once; vectors are copied. FilicError on a missing or unknown key, a wrong
        shape or dtype, or a non-finite value (the episode's earlier frames stay buffered).
        """
        extra = set(frame) - set(self._features) - {"task", "timestamp"}
        missing = [k for k in (*self._data_keys, *self._video_keys) if k not in frame]
        if extra or missing:
            what = (f"unknown keys {sorted(extra)}" if extra else "") + (f" missing keys {missing}" if missing else "")
            raise FilicError(f"add_frame: {what.strip()}")
        n = len(self._timestamps)
        values: dict[str, np.ndarray] = {}
        for key in self._data_keys:
            feature = self._features[key]
            arr = np.array(frame[key], dtype=np.dtype(feature["dtype"]))
            shape = shape_of(feature)
            if arr.shape != shape and not (shape == (1,) and arr.shape == ()):
                raise FilicError(f"add_frame: {key} has shape {list(arr.shape)}, feature shape is {list(shape)}")
            if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                raise FilicError(f"add_frame: {key} has non-finite values at frame {n}")
            values[key] = arr.reshape(shape)
        for key in self._video_keys:
            image = frame[key]
            want = shape_of(self._features[key])
            if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != want:
                got = f"{image.dtype} {list(image.shape)}" if isinstance(image, np.ndarray) else type(image).__name__
                raise FilicError(f"add_frame: {key} must be uint8 {list(want)}, got {got}")
        stamp = float(frame["timestamp"]) if "timestamp" in frame else n / self.fps
        if not np.isfinite(stamp):
            raise FilicError(f"add_frame: timestamp is not finite at frame {n}")
        for key in self._video_keys:
            self._encoder(key).add(frame[key])
            self._image_stats.setdefault(key, ImageStats()).add(frame[key])
        for key, arr in values.items():
            self._buffer.setdefault(key, []).append(arr)
        self._timestamps.append(stamp)
        if "task" in frame:
            self._frame_task = str(frame["task"])

    def _encoder(self, key: str) -> VideoEncoder:
        if key not in self._encoders:
            h, w, _ = shape_of(self._features[key])
            final = self._episode_paths(self.num_episodes)[key]
            self._encoders[key] = VideoEncoder(layout.partial(final), w, h, self.fps, self._video)
        return self._encoders[key]

    def _episode_paths(self, episode: int) -> dict[str, Path]:
        chunk, file = divmod(episode, int(self._info["chunks_size"]))
        row: dict[str, Any] = {"data/chunk_index": chunk, "data/file_index": file}
        for key in self._video_keys:
            row[f"videos/{key}/chunk_index"] = chunk
            row[f"videos/{key}/file_index"] = file
        return _episode_files(self.root, self._info, row)

    def save_episode(self, task: str | None = None, extra: dict[str, Any] | None = None) -> int:
        """Commit the buffered frames as the next episode; returns its index.

        ``task``: the language instruction (or the last "task" given in a frame). ``extra``: JSON-able fields
        kept with the episode (returned by ``LeRobotDataset.episode_meta``).
        """
        length = len(self._timestamps)
        if length == 0:
            raise FilicError("save_episode: no frames recorded")
        task = task if task is not None else self._frame_task
        if not isinstance(task, str) or not task:
            raise FilicError("save_episode: a non-empty task string is required")
        extra = dict(extra or {})
        clash = [k for k in extra if k in RESERVED_META]
        if clash:
            raise FilicError(f"save_episode: extra keys {clash} are reserved")
        try:
            extra_json = json.dumps(extra, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise FilicError(f"save_episode: extra is not JSON-serialisable ({exc})") from exc

        e = self.num_episodes
        lo = self.num_frames
        paths = self._episode_paths(e)
        taken = {f for r in self._episodes for f in _episode_files(self.root, self._info, r).values()}
        if taken & set(paths.values()):
            raise FilicError(f"save_episode: episode {e}'s files would overwrite committed episodes")
        new_task = task not in self._tasks
        task_index = self._tasks.index(task) if not new_task else len(self._tasks)
        columns = {key: np.stack(self._buffer[key]) for key in self._data_keys}
        columns["timestamp"] = np.asarray(self._timestamps, dtype=np.float32)
        columns["frame_index"] = np.arange(length, dtype=np.int64)
        columns["episode_index"] = np.full(length, e, dtype=np.int64)
        columns["index"] = np.arange(lo, lo + length, dtype=np.int64)
        columns["task_index"] = np.full(length, task_index, dtype=np.int64)
        order = [k for k in self._features if not is_video(self._features[k])]
        table = pa.table({k: to_arrow(columns[k], self._features[k]) for k in order})
        stats = {k: array_stats(columns[k]) for k in order}
        for key in self._video_keys:
            stats[key] = self._image_stats[key].result()

        for key in self._video_keys:
            encoder = self._encoders[key]
            encoder.close()
            if encoder.frames != length:
                raise FilicError(f"save_episode: {key} has {encoder.frames} frames, data has {length}")
        layout.write_parquet_atomic(table, paths["data"])
        for key in self._video_keys:
            os.replace(self._encoders[key].path, paths[key])
        self._encoders.clear()

        chunk, file = divmod(e, int(self._info["chunks_size"]))
        row: dict[str, Any] = {
            "episode_index": e,
            "tasks": [task],
            "length": length,
            "data/chunk_index": chunk,
            "data/file_index": file,
            "dataset_from_index": lo,
            "dataset_to_index": lo + length,
        }
        for key in self._video_keys:
            row[f"videos/{key}/chunk_index"] = chunk
            row[f"videos/{key}/file_index"] = file
            row[f"videos/{key}/from_timestamp"] = 0.0
            row[f"videos/{key}/to_timestamp"] = length / self.fps
        for key, s in stats.items():
            for name in STAT_NAMES:
                row[f"stats/{key}/{name}"] = np.asarray(s[name]).tolist()
        row["meta/episodes/chunk_index"] = 0
        row["meta/episodes/file_index"] = 0
        row["extra"] = extra_json
        if new_task:
            self._tasks.append(task)
        self._episodes.append(row)
        self._episode_stats.append(stats)
        self._write_meta(tasks_changed=new_task, episodes_changed=True)
        self._reset_buffer()
        return e

    def discard_episode(self) -> None:
        """Drop the buffered frames and the partial video files of the episode being recorded."""
        for encoder in self._encoders.values():
            encoder.abort()
            encoder.path.unlink(missing_ok=True)
        self._encoders.clear()
        self._reset_buffer()

    def finalize(self) -> None:
        """Discard any unsaved frames and write the final stats.json and info.json (idempotent)."""
        self.discard_episode()
        self._write_meta(tasks_changed=False, episodes_changed=False)

    def __enter__(self) -> LeRobotDatasetWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.finalize()

    # -- internals -----------------------------------------------------------------------------------------
    def _reset_buffer(self) -> None:
        self._buffer = {}
        self._timestamps = []
        self._frame_task = None
        self._image_stats = {}

    def _base_episode_schema(self) -> pa.Schema:
        fields = [
            pa.field("episode_index", pa.int64()),
            pa.field("tasks", pa.list_(pa.string())),
            pa.field("length", pa.int64()),
            pa.field("data/chunk_index", pa.int64()),
            pa.field("data/file_index", pa.int64()),
            pa.field("dataset_from_index", pa.int64()),
            pa.field("dataset_to_index", pa.int64()),
        ]
        for key in self._video_keys:
            fields += [
                pa.field(f"videos/{key}/chunk_index", pa.int64()),
                pa.field(f"videos/{key}/file_index", pa.int64()),
                pa.field(f"videos/{key}/from_timestamp", pa.float64()),
                pa.field(f"videos/{key}/to_timestamp", pa.float64()),
            ]
        fields += [
            pa.field("meta/episodes/chunk_index", pa.int64()),
            pa.field("meta/episodes/file_index", pa.int64()),
        ]
        return pa.schema([*fields, pa.field("extra", pa.string())])

    def _write_meta(self, tasks_changed: bool, episodes_changed: bool) -> None:
        """Tasks (superset first), episodes table (the commit point), then stats.json and info.json."""
        if tasks_changed:
            layout.write_parquet_atomic(layout.tasks_table(self._tasks), self.root / layout.TASKS_PATH)
        if episodes_changed:
            table = layout.episodes_table(self._episodes, self._base_episode_schema())
            layout.write_parquet_atomic(table, self.root / layout.EPISODES_PATH)
        stats: dict[str, Stats] = {}
        if self._episode_stats:
            for key in self._features:
                parts = [s[key] for s in self._episode_stats if key in s]
                if parts:
                    stats[key] = aggregate(parts)
        write_json(self.root / layout.STATS_PATH, to_json(stats))
        self._info["total_episodes"] = self.num_episodes
        self._info["total_frames"] = self.num_frames
        self._info["total_tasks"] = len(self._tasks)
        self._info["splits"] = {"train": f"0:{self.num_episodes}"} if self._episodes else {}
        if self._episodes:
            first = _episode_files(self.root, self._info, self._episodes[0])
            for key in self._video_keys:
                if "info" not in self._features[key]:
                    self._features[key]["info"] = _video_feature_info(first[key], self._features[key], self.fps)
        write_json(self.root / layout.INFO_PATH, self._info)


def _video_feature_info(path: Path, feature: Feature, fps: int) -> dict[str, Any]:
    """The ``info`` block LeRobot keeps for a video feature."""
    found = probe(path)
    return {
        "video.height": found.height,
        "video.width": found.width,
        "video.codec": found.codec,
        "video.pix_fmt": found.pix_fmt,
        "video.is_depth_map": False,
        "video.fps": fps,
        "video.channels": int(feature["shape"][2]),
        "has_audio": False,
    }


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class LeRobotDataset:
    """Read access to a validated LeRobotDataset v3.0 folder."""

    def __init__(self, meta: DatasetMeta) -> None:
        self._meta = meta
        self._table_cache: tuple[Path, pa.Table] | None = None

    @classmethod
    def open(cls, root: str | os.PathLike[str]) -> LeRobotDataset:
        """Open and validate the metadata (and that every referenced file exists); FilicError on a problem."""
        path = Path(root)
        meta, problems = load_meta(path)
        if meta is not None:
            for row in meta.episodes:
                for what, file in _episode_files(path, meta.info, row).items():
                    if not file.is_file():
                        problems.append(f"episode {row['episode_index']}: missing {what} file {file.relative_to(path)}")
        if problems or meta is None:
            more = f" (and {len(problems) - 1} more; run 'filic dataset check {path}')" if len(problems) > 1 else ""
            raise FilicError(f"{path}: {problems[0]}{more}")
        return cls(meta)

    # -- metadata ------------------------------------------------------------------------------------------
    @property
    def root(self) -> Path:
        return self._meta.root

    @property
    def info(self) -> dict[str, Any]:
        """A copy of info.json."""
        return copy.deepcopy(self._meta.info)

    @property
    def fps(self) -> int:
        return self._meta.fps

    @property
    def robot_type(self) -> str | None:
        return self._meta.info.get("robot_type")

    @property
    def features(self) -> dict[str, Feature]:
        """key -> {"dtype", "shape" (list), "names"} (videos also "info"), default columns included."""
        return copy.deepcopy(self._meta.features)

    @property
    def num_episodes(self) -> int:
        return len(self._meta.episodes)

    @property
    def num_frames(self) -> int:
        return sum(int(r["length"]) for r in self._meta.episodes)

    @property
    def camera_keys(self) -> list[str]:
        return self._meta.video_keys

    @property
    def tasks(self) -> list[str]:
        """Task strings, position = task_index."""
        return list(self._meta.tasks)

    @property
    def stats(self) -> dict[str, dict[str, np.ndarray]]:
        """key -> mean, std, min, max (feature shape; cameras (3, 1, 1) in [0, 1]), count (frames, (1,))."""
        return {k: {n: v.copy() for n, v in s.items()} for k, s in self._meta.stats.items()}

    def _row(self, i: int) -> dict[str, Any]:
        if not 0 <= int(i) < self.num_episodes:
            raise FilicError(f"episode {i} out of range (dataset has {self.num_episodes})")
        return self._meta.episodes[int(i)]

    def episode_meta(self, i: int) -> dict[str, Any]:
        """length (frames), task, tasks, dataset_from_index, dataset_to_index, duration_s, extra fields."""
        row = self._row(i)
        extra = json.loads(row["extra"]) if row.get("extra") else {}
        tasks = list(row.get("tasks") or [])
        return {
            **extra,
            "episode_index": int(row["episode_index"]),
            "length": int(row["length"]),
            "task": tasks[0] if tasks else "",
            "tasks": tasks,
            "dataset_from_index": int(row["dataset_from_index"]),
            "dataset_to_index": int(row["dataset_to_index"]),
            "duration_s": int(row["length"]) / self.fps,
        }

    def episode_files(self, i: int) -> dict[str, Path]:
        """'data' and each camera key -> the file holding episode i."""
        return _episode_files(self.root, self._meta.info, self._row(i))

    # -- data ----------------------------------------------------------------------------------------------
    def _table(self, path: Path) -> pa.Table:
        if self._table_cache is None or self._table_cache[0] != path:
            try:
                self._table_cache = (path, pq.read_table(path))
            except Exception as exc:
                raise FilicError(f"{path.relative_to(self.root)}: unreadable parquet ({exc})") from exc
        return self._table_cache[1]

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """Every non-camera column of episode i: features ``(T, *shape)``, default columns ``(T,)``."""
        row = self._row(i)
        table = self._table(self.episode_files(i)["data"])
        length = int(row["length"])
        if table.num_rows != length or "episode_index" not in table.column_names:
            if "episode_index" not in table.column_names:
                raise FilicError(f"episode {i}: data file has no episode_index column")
            table = table.filter(pc.equal(table["episode_index"], int(row["episode_index"])))
        if table.num_rows != length:
            raise FilicError(f"episode {i}: data file has {table.num_rows} rows, episodes table says {length}")
        out: dict[str, np.ndarray] = {}
        for key, feature in self._meta.features.items():
            if is_video(feature):
                continue
            if key not in table.column_names:
                raise FilicError(f"episode {i}: data file has no column {key!r}")
            out[key] = from_arrow(table.column(key), key, feature)
        return out

    def _camera(self, key: str) -> Feature:
        if key not in self.camera_keys:
            raise FilicError(f"{key!r} is not a camera of this dataset (cameras: {self.camera_keys})")
        return self._meta.features[key]

    def frames(self, i: int, key: str) -> np.ndarray:
        """Decoded frames of camera ``key`` in episode i, uint8 ``(T, H, W, 3)`` RGB."""
        self._camera(key)
        row = self._row(i)
        path = self.episode_files(i)[key]
        start = float(row[f"videos/{key}/from_timestamp"])
        end = float(row[f"videos/{key}/to_timestamp"])
        return decode(path, self.fps, start, end, expected=int(row["length"]))

    def cached_frames(self, key: str) -> np.memmap:
        """All frames of camera ``key``, uint8 ``(num_frames, H, W, 3)`` in global index order, memory-mapped.

        Decoded once into ``root/.cache/<key>.u8`` (num_frames * H * W * 3 bytes on disk) and rebuilt when the
        videos or the episodes change; safe to call from several processes at once (file lock).
        Frames of episode i are rows ``dataset_from_index .. dataset_to_index`` of ``episode_meta(i)``.
        """
        h, w, c = shape_of(self._camera(key))
        shape = (self.num_frames, h, w, c)
        if self.num_frames == 0:
            raise FilicError("cached_frames: the dataset has no frames")
        cache = self.root / layout.CACHE_DIR
        data_path, meta_path = cache / f"{key}.u8", cache / f"{key}.json"
        stamp = self._fingerprint(key, shape)
        with _locked(cache / f"{key}.lock"):
            fresh = (
                meta_path.is_file()
                and data_path.is_file()
                and data_path.stat().st_size == int(np.prod(shape))
                and json.loads(meta_path.read_text()).get("fingerprint") == stamp
            )
            if not fresh:
                meta_path.unlink(missing_ok=True)
                tmp = layout.partial(data_path)
                out = np.memmap(tmp, dtype=np.uint8, mode="w+", shape=shape)
                for e, row in enumerate(self._meta.episodes):
                    lo, hi = int(row["dataset_from_index"]), int(row["dataset_to_index"])
                    start = float(row[f"videos/{key}/from_timestamp"])
                    end = float(row[f"videos/{key}/to_timestamp"])
                    decode_into(out[lo:hi], self.episode_files(e)[key], self.fps, start, end)
                out.flush()
                del out
                os.replace(tmp, data_path)
                write_json(meta_path, {"key": key, "shape": list(shape), "fingerprint": stamp})
        return np.memmap(data_path, dtype=np.uint8, mode="r", shape=shape)

    def _fingerprint(self, key: str, shape: tuple[int, ...]) -> str:
        parts: list[Any] = [list(shape)]
        for e, row in enumerate(self._meta.episodes):
            f = self.episode_files(e)[key]
            st = f.stat()
            parts.append(
                [
                    str(f.relative_to(self.root)),
                    st.st_size,
                    st.st_mtime_ns,
                    row["dataset_from_index"],
                    row["length"],
                ]
            )
        return hashlib.sha256(json.dumps(parts).encode()).hexdigest()[:32]

    def __len__(self) -> int:
        return self.num_frames

    def __repr__(self) -> str:
        return f"LeRobotDataset({self.root}, {self.num_episodes} episodes, {self.num_frames} frames)"
