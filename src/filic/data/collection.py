"""The collection record ``meta/filic_collection.json``: FILIC's own note beside a LeRobotDataset it recorded.

It keeps every attempt of ``filic collect`` (saved or not), the seed, the plant profile, the estimator and the
camera model the frames were rendered with. Datasets FILIC did not record have none; readers say so with None.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from filic.data.protocol import LoopProtocol
from filic.errors import FilicError

COLLECTION_PATH = "meta/filic_collection.json"


def collection_path(root: Path) -> Path:
    """Where the record of the dataset at ``root`` lives."""
    return Path(root) / COLLECTION_PATH


def load_collection(root: Path) -> dict[str, Any]:
    """The record of ``root`` (``{"attempts": []}`` when there is none yet); FilicError when it is corrupt."""
    path = collection_path(root)
    if not path.exists():
        return {"attempts": []}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise FilicError(f"corrupt {path}: {exc.msg}") from exc
    if not isinstance(data, dict) or not isinstance(data.get("attempts"), list):
        raise FilicError(f"corrupt {path}: no attempts list")
    return data


def camera_supersample_of(record: dict[str, Any]) -> int:
    """Camera samples per pixel of a record, or of a policy config's ``extra`` copied from one (one from before
    the setting was point-sampled: 1)."""
    return int(record.get("camera_supersample", 1))


# The wrist camera's vertical field of view (deg) of recordings from before the setting was recorded
LEGACY_WRIST_FOVY_DEG = 75.0


def wrist_fovy_of(record: dict[str, Any]) -> float:
    """The wrist camera's vertical field of view (deg) a recording, or a policy config's ``extra`` copied from one,
    was rendered with (75 for those from before the setting)."""
    return float(record.get("wrist_fovy_deg", LEGACY_WRIST_FOVY_DEG))


def recorded_expert_search(record: dict[str, Any]) -> str:
    """How a recording's scripted expert searched on the face (``filic.teleop.expert.EXPERT_SEARCHES``); records
    from before the setting searched "direct"."""
    return str(record.get("expert_search", "direct"))


def recorded_expert_overrides(record: dict[str, Any]) -> dict[str, Any]:
    """The scripted expert's settings a recording changed from ``filic.teleop.expert.ExpertConfig``'s defaults
    (``filic collect --expert-set``, field: value); {} for records without any."""
    return dict(record.get("expert_overrides") or {})


def recorded_expert_version(record: dict[str, Any]) -> int:
    """The scripted expert's version (``filic.teleop.expert.EXPERT_VERSION``) a recording's demonstrations
    were made with; 1 for those from before the setting."""
    return int(record.get("expert_version", 1))


def recorded_command_noise_tau(record: dict[str, Any]) -> float:
    """The time constant (s) of a recording's DART noise (``filic collect --command-noise-tau-s``); 0 (a new draw
    each tick) for those from before the setting."""
    return float(record.get("command_noise_tau_s") or 0.0)


def early_touch_cue(record: dict[str, Any]) -> bool:
    """Whether a recording's touch events came from the version-1 expert under DART noise, whose force-only cue
    fired in the air, up to a second before the peg touched (``filic experiment estimators``)."""
    return float(record.get("command_noise_m") or 0.0) > 0 and recorded_expert_version(record) < 2


def check_protocol_flags(command_noise_mm: float | None, command_noise_tau_s: float | None = None) -> None:
    """FilicError on a ``--command-noise-mm`` outside 0..10 mm or a ``--command-noise-tau-s`` outside 0..10 s,
    DART's flags in ``filic collect`` and the experiments that record (None: not given). The loop protocol's flags
    are checked by ``filic.data.protocol.loop_flags``."""
    if command_noise_mm is not None and not 0.0 <= command_noise_mm <= 10.0:
        raise FilicError("--command-noise-mm must be between 0 and 10 mm")
    if command_noise_tau_s is not None and not 0.0 <= command_noise_tau_s <= 10.0:
        raise FilicError("--command-noise-tau-s must be between 0 and 10 s")


def check_protocol(root: Path, record: dict[str, Any], loop: LoopProtocol | Mapping[str, Any],
                   command_noise_m: float | None = None, expert_version: int | None = None,
                   expert_search: str | None = None, expert_overrides: dict[str, Any] | None = None,
                   command_noise_tau_s: float | None = None) -> None:
    """FilicError when the recording ``record`` describes (one with attempts) was made with another loop protocol
    than ``loop`` (a whole ``LoopProtocol``, or the fields given, field: value), or another DART command noise (m,
    and its time constant, s), scripted-expert version, expert search or expert settings (``--expert-set``) than
    given; None does not check that setting."""
    if not record.get("attempts"):
        return
    again = ": pass the same to resume or reuse it, or use another folder"
    had_noise = float(record.get("command_noise_m") or 0.0)
    if command_noise_m is not None and had_noise != command_noise_m:
        raise FilicError(f"{root} was recorded with --command-noise-mm {1000 * had_noise:g}, not "
                         f"{1000 * command_noise_m:g}{again}")
    had_tau = recorded_command_noise_tau(record)
    if command_noise_tau_s is not None and had_tau != command_noise_tau_s:
        raise FilicError(f"{root} was recorded with --command-noise-tau-s {had_tau:g}, not {command_noise_tau_s:g}"
                         f"{again}")
    difference = LoopProtocol.of(record).mismatch(loop)
    if difference is not None:
        raise FilicError(f"{root} was recorded {difference}{again}")
    had_version = recorded_expert_version(record)
    if expert_version is not None and had_version != expert_version:
        raise FilicError(f"{root} was recorded by the scripted expert version {had_version}, this version's is "
                         f"{expert_version} (it notices touch differently): record into a new folder")
    had_search = recorded_expert_search(record)
    if expert_search is not None and had_search != expert_search:
        raise FilicError(f"{root} was recorded with --expert-search {had_search}, not {expert_search}{again}")
    had_overrides = recorded_expert_overrides(record)
    if expert_overrides is not None and _json_normal(had_overrides) != _json_normal(expert_overrides):
        raise FilicError(f"{root} was recorded with {expert_set_words(had_overrides)}, not "
                         f"{expert_set_words(expert_overrides)}{again}")


def _json_normal(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def expert_set_words(overrides: dict[str, Any]) -> str:
    """``--expert-set`` items as a command line gives them ("no --expert-set" for none)."""
    if not overrides:
        return "no --expert-set"
    return " ".join(f"--expert-set {k}={json.dumps(list(v) if isinstance(v, tuple) else v)}"
                    for k, v in sorted(overrides.items()))


def recorded_loop_friction_compensation(root: Path) -> float:
    """The friction feed-forward a FILIC recording at ``root`` was made with (0 for other datasets)."""
    if not collection_path(root).exists():
        return 0.0
    return LoopProtocol.of(load_collection(root)).friction_compensation


def recorded_camera_supersample(root: Path) -> int | None:
    """Camera samples per pixel a FILIC recording was rendered with, or None for a dataset FILIC did not record."""
    if not collection_path(root).exists():
        return None
    return camera_supersample_of(load_collection(root))
