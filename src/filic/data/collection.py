"""The collection record ``meta/filic_collection.json``: FILIC's own note beside a LeRobotDataset it recorded.

It keeps every attempt of ``filic collect`` (saved or not), the seed, the plant profile, the estimator and the
camera model the frames were rendered with. Datasets FILIC did not record have none; readers say so with None.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from filic.data.protocol import LoopProtocol
from filic.errors import FilicError

COLLECTION_PATH = "meta/filic_collection.json"
AGAIN = ": pass the same to resume or reuse it, or use another folder"  # what a protocol mismatch's error asks


# what a record says of the recording's own outcome, not of how it was made: two recordings of one protocol with
# different seeds differ only here (``recording_protocol``)
RECORDING_OUTCOMES = frozenset({"seed", "attempts", "attempts_total", "expert_success_rate", "corrective_episodes",
                                "single_shot_episodes", "seconds", "dataset_size_mb"})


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


def recording_protocol(record: Mapping[str, Any]) -> dict[str, Any]:
    """How a recording was made: its record without its seed and what that seed's demonstrations came to
    (``RECORDING_OUTCOMES``). Two records of equal protocols describe recordings that differ only by chance."""
    return {k: v for k, v in record.items() if k not in RECORDING_OUTCOMES}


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


@dataclass(frozen=True)
class ExpertProtocol:
    """How a recording's scripted expert demonstrated, kept in its record: the DART noise on the executed command (m,
    std per axis; ``filic collect --command-noise-mm``) and its time constant (s, 0: a new draw each tick;
    ``--command-noise-tau-s``), the search on the face (``filic.teleop.expert.EXPERT_SEARCHES``,
    ``--expert-search``), the expert's version (``EXPERT_VERSION``) and its settings changed from ``ExpertConfig``'s
    defaults (``--expert-set``, field: value). A key absent from a record reads as what recordings from before that
    setting did: no noise, a new draw each tick, the direct search, version 1, no settings changed."""

    command_noise_m: float = 0.0
    command_noise_tau_s: float = 0.0
    search: str = "direct"
    version: int = 1
    overrides: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, record: Mapping[str, Any]) -> ExpertProtocol:
        return cls(command_noise_m=float(record.get("command_noise_m") or 0.0),
                   command_noise_tau_s=float(record.get("command_noise_tau_s") or 0.0),
                   search=str(record.get("expert_search", "direct")),
                   version=int(record.get("expert_version", 1)),
                   overrides=dict(record.get("expert_overrides") or {}))

    @property
    def early_touch_cue(self) -> bool:
        """Whether the touch events came from the version-1 expert under DART noise, whose force-only cue fired in
        the air, up to a second before the peg touched (``filic experiment estimators``)."""
        return self.command_noise_m > 0 and self.version < 2

    def mismatch(self, command_noise_m: float | None = None, command_noise_tau_s: float | None = None,
                 version: int | None = None, search: str | None = None,
                 overrides: Mapping[str, Any] | None = None) -> str | None:
        """How this protocol differs from the settings given (None: that setting is not checked), in words that
        follow "was recorded" and say what to do; None where it does not."""
        if command_noise_m is not None and self.command_noise_m != command_noise_m:
            return (f"with --command-noise-mm {1000 * self.command_noise_m:g}, not {1000 * command_noise_m:g}"
                    f"{AGAIN}")
        if command_noise_tau_s is not None and self.command_noise_tau_s != command_noise_tau_s:
            return f"with --command-noise-tau-s {self.command_noise_tau_s:g}, not {command_noise_tau_s:g}{AGAIN}"
        if version is not None and self.version != version:
            return (f"by the scripted expert version {self.version}, this version's is {version} (it notices touch "
                    "differently): record into a new folder")
        if search is not None and self.search != search:
            return f"with --expert-search {self.search}, not {search}{AGAIN}"
        if overrides is not None and _json_normal(self.overrides) != _json_normal(overrides):
            return f"with {expert_set_words(self.overrides)}, not {expert_set_words(overrides)}{AGAIN}"
        return None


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
                   expert_search: str | None = None, expert_overrides: Mapping[str, Any] | None = None,
                   command_noise_tau_s: float | None = None) -> None:
    """FilicError when the recording ``record`` describes (one with attempts) was made with another loop protocol
    than ``loop`` (a whole ``LoopProtocol``, or the fields given, field: value), or another expert protocol than the
    settings given (``ExpertProtocol.mismatch``; None does not check that setting)."""
    if not record.get("attempts"):
        return
    difference = ExpertProtocol.of(record).mismatch(command_noise_m, command_noise_tau_s, expert_version,
                                                    expert_search, expert_overrides)
    if difference is not None:
        raise FilicError(f"{root} was recorded {difference}")
    difference = LoopProtocol.of(record).mismatch(loop)
    if difference is not None:
        raise FilicError(f"{root} was recorded {difference}{AGAIN}")


def _json_normal(value: Any) -> str:
    return json.dumps(value, sort_keys=True)


def expert_set_words(overrides: Mapping[str, Any]) -> str:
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
