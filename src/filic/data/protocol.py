"""The loop protocol: the simulation settings of a FILIC recording that every later stage must repeat.

``filic collect`` writes them into the recording's record (``meta/filic_collection.json``), ``filic train`` copies
them into the checkpoint's ``config.extra``, and ``filic eval`` and DAgger build their environment from them, so that
a policy meets the inner loop, the wrench estimator and the task's draws it was trained on. One record of them, read,
written, compared and turned into ``EnvConfig`` settings here, instead of a pair of lines per setting at each stage.

A key absent from a record reads as the field's default, which is what recordings from before that setting ran.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

from filic.errors import FilicError

if TYPE_CHECKING:
    from filic.sim.tasks.peg_in_hole import PegInHoleConfig

MAX_TARE_SETTLE_S = 10.0  # the longest hold before the tare a protocol may ask for (s)
MAX_HOLE_RANGE_M = 0.05  # the widest hole draw a protocol may ask for (m, +- in x and y)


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
    hole_range_m: float = 0.001  # the hole's centre drawn uniformly within +- this (m) in x and y each episode

    def __post_init__(self) -> None:
        check_ranges({f.name: getattr(self, f.name) for f in fields(self)})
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
        """The peg-in-hole settings whose episodes this protocol draws (its hole, block height and tool payload)."""
        from filic.sim.tasks.peg_in_hole import PegInHoleConfig

        return PegInHoleConfig(perturb_m=self.hole_range_m, perturb_height_m=self.block_height_m,
                               payload_kg=self.payload_kg)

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
        if self.hole_range_m != LoopProtocol.hole_range_m:
            args += ["--hole-range-mm", f"{1000 * self.hole_range_m:g}"]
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

    def scripted_only_flags(self) -> list[str]:
        """The flags of the fields this protocol sets beyond the estimator and the friction feed-forward, which a
        teleoperated recording does not run."""
        return [_FLAGS[f.name].flag for f in fields(self)
                if f.name not in _TELEOP_FIELDS and getattr(self, f.name) != f.default]

    def differences(self, other: LoopProtocol) -> list[str]:
        """Every field where ``other`` differs from this one, in words."""
        return [_difference_words(f.name, getattr(self, f.name), getattr(other, f.name)) for f in fields(self)
                if getattr(self, f.name) != getattr(other, f.name)]


@dataclass(frozen=True)
class _Flag:
    """The command-line flag of one protocol field."""

    flag: str
    help: str  # what it does while recording, for ``filic collect``'s and the experiments' help
    scale: float = 1.0  # the flag's units per the field's (1000: mm for m, g for kg)
    low: float = 0.0  # the flag's range, in its units (numbers only)
    high: float = 1.0
    unit: str = ""  # the flag's unit, for messages
    metavar: str = ""  # a number's name in the help (numbers only)


_FLAGS: dict[str, _Flag] = {
    "estimator": _Flag("--estimator", "the wrench estimator behind the recorded and the policies' observation.wrench"),
    "friction_compensation": _Flag("--friction-compensation", "the inner loop's Coulomb feed-forward, fraction 0..1 "
                                   "of the identified friction level (0: the paper's law)", metavar="C"),
    "compliance_decoupling": _Flag("--decouple-compliance", "the inner loop runs the joint stiffness matrix whose TCP "
                                   "force-to-translation compliance has no cross terms, so that a press does not push "
                                   "the tip sideways (beyond the paper; filic.control.impedance.decoupled_stiffness)"),
    "tare_load": _Flag("--tare-load", "the estimator's tare at each episode's start waits 1 s for the arm to come to "
                       "rest, then also identifies a point mass at the tool's centre of mass and subtracts its gravity "
                       "at the present pose afterwards, instead of only a fixed joint-space bias (beyond the paper; "
                       "for --payload-g)"),
    "load_feedforward": _Flag("--load-feedforward", "with --tare-load: the inner loop also feeds forward the "
                              "identified load's gravity torque, so that the arm does not sag under it (beyond the "
                              "paper; LoopConfig.load_feedforward)"),
    "tare_settle_s": _Flag("--tare-settle-s", "hold the start pose S seconds (0..10) before the estimator's tare "
                           "(LoopConfig.settle; its default: 2 host ticks, or 1 s with --tare-load)",
                           high=MAX_TARE_SETTLE_S, unit="s", metavar="S"),
    "block_height_m": _Flag("--block-height-mm", "raise or lower the block uniformly within +-MM (0..10) each "
                            "episode (beyond the paper; 0: its fixed block)", scale=1000.0, high=10.0, unit="mm",
                            metavar="MM"),
    "payload_kg": _Flag("--payload-g", "the tool carries an extra mass drawn uniformly in 0..G grams (0..1000) each "
                        "episode, as a gripper holds plugs of different weights; the digital twin does not know it, "
                        "only the estimator's tare removes it from the wrench estimate and the measured joint torques "
                        "keep it (beyond the paper; 0: the bare peg)", scale=1000.0, high=1000.0, unit="g",
                        metavar="G"),
    "hole_range_m": _Flag("--hole-range-mm", "draw the hole's centre uniformly within +-MM (0..50) of its nominal "
                          "place in x and y each episode, so that the arm meets it in more poses (1: a fixed hole "
                          "within its machining tolerance; wider is beyond the paper)", scale=1000.0,
                          high=1000 * MAX_HOLE_RANGE_M, unit="mm", metavar="MM"),
}
_TELEOP_FIELDS = ("estimator", "friction_compensation")  # the fields a teleoperated recording runs too


def check_ranges(values: Mapping[str, Any]) -> None:
    """FilicError naming the flag of the first protocol field (field: value in the field's units) outside its
    range; None values are not checked."""
    for name, value in values.items():
        flag = _FLAGS[name]
        if value is None or isinstance(value, (bool, str)):
            continue
        if not flag.low <= flag.scale * value <= flag.high:
            unit = f" {flag.unit}" if flag.unit else ""
            raise FilicError(f"{flag.flag} must be between {flag.low:g} and {flag.high:g}{unit}")


def add_loop_flags(parser: argparse.ArgumentParser, new_recording: Mapping[str, Any] | None = None) -> None:
    """Add a flag per ``LoopProtocol`` field to ``parser``, in the flag's units (mm, g).

    Without ``new_recording`` (``filic collect``) each flag defaults to the field's default. With it (an
    experiment that records or takes a recording as it was made) each defaults to None, "the recording's own",
    and ``new_recording`` gives the fields a new recording takes other than their defaults."""
    from filic.estimation.estimators import METHODS

    defaults = LoopProtocol()
    for f in fields(LoopProtocol):
        spec = _FLAGS[f.name]
        field_default = getattr(defaults, f.name)
        if new_recording is None:  # the default in the flag's units, as loop_flags reads it
            default = field_default * spec.scale if isinstance(field_default, float) else field_default
            said = "" if field_default is None else f" Default {_flag_value(f.name, field_default)}."
            said += " Training and evaluation then run the same way" + (
                "." if f.name in _TELEOP_FIELDS else " (scripted expert only).")
        else:
            default = None
            said = (f". As filic collect {spec.flag}; the policies run with the recording's. Default: a given or "
                    f"finished recording's own, {_flag_value(f.name, new_recording.get(f.name, field_default))} "
                    "for a new one.")
        kwargs: dict[str, Any] = {"default": default, "help": spec.help + ("" if said.startswith(".") else ".") + said,
                                  "dest": f.name}
        if isinstance(field_default, bool):
            kwargs["action"] = "store_true"
        elif isinstance(field_default, str):
            kwargs["choices"] = METHODS
        else:
            kwargs.update(type=float, metavar=spec.metavar)
        parser.add_argument(spec.flag, **kwargs)


def loop_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The protocol fields the flags of ``add_loop_flags`` gave (field: value in the field's units; None: not
    given), each checked for its range (FilicError naming the flag)."""
    values = {f.name: getattr(args, f.name) for f in fields(LoopProtocol)}
    values = {name: (v / _FLAGS[name].scale if isinstance(v, float) else v) for name, v in values.items()}
    check_ranges(values)
    return values


def _flag_value(name: str, value: Any) -> str:
    if value is None:
        return "the default"
    if isinstance(value, bool):
        return "on" if value else "off"
    value = value * _FLAGS[name].scale if isinstance(value, float) else value
    return f"{value:g}" if isinstance(value, float) else str(value)


def _difference_words(name: str, had: Any, value: Any) -> str:
    """"with --flag had, not value" (a flag's own units); "with/without --flag" for a switch."""
    flag = _FLAGS[name].flag
    if isinstance(had, bool):
        return f"{'with' if had else 'without'} {flag}"
    if had is None:
        return f"without {flag} (the default), not {flag} {_flag_value(name, value)}"
    return f"with {flag} {_flag_value(name, had)}, not {_flag_value(name, value)}"
