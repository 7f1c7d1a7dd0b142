"""The loop protocol: the simulation settings of a FILIC recording that every later stage must repeat.

``filic collect`` writes them into the recording's record (``meta/filic_collection.json``), ``filic train`` copies
them into the checkpoint's ``config.extra``, and ``filic eval`` and DAgger build their environment from them, so that
a policy meets the inner loop, the wrench estimator and the task's draws it was trained on. One record of them, read,
written, compared and turned into ``EnvConfig`` settings here, instead of a pair of lines per setting at each stage.

A key absent from a record reads as the field's default, which is what recordings from before that setting ran.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

from filic.errors import FilicError

if TYPE_CHECKING:
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

MAX_TARE_SETTLE_S = 10.0  # the longest hold before the tare a protocol may ask for (s)


@dataclass(frozen=True)
class LoopProtocol:
    """What the environment of a recording ran: the inner loop, the estimator and the task's draws per episode."""

    estimator: str = "inverse_dynamics"  # filic.estimation.estimators.METHODS: the wrench the frames hold
    friction_compensation: float = 0.0  # the inner loop's Coulomb feed-forward, fraction 0..1 of the identified level
    compliance_decoupling: bool = False  # the decoupled joint stiffness (filic.control.impedance.decoupled_stiffness)
    tare_load: bool = False  # the estimator's load tare at the tool (LoopConfig.tare_load_body)
    load_feedforward: bool = False  # the identified load's gravity added to tau_hat (LoopConfig; needs tare_load)
    tare_settle_s: float | None = None  # the hold before the tare (s); None: LoopConfig.settle()'s default
    block_height_m: float = 0.0  # the block raised or lowered uniformly within +- this (m) each episode
    payload_kg: float = 0.0  # the tool's payload, uniform in 0..this (kg) each episode; the twin does not know it

    def __post_init__(self) -> None:
        if not 0.0 <= self.friction_compensation <= 1.0:
            raise FilicError("--friction-compensation must be between 0 and 1")
        if not 0.0 <= self.block_height_m <= 0.010:
            raise FilicError("--block-height-mm must be between 0 and 10 mm")
        if not 0.0 <= self.payload_kg <= 1.0:
            raise FilicError("--payload-g must be between 0 and 1000 g")
        if self.tare_settle_s is not None and not 0.0 <= self.tare_settle_s <= MAX_TARE_SETTLE_S:
            raise FilicError(f"--tare-settle-s must be between 0 and {MAX_TARE_SETTLE_S:g} s")
        if self.load_feedforward and not self.tare_load:
            raise FilicError("--load-feedforward needs --tare-load: it feeds forward the load the tare identifies")

    @classmethod
    def of(cls, record: Mapping[str, Any]) -> LoopProtocol:
        """The protocol a recording's record, or a policy config's ``extra`` copied from one, holds (FilicError on
        values out of range)."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            value = record.get(f.name)
            if value is None:
                continue
            default = f.default
            values[f.name] = (str(value) if isinstance(default, str) else bool(value) if isinstance(default, bool)
                              else float(value))
        return cls(**values)

    def to_record(self) -> dict[str, Any]:
        """The record's keys: the estimator and the friction feed-forward always (as every record has had them),
        the other fields where they differ from their defaults (so that older readers read the same)."""
        record: dict[str, Any] = {"estimator": self.estimator, "friction_compensation": self.friction_compensation}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name not in record and value != f.default:
                record[f.name] = value
        return record

    def task(self) -> PegInHoleConfig:
        """The peg-in-hole settings whose episodes this protocol draws (its block height and tool payload)."""
        from filic.sim.tasks.peg_in_hole import PegInHoleConfig

        return PegInHoleConfig(perturb_height_m=self.block_height_m, payload_kg=self.payload_kg)

    def env_settings(self) -> dict[str, Any]:
        """``filic.sim.env.EnvConfig`` keyword arguments that run this protocol."""
        return {"estimator": self.estimator, "friction_compensation": self.friction_compensation,
                "compliance_decoupling": self.compliance_decoupling, "tare_load": self.tare_load,
                "load_feedforward": self.load_feedforward, "tare_settle_s": self.tare_settle_s,
                "task": self.task()}

    def collect_args(self) -> list[str]:
        """The ``filic collect`` flags that record with this protocol."""
        args = ["--estimator", self.estimator, "--friction-compensation", f"{self.friction_compensation:g}",
                "--block-height-mm", f"{1000 * self.block_height_m:g}", "--payload-g", f"{1000 * self.payload_kg:g}"]
        args += ["--decouple-compliance"] * self.compliance_decoupling + ["--tare-load"] * self.tare_load
        args += ["--load-feedforward"] * self.load_feedforward
        return args + ([] if self.tare_settle_s is None else ["--tare-settle-s", f"{self.tare_settle_s:g}"])

    def replace(self, **changes: Any) -> LoopProtocol:
        """This protocol with ``changes`` (None values: left as they are)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def mismatch(self, given: LoopProtocol | Mapping[str, Any]) -> str | None:
        """How this (recorded) protocol differs from ``given`` ("with --estimator a, not b"), the first difference
        only; None where they agree. A whole protocol is compared field by field; of a mapping, only its fields with
        a value (None: not given, not checked)."""
        if isinstance(given, LoopProtocol):
            differences = self.differences(given)
            return differences[0] if differences else None
        for name, value in given.items():
            if value is None:
                continue
            had = getattr(self, name)  # AttributeError on a misspelt field: a bug, not bad input
            if had != value:
                return _difference_words(name, had, value)
        return None

    def differences(self, other: LoopProtocol) -> list[str]:
        """Every field where ``other`` differs from this one, in words."""
        return [_difference_words(f.name, getattr(self, f.name), getattr(other, f.name)) for f in fields(self)
                if getattr(self, f.name) != getattr(other, f.name)]


_FLAGS = {"estimator": "--estimator", "friction_compensation": "--friction-compensation",
          "compliance_decoupling": "--decouple-compliance", "tare_load": "--tare-load",
          "load_feedforward": "--load-feedforward", "tare_settle_s": "--tare-settle-s",
          "block_height_m": "--block-height-mm", "payload_kg": "--payload-g"}


def _flag_value(name: str, value: Any) -> str:
    if value is None:
        return "the default"
    if name in ("block_height_m", "payload_kg"):  # the flags' mm and g
        return f"{1000 * value:g}"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _difference_words(name: str, had: Any, value: Any) -> str:
    """"with --flag had, not value" (a flag's own units); "with/without --flag" for a switch."""
    flag = _FLAGS[name]
    if isinstance(had, bool):
        return f"{'with' if had else 'without'} {flag}"
    if had is None:
        return f"without {flag} (the default), not {flag} {_flag_value(name, value)}"
    return f"with {flag} {_flag_value(name, had)}, not {_flag_value(name, value)}"
