"""Reading and validating the ``meta/`` folder of a LeRobotDataset v3.0.

Each loader appends one-line problems to a list instead of raising, so that ``filic dataset check`` can name
every problem at once while ``LeRobotDataset.open`` and ``resume`` turn the first one into a FilicError.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from filic.data import layout
from filic.data.features import DEFAULT_FEATURES, Feature, feature_problem, is_video
from filic.data.stats import STAT_NAMES, Stats, expected_shape, from_json

INFO_KEYS = (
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
)
EPISODE_COLUMNS = (
    "episode_index",
    "tasks",
    "length",
    "dataset_from_index",
    "dataset_to_index",
    "data/chunk_index",
    "data/file_index",
)
VIDEO_COLUMNS = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")


@dataclass
class DatasetMeta:
    """The parsed metadata; ``episodes`` are the rows of the episodes table ordered by episode_index."""

    root: Path
    info: dict[str, Any]
    features: dict[str, Feature]
    episodes: list[dict[str, Any]] = field(default_factory=list)
    tasks: list[str] = field(default_factory=list)
    stats: dict[str, Stats] = field(default_factory=dict)

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    @property
    def video_keys(self) -> list[str]:
        return [k for k, f in self.features.items() if is_video(f)]

    @property
    def data_keys(self) -> list[str]:
        return [k for k, f in self.features.items() if not is_video(f)]


def load_info(root: Path, problems: list[str]) -> dict[str, Any] | None:
    """info.json with its required keys, version, fps and well-formed features, or None."""
    path = root / layout.INFO_PATH
    if not path.is_file():
        problems.append(f"{layout.INFO_PATH}: missing")
        return None
    try:
        info = layout.read_json(path)
    except (ValueError, OSError) as exc:
        problems.append(f"{layout.INFO_PATH}: malformed JSON ({exc})")
        return None
    if not isinstance(info, dict):
        problems.append(f"{layout.INFO_PATH}: not a JSON object")
        return None
    before = len(problems)
    problems.extend(f"{layout.INFO_PATH}: missing key {k!r}" for k in INFO_KEYS if k not in info)
    if info.get("codebase_version", layout.CODEBASE_VERSION) != layout.CODEBASE_VERSION:
        problems.append(f"{layout.INFO_PATH}: codebase_version {info['codebase_version']!r}, expected 'v3.0'")
    fps = info.get("fps", 1)
    if not isinstance(fps, int | float) or isinstance(fps, bool) or fps <= 0:
        problems.append(f"{layout.INFO_PATH}: fps must be a positive number, got {fps!r}")
    features = info.get("features", {})
    if not isinstance(features, dict):
        problems.append(f"{layout.INFO_PATH}: features is not an object")
    else:
        for key in DEFAULT_FEATURES:
            if key not in features:
                problems.append(f"{layout.INFO_PATH}: missing default feature {key!r}")
        for key, spec in features.items():
            why = feature_problem(key, spec)
            if why:
                problems.append(f"{layout.INFO_PATH}: {why}")
        if any(is_video(f) for f in features.values() if isinstance(f, dict)) and not info.get("video_path"):
            problems.append(f"{layout.INFO_PATH}: video features but no video_path")
    return info if len(problems) == before else None


def load_tasks(root: Path, problems: list[str]) -> list[str]:
    """Task strings by task_index ([] and a problem when the table is missing or unreadable)."""
    path = root / layout.TASKS_PATH
    if not path.is_file():
        problems.append(f"{layout.TASKS_PATH}: missing")
        return []
    try:
        return layout.read_tasks(path)
    except Exception as exc:
        problems.append(f"{layout.TASKS_PATH}: unreadable ({_one_line(exc)})")
        return []


def load_episodes(root: Path, info: dict[str, Any], problems: list[str]) -> list[dict[str, Any]] | None:
    """Rows of the episodes table, checked for columns, index gaps, frame ranges and video windows.

    None (unusable) when the table is missing, unreadable or lacks columns; other problems keep the rows.
    """
    try:
        rows = layout.read_episodes(root)
    except FileNotFoundError:
        problems.append(f"{layout.EPISODES_PATH}: missing")
        return None
    except Exception as exc:
        problems.append(f"meta/episodes: unreadable parquet ({_one_line(exc)})")
        return None
    videos = [k for k, f in info["features"].items() if is_video(f)]
    needed = list(EPISODE_COLUMNS) + [f"videos/{k}/{c}" for k in videos for c in VIDEO_COLUMNS]
    if rows:
        missing = [c for c in needed if c not in rows[0] or any(r.get(c) is None for r in rows)]
        problems.extend(f"meta/episodes: missing column {c!r}" for c in missing)
        if missing:
            return None
    indices = [int(r["episode_index"]) for r in rows]
    if indices != list(range(len(rows))):
        gaps = sorted(set(range(max(indices, default=-1) + 1)) - set(indices))
        dups = sorted(i for i, n in Counter(indices).items() if n > 1)
        detail = (f"missing {gaps[:5]}" if gaps else "") + (f" duplicated {dups[:5]}" if dups else "")
        problems.append(f"meta/episodes: episode_index is not 0..{len(rows) - 1} ({detail.strip()})")
    fps = float(info["fps"])
    expected_from = 0
    for r in rows:
        e, length = int(r["episode_index"]), int(r["length"])
        lo, hi = int(r["dataset_from_index"]), int(r["dataset_to_index"])
        if length <= 0 or hi - lo != length:
            problems.append(f"meta/episodes: episode {e}: length {length} != to_index - from_index = {hi - lo}")
        if lo != expected_from:
            problems.append(f"meta/episodes: episode {e}: dataset_from_index {lo}, expected {expected_from}")
        expected_from = hi
        for k in videos:
            span = float(r[f"videos/{k}/to_timestamp"]) - float(r[f"videos/{k}/from_timestamp"])
            if abs(span - length / fps) > 0.5 / fps:
                problems.append(
                    f"meta/episodes: episode {e}: {k} window {span:.4f} s != {length} frames / {fps:g} fps "
                    "(fps mismatch)"
                )
    return rows


def load_stats(root: Path, features: dict[str, Feature], problems: list[str], required: bool) -> dict[str, Stats]:
    """stats.json as arrays, checked for keys, shapes and finite values (``required``: has episodes)."""
    path = root / layout.STATS_PATH
    if not path.is_file():
        if required:
            problems.append(f"{layout.STATS_PATH}: missing")
        return {}
    try:
        raw = layout.read_json(path)
        if not isinstance(raw, dict):
            raise ValueError("not a JSON object")
        stats = from_json(raw)
    except (ValueError, OSError, TypeError) as exc:
        problems.append(f"{layout.STATS_PATH}: malformed ({_one_line(exc)})")
        return {}
    if not required:
        return stats
    for key, feature in features.items():
        if key not in stats:
            problems.append(f"{layout.STATS_PATH}: missing key {key!r}")
            continue
        for name in STAT_NAMES:
            if name not in stats[key]:
                problems.append(f"{layout.STATS_PATH}: {key}: missing {name!r}")
                continue
            value = stats[key][name]
            want = (1,) if name == "count" else expected_shape(feature)
            if value.shape != want and not (name != "count" and value.size == math.prod(want)):
                problems.append(
                    f"{layout.STATS_PATH}: {key}/{name} has shape {list(value.shape)}, expected {list(want)}"
                )
            elif not np.all(np.isfinite(value)):
                problems.append(f"{layout.STATS_PATH}: {key}/{name} has non-finite values")
    return stats


def load_meta(root: Path) -> tuple[DatasetMeta | None, list[str]]:
    """Everything under ``meta/`` with its problems; the meta is None when info or episodes are unusable."""
    problems: list[str] = []
    root = Path(root)
    if not root.is_dir():  # the callers name the root
        return None, ["not a folder" if root.exists() else "no such folder"]
    info = load_info(root, problems)
    tasks = load_tasks(root, problems)
    if info is None:
        return None, problems
    episodes = load_episodes(root, info, problems)
    stats = load_stats(root, info["features"], problems, required=bool(episodes))
    if episodes is None:
        return None, problems
    meta = DatasetMeta(root=root, info=info, features=info["features"], episodes=episodes, tasks=tasks, stats=stats)
    problems.extend(totals_problems(meta))
    return meta, problems


def totals_problems(meta: DatasetMeta) -> list[str]:
    """info.json totals and task references against the episodes and tasks tables."""
    out: list[str] = []
    frames = sum(int(r["length"]) for r in meta.episodes)
    for key, actual in (
        ("total_episodes", len(meta.episodes)),
        ("total_frames", frames),
        ("total_tasks", len(meta.tasks)),
    ):
        if meta.info.get(key) != actual:
            out.append(f"{layout.INFO_PATH}: {key} {meta.info.get(key)} != {actual} in the tables")
    known = set(meta.tasks)
    for r in meta.episodes:
        unknown = [t for t in (r.get("tasks") or []) if t not in known]
        if unknown:
            out.append(f"meta/episodes: episode {r['episode_index']}: task {unknown[0]!r} not in {layout.TASKS_PATH}")
    return out


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0][:200] if text else type(exc).__name__
