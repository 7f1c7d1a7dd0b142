"""The collection record ``meta/filic_collection.json``: FILIC's own note beside a LeRobotDataset it recorded.

It keeps every attempt of ``filic collect`` (saved or not), the seed, the plant profile, the estimator and the
camera model the frames were rendered with. Datasets FILIC did not record have none; readers say so with None.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

from filic.errors import FilicError

if TYPE_CHECKING:
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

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


def recorded_friction_compensation(record: dict[str, Any]) -> float:
    """The inner loop's Coulomb feed-forward (fraction of the identified level) that a recording, or a policy
    config's ``extra`` copied from one, was made with; 0 (off) for those from before the setting."""
    return float(record.get("friction_compensation", 0.0))


def recorded_estimator(record: dict[str, Any]) -> str:
    """The wrench estimator (``filic.estimation.estimators.METHODS``) whose estimate a recording, or a policy
    config's ``extra`` copied from one, holds; ``inverse_dynamics`` for those from before the setting."""
    return str(record.get("estimator", "inverse_dynamics"))


def recorded_block_height(record: dict[str, Any]) -> float:
    """The block height perturbation (m, uniform +- per episode; ``PegInHoleConfig.perturb_height_m``) a
    recording, or a policy config's ``extra`` copied from one, was made with; 0 (the paper's fixed block) for
    those from before the setting."""
    return float(record.get("block_height_m", 0.0))


def recorded_payload(record: dict[str, Any]) -> float:
    """The tool's payload range (kg, uniform in 0..this per episode; ``PegInHoleConfig.payload_kg``) a recording, or
    a policy config's ``extra`` copied from one, was made with; 0 (the bare peg) for those from before the
    setting."""
    return float(record.get("payload_kg", 0.0))


def recorded_task(record: dict[str, Any]) -> PegInHoleConfig:
    """The ``PegInHoleConfig`` whose episodes a recording, or a policy config's ``extra`` copied from one, drew:
    its block height perturbation and tool payload (the defaults for those from before the settings)."""
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

    return PegInHoleConfig(perturb_height_m=recorded_block_height(record), payload_kg=recorded_payload(record))


def recorded_compliance_decoupling(record: dict[str, Any]) -> bool:
    """Whether the inner loop of a recording, or of a policy config's ``extra`` copied from one, ran the decoupled
    joint stiffness (``filic.control.impedance.decoupled_stiffness``); False (the paper's diagonal springs) for
    those from before the setting."""
    return bool(record.get("compliance_decoupling", False))


def recorded_tare_load(record: dict[str, Any]) -> bool:
    """Whether the estimator of a recording, or of a policy config's ``extra`` copied from one, tared with a load
    tare at the tool (``filic collect --tare-load``, ``LoopConfig.tare_load_body``); False (the paper's joint-space
    tare) for those from before the setting."""
    return bool(record.get("tare_load", False))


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


def early_touch_cue(record: dict[str, Any]) -> bool:
    """Whether a recording's touch events came from the version-1 expert under DART noise, whose force-only cue
    fired in the air, up to a second before the peg touched (``filic experiment estimators``)."""
    return float(record.get("command_noise_m") or 0.0) > 0 and recorded_expert_version(record) < 2


def check_protocol_flags(command_noise_mm: float | None, friction_compensation: float | None,
                         block_height_mm: float | None = None, payload_g: float | None = None) -> None:
    """FilicError on a ``--command-noise-mm`` outside 0..10 mm, a ``--friction-compensation`` outside 0..1, a
    ``--block-height-mm`` outside 0..10 mm or a ``--payload-g`` outside 0..1000 g, the recording-protocol flags of
    ``filic collect`` and the experiments that record (None: not given)."""
    if command_noise_mm is not None and not 0.0 <= command_noise_mm <= 10.0:
        raise FilicError("--command-noise-mm must be between 0 and 10 mm")
    if friction_compensation is not None and not 0.0 <= friction_compensation <= 1.0:
        raise FilicError("--friction-compensation must be between 0 and 1")
    if block_height_mm is not None and not 0.0 <= block_height_mm <= 10.0:
        raise FilicError("--block-height-mm must be between 0 and 10 mm")
    if payload_g is not None and not 0.0 <= payload_g <= 1000.0:
        raise FilicError("--payload-g must be between 0 and 1000 g")


def check_protocol(root: Path, record: dict[str, Any], command_noise_m: float | None,
                   friction_compensation: float | None, estimator: str | None = None,
                   expert_version: int | None = None, block_height_m: float | None = None,
                   expert_search: str | None = None, compliance_decoupling: bool | None = None,
                   expert_overrides: dict[str, Any] | None = None, payload_kg: float | None = None,
                   tare_load: bool | None = None) -> None:
    """FilicError when the recording ``record`` describes (one with attempts) was made with another DART command
    noise (m), inner-loop friction feed-forward, wrench estimator, scripted-expert version, block height
    perturbation (m), expert search, compliance decoupling, expert settings (``--expert-set``), tool payload (kg)
    or estimator tare (``--tare-load``) than given; None does not check that setting."""
    if not record.get("attempts"):
        return
    had_noise = float(record.get("command_noise_m") or 0.0)
    if command_noise_m is not None and had_noise != command_noise_m:
        raise FilicError(f"{root} was recorded with --command-noise-mm {1000 * had_noise:g}, not "
                         f"{1000 * command_noise_m:g}: pass the same to resume or reuse it, or use another folder")
    had_fc = recorded_friction_compensation(record)
    if friction_compensation is not None and had_fc != friction_compensation:
        raise FilicError(f"{root} was recorded with --friction-compensation {had_fc:g}, not {friction_compensation:g}: "
                         "pass the same to resume or reuse it, or use another folder")
    had_estimator = recorded_estimator(record)
    if estimator is not None and had_estimator != estimator:
        raise FilicError(f"{root} was recorded with --estimator {had_estimator}, not {estimator}: "
                         "pass the same to resume or reuse it, or use another folder")
    had_version = recorded_expert_version(record)
    if expert_version is not None and had_version != expert_version:
        raise FilicError(f"{root} was recorded by the scripted expert version {had_version}, this version's is "
                         f"{expert_version} (it notices touch differently): record into a new folder")
    had_height = recorded_block_height(record)
    if block_height_m is not None and had_height != block_height_m:
        raise FilicError(f"{root} was recorded with --block-height-mm {1000 * had_height:g}, not "
                         f"{1000 * block_height_m:g}: pass the same to resume or reuse it, or use another folder")
    had_payload = recorded_payload(record)
    if payload_kg is not None and had_payload != payload_kg:
        raise FilicError(f"{root} was recorded with --payload-g {1000 * had_payload:g}, not {1000 * payload_kg:g}: "
                         "pass the same to resume or reuse it, or use another folder")
    had_search = recorded_expert_search(record)
    if expert_search is not None and had_search != expert_search:
        raise FilicError(f"{root} was recorded with --expert-search {had_search}, not {expert_search}: "
                         "pass the same to resume or reuse it, or use another folder")
    had_decoupling = recorded_compliance_decoupling(record)
    if compliance_decoupling is not None and had_decoupling != compliance_decoupling:
        raise FilicError(f"{root} was recorded {'with' if had_decoupling else 'without'} --decouple-compliance: "
                         "pass the same to resume or reuse it, or use another folder")
    had_load_tare = recorded_tare_load(record)
    if tare_load is not None and had_load_tare != tare_load:
        raise FilicError(f"{root} was recorded {'with' if had_load_tare else 'without'} --tare-load: "
                         "pass the same to resume or reuse it, or use another folder")
    had_overrides = recorded_expert_overrides(record)
    if expert_overrides is not None and _json_normal(had_overrides) != _json_normal(expert_overrides):
        raise FilicError(f"{root} was recorded with {expert_set_words(had_overrides)}, not "
                         f"{expert_set_words(expert_overrides)}: pass the same to resume or reuse it, or use another "
                         "folder")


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
    return recorded_friction_compensation(load_collection(root))


def recorded_camera_supersample(root: Path) -> int | None:
    """Camera samples per pixel a FILIC recording was rendered with, or None for a dataset FILIC did not record."""
    if not collection_path(root).exists():
        return None
    return camera_supersample_of(load_collection(root))
