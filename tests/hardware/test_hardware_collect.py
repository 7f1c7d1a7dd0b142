"""``filic hardware collect``: teleoperated demonstrations over the hardware path, driven here by a scripted device
on the simulated arm behind a virtual CAN bus."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from filic.cli import main
from filic.data.check import check_dataset
from filic.hardware import collect as hardware_collect
from filic.teleop.devices import ScriptedDevice

DOWN = [(4.0, (0.0, 0.0, -0.3))]  # 9 mm/s down for 4 s: the tool stays above the block


def _device(monkeypatch: pytest.MonkeyPatch, events: dict[int, list[str]], fail_at: int | None = None) -> None:
    class Device(ScriptedDevice):
        def poll(self) -> Any:
            if fail_at is not None and self.polls == fail_at:
                raise KeyboardInterrupt
            return super().poll()

    monkeypatch.setattr(hardware_collect, "_make_device", lambda name: Device(DOWN, events=events))


def _collect(root: Path, *extra: str) -> int:
    return main(["hardware", "collect", "--sim", "--out", str(root), "--image-size", "32x48",
                 "--start-speed-mm-s", "200", *extra])


def _lengths(root: Path) -> list[int]:
    episodes = pq.read_table(root / "meta" / "episodes" / "chunk-000" / "file-000.parquet").to_pydict()
    return [int(n) for n in episodes["length"]]


def test_a_session_saves_discards_and_resumes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "ds"
    # record 18 ticks and save; record and discard; record 20 ticks and save: two episodes, the session's target.
    # Each begins with the estimator's tare, the arm held still: one tick of settling, three of taring (25 host ticks)
    _device(monkeypatch, {2: ["record"], 20: ["record"], 25: ["record"], 35: ["discard"], 40: ["record"],
                          60: ["record"]})
    assert _collect(root, "--episodes", "2") == 0
    assert check_dataset(root) == []
    assert _lengths(root) == [14, 16]
    record = json.loads((root / "meta" / "filic_collection.json").read_text())
    assert [(a["saved"], a["ended"], a["tared"]) for a in record["attempts"]] == [
        (True, "saved", True), (False, "discarded", True), (True, "saved", True)]
    assert record["source"] == "hardware_sim" and record["estimator"] == "inverse_dynamics"
    assert record["robot"] == json.loads((root / "meta" / "info.json").read_text())["robot_type"] == "airbot_play"
    assert record["episodes"] == 2 and record["image_hw"] == [32, 48]
    (session,) = record["sessions"]
    assert session["saved"] == 2 and session["ticks"] == 61 and session["lost_replies"] == [0] * 6
    assert session["tares"] == 3  # one per episode begun, the discarded one too
    data = pq.read_table(root / "data" / "chunk-000" / "file-000.parquet").to_pydict()
    action = np.array(data["action"])
    assert np.all(np.diff(action[:14, 2]) < 0)  # the target goes down with the device, 0.36 mm a tick
    assert np.allclose(np.diff(action[:14, 2]), -0.3 * 0.03 / 25, atol=1e-5)
    # a second session resumes the dataset; the loop it was recorded with may not change
    _device(monkeypatch, {1: ["record"], 11: ["record"]})
    assert _collect(root, "--episodes", "1", "--no-tare-each-episode") == 0  # recorded from the press on
    assert _lengths(root) == [14, 16, 10] and check_dataset(root) == []
    _device(monkeypatch, {})
    assert _collect(root, "--episodes", "1", "--estimator", "momentum_observer") == 2


def test_an_episode_ends_at_max_seconds_and_an_interrupt_keeps_the_saved_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plant_banks: list[Any]) -> None:
    root = tmp_path / "ds"
    _device(monkeypatch, {1: ["record"], 15: ["record"]}, fail_at=20)  # the second is cut off by Ctrl-C
    assert _collect(root, "--episodes", "3", "--max-seconds", "0.4") == 130
    assert _lengths(root) == [10] and check_dataset(root) == []
    record = json.loads((root / "meta" / "filic_collection.json").read_text())
    assert [a["ended"] for a in record["attempts"]] == ["saved"]
    assert not plant_banks[0].enabled.any()  # the motors left motor mode


def test_a_teleoperated_recording_trains(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "ds"
    _device(monkeypatch, {1: ["record"], 16: ["record"], 18: ["record"], 33: ["record"]})
    assert _collect(root, "--episodes", "2") == 0
    tiny = ["--set", "image_size=[32,48]", "--set", "backbone_width=16", "--set", "backbone_last_stage=3",
            "--set", "hidden_dim=32", "--set", "n_heads=2", "--set", "fusion_heads=2", "--set", "dim_feedforward=64",
            "--set", "n_encoder_layers=1", "--set", "n_decoder_layers=1", "--set", "n_vae_encoder_layers=1",
            "--set", "batch_size=4"]
    assert main(["train", "--dataset", str(root), "--variant", "pos_ef", "--out", str(tmp_path / "run"), "--steps",
                 "2", "--val-every", "0", "--val-fraction", "0.5", *tiny]) == 0


@pytest.mark.parametrize(("argv", "message"), [
    (["--camera", "eye_arm=/dev/video0"], "eye_arm and eye_side"),
    ([], "needs the cameras"),
    (["--sim", "--friction-compensation", "1"], "add --calibration FILE"),
    (["--sim", "--block-height-mm", "3"], "draws the simulated task"),
    (["--sim", "--image-size", "33x48"], "must be even"),
    (["--sim", "--episodes", "0"], "--episodes must be 1..10000"),
    (["--sim", "--max-seconds", "0"], "--max-seconds must be in (0, 3600]"),
    (["--seed", "2", "--camera", "eye_arm=a", "--camera", "eye_side=b"], "add --sim"),
])
def test_bad_input_is_a_one_line_error(argv: list[str], message: str, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hardware", "collect", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("filic: error:") and message in err and "\n" not in err.strip()
    assert not (tmp_path / "x").exists()


def test_a_dataset_of_filic_collect_is_not_resumed_here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "ds"
    assert main(["collect", "--episodes", "1", "--workers", "1", "--image-size", "32x48", "--out", str(root)]) == 0
    _device(monkeypatch, {})
    capsys.readouterr()
    assert _collect(root, "--episodes", "1") == 2
    assert "was recorded by filic collect, not hardware_sim" in capsys.readouterr().err
