"""The loop protocol: one record of a recording's loop, estimator and task draws, read, written and compared."""

from __future__ import annotations

import dataclasses

import pytest

from filic.data.protocol import LoopProtocol
from filic.errors import FilicError


def test_a_record_without_the_settings_reads_as_the_paper_loop() -> None:
    """Keys absent (recordings from before each setting) read as the defaults; the record a default protocol writes
    holds the estimator and the friction feed-forward only, as records always have."""
    assert LoopProtocol.of({"attempts": []}) == LoopProtocol()
    assert LoopProtocol().to_record() == {"estimator": "inverse_dynamics", "friction_compensation": 0.0}


def test_every_setting_survives_the_record_and_reaches_the_environment() -> None:
    """to_record -> of gives the same protocol back (also through JSON's ints), and env_settings builds an EnvConfig
    that runs every field."""
    import json

    from filic.sim.env import EnvConfig

    loop = LoopProtocol(estimator="momentum_observer", friction_compensation=1.0, compliance_decoupling=True,
                        tare_load=True, load_feedforward=True, tare_settle_s=0.5, block_height_m=0.005,
                        payload_kg=1.0, hole_range_m=0.03)
    record = json.loads(json.dumps(loop.to_record()))
    assert set(record) == {f.name for f in dataclasses.fields(loop)}
    assert LoopProtocol.of(record) == loop
    cfg = EnvConfig(**loop.env_settings())
    assert (cfg.estimator, cfg.friction_compensation, cfg.compliance_decoupling, cfg.tare_load, cfg.load_feedforward,
            cfg.tare_settle_s) == ("momentum_observer", 1.0, True, True, True, 0.5)
    assert (cfg.task.perturb_height_m, cfg.task.payload_kg, cfg.task.perturb_m) == (0.005, 1.0, 0.03)


def test_the_collect_flags_record_the_same_protocol() -> None:
    """collect_args: the flags `filic collect` records this protocol with (each flag once, the values as given)."""
    loop = LoopProtocol(tare_load=True, load_feedforward=True, tare_settle_s=0.25, payload_kg=0.4, hole_range_m=0.02)
    args = loop.collect_args()
    assert args[args.index("--payload-g") + 1] == "400" and args[args.index("--tare-settle-s") + 1] == "0.25"
    assert args[args.index("--hole-range-mm") + 1] == "20"
    assert "--tare-load" in args and "--load-feedforward" in args and "--decouple-compliance" not in args
    assert "--tare-settle-s" not in LoopProtocol().collect_args()
    assert "--hole-range-mm" not in LoopProtocol().collect_args()


def test_the_flags_parse_into_the_fields_units_and_check_their_ranges() -> None:
    """add_loop_flags / loop_flags: one flag per field, mm and g into m and kg; collect's defaults are the fields',
    an experiment's None ("the recording's own"); a value out of range names its flag."""
    import argparse

    from filic.data.protocol import add_loop_flags, loop_flags

    collect = argparse.ArgumentParser()
    add_loop_flags(collect)
    assert LoopProtocol(**loop_flags(collect.parse_args([]))) == LoopProtocol()
    given = loop_flags(collect.parse_args(["--hole-range-mm", "30", "--payload-g", "400", "--tare-load"]))
    assert LoopProtocol(**given) == LoopProtocol(hole_range_m=0.03, payload_kg=0.4, tare_load=True)
    experiment = argparse.ArgumentParser()
    add_loop_flags(experiment, {"friction_compensation": 1.0})
    assert set(loop_flags(experiment.parse_args([])).values()) == {None}
    assert loop_flags(experiment.parse_args(["--block-height-mm", "5"]))["block_height_m"] == 0.005
    friction_help = experiment.format_help().split("--friction-compensation C")[-1].split("\n  --")[0]
    assert "1 for a new one" in " ".join(friction_help.split())
    with pytest.raises(FilicError, match="--hole-range-mm must be between 0 and 50 mm"):
        loop_flags(experiment.parse_args(["--hole-range-mm", "60"]))


@pytest.mark.parametrize("bad, words", [
    ({"friction_compensation": 1.5}, "--friction-compensation must be between 0 and 1"),
    ({"block_height_m": 0.02}, "--block-height-mm must be between 0 and 10 mm"),
    ({"payload_kg": -0.1}, "--payload-g must be between 0 and 1000 g"),
    ({"tare_settle_s": 11.0}, "--tare-settle-s must be between 0 and 10 s"),
    ({"hole_range_m": 0.06}, "--hole-range-mm must be between 0 and 50 mm"),
    ({"load_feedforward": True}, "--load-feedforward needs --tare-load"),
])
def test_settings_out_of_range_are_refused_in_one_line(bad: dict[str, object], words: str) -> None:
    with pytest.raises(FilicError, match=words):
        LoopProtocol(**bad)  # type: ignore[arg-type]
    with pytest.raises(FilicError, match=words):  # and so in a corrupt record
        LoopProtocol.of({**bad, "tare_load": bad.get("tare_load", False)})


def test_a_mismatch_names_the_first_flag_that_differs() -> None:
    """mismatch: the given fields only, None not checked; differences: every field that differs, in words."""
    had = LoopProtocol(tare_load=True, payload_kg=1.0, tare_settle_s=0.5)
    assert had.mismatch({"tare_load": True, "payload_kg": 1.0, "estimator": None}) is None
    assert had.mismatch({"payload_kg": 0.4}) == "with --payload-g 1000, not 400"
    assert had.mismatch({"tare_load": False}) == "with --tare-load"
    assert LoopProtocol().mismatch({"tare_load": True}) == "without --tare-load"
    assert had.mismatch({"tare_settle_s": None}) is None
    assert LoopProtocol().mismatch({"tare_settle_s": 1.0}) == ("without --tare-settle-s (the default), not "
                                                                 "--tare-settle-s 1")
    assert had.differences(LoopProtocol()) == ["with --tare-load", "with --tare-settle-s 0.5, not the default",
                                               "with --payload-g 1000, not 0"]
    assert had.mismatch(LoopProtocol(tare_load=True, payload_kg=1.0)) == "with --tare-settle-s 0.5, not the default"
    assert had.replace(payload_kg=None, estimator="momentum_observer").payload_kg == 1.0


def test_the_expert_protocol_of_an_old_record_is_what_old_recordings_did() -> None:
    from filic.data.collection import ExpertProtocol

    old = ExpertProtocol.of({"attempts": []})
    assert old == ExpertProtocol(0.0, 0.0, "direct", 1, {}) and not old.early_touch_cue
    assert ExpertProtocol.of({"command_noise_m": 0.0015}).early_touch_cue  # version 1 under DART
    new = ExpertProtocol.of({"command_noise_m": 0.0015, "command_noise_tau_s": 0.5, "expert_search": "spiral",
                             "expert_version": 2, "expert_overrides": {"landing_speed": 0.005}})
    assert not new.early_touch_cue and new.overrides == {"landing_speed": 0.005}


def test_the_expert_protocol_says_the_first_setting_that_differs() -> None:
    from filic.data.collection import ExpertProtocol

    had = ExpertProtocol(0.0015, 0.5, "spiral", 2, {"landing_speed": 0.005})
    assert had.mismatch() is None  # nothing given, nothing checked
    assert had.mismatch(0.0015, 0.5, 2, "spiral", {"landing_speed": 0.005}) is None
    assert had.mismatch(command_noise_m=0.0).startswith("with --command-noise-mm 1.5, not 0: pass the same")
    assert had.mismatch(command_noise_tau_s=0.0).startswith("with --command-noise-tau-s 0.5, not 0")
    assert had.mismatch(version=3).endswith("(it notices touch differently): record into a new folder")
    assert had.mismatch(search="direct").startswith("with --expert-search spiral, not direct")
    assert had.mismatch(overrides={}).startswith("with --expert-set landing_speed=0.005, not no --expert-set")
