"""``filic hardware calibrate``: the estimator's calibration over the motor bus, measured against the plant's truth,
and its use by ``hardware run`` and ``hardware hold``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from filic.cli import main
from filic.errors import FilicError
from filic.estimation.calibration import EstimatorCalibration
from filic.hardware.calibrate import ArmHold
from filic.robots.config import RobotConfig
from filic.robots.interface import JointState

SHORT = ["--poses", "2", "--settle-s", "1.5", "--average-s", "0.5", "--friction-s", "6"]  # 14 s of the arm's time


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cal") / "cal"
    assert main(["hardware", "calibrate", "--sim", "--out", str(out), *SHORT]) == 0
    return out


def test_the_calibration_over_the_bus_finds_the_plants_torque_constants_and_friction(calibrated: Path) -> None:
    m = json.loads((calibrated / "metrics.json").read_text())
    truth = m["truth"]
    assert truth["torque_scale"] == pytest.approx([1.0, 1.05, 0.96, 1.0, 1.0, 1.0])  # the default profile's
    # joints 2 and 3's torque constants (+5 %, -4 %) within 1.5 % from two poses; the others keep 1 (no signal)
    assert np.abs(np.array(m["torque_scale"]) - truth["torque_scale"]).max() < 0.015
    # friction: every Coulomb level within 0.03 Nm (on the bus's receipt times instead of the hold's clock the
    # observer's residual was off by up to 0.65 Nm) and every viscous term within 0.06 Nm s/rad (before the observer
    # knew of the commands' torque steps, the upper arm's read 0 and its Coulomb levels up to 0.05 Nm short)
    coulomb, viscous = np.array(m["coulomb_nm"]), np.array(m["viscous_nm_s_per_rad"])
    assert np.abs(coulomb - truth["coulomb_nm"]).max() < 0.03
    assert np.abs(viscous - truth["viscous_nm_s_per_rad"]).max() < 0.06
    assert m["lost_replies"] == [0] * 6 and m["host_ticks"] > 5 * 250
    cal = EstimatorCalibration.from_json(calibrated / "calibration.json", 6)
    assert cal.torque_scale.tolist() == m["torque_scale"]
    assert (calibrated / "calibration.png").read_bytes()[:4] == b"\x89PNG"


def test_the_arm_ends_where_it_started_with_its_motors_off(plant_banks: list[Any], tmp_path: Path) -> None:
    out = tmp_path / "friction"
    assert main(["hardware", "calibrate", "--sim", "--out", str(out), "--no-torque-scale", "--friction-s", "2"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["torque_scale"] == [1.0] * 6 and "tau_loaded_nm" not in m  # friction only
    (bank,) = plant_banks
    assert not bank.enabled.any()
    assert np.abs(bank.plant.read().q - np.array(m["start_q_rad"])).max() < 0.02


class _Arm:
    """A driver double: replays readings, records commands."""

    def __init__(self, states: list[JointState]) -> None:
        self.states, self.sent = states, []  # type: list[Any]

    def enable(self) -> None:
        pass

    def read(self) -> JointState:
        return self.states[min(len(self.sent), len(self.states) - 1)]

    def send(self, command: Any) -> None:
        self.sent.append(command)


@pytest.mark.parametrize(("bad", "message"), [
    ({"v": 3.1}, "joint 2 moved at \\+3.10 rad/s"),
    ({"q": 9.0}, "joint 2 at \\+9.000 rad left its range"),
    ({"tau": float("nan")}, "not finite"),
])
def test_a_runaway_or_a_bad_reading_stops_the_hold(bad: dict[str, float], message: str) -> None:
    config = RobotConfig.load("airbot_play")
    good = JointState(config.home_q_rad.copy(), np.zeros(6), np.zeros(6))
    faulty = dataclasses.replace(good, **{k: good.__dict__[k].copy() for k in ("q", "v", "tau")})
    for name, value in bad.items():
        getattr(faulty, name)[1] = value
    arm = _Arm([good, good, faulty])
    hold = ArmHold(arm, config, wall_clock=False, max_speed_rad_s=3.0)
    hold.start()
    hold.tick(config.home_q_rad)
    with pytest.raises(FilicError, match=message):
        hold.tick(config.home_q_rad)
    assert len(arm.sent) == 2  # nothing sent on the faulty reading


@pytest.mark.parametrize(("argv", "message"), [
    (["--sim", "--mass-kg", "0"], "--mass-kg must be in 0.05..10"),
    (["--sim", "--poses", "0"], "--poses must be 1..20"),
    (["--sim", "--friction-s", "1"], "--friction-s must be in 2..120"),
    (["--profile", "ideal"], "add --sim"),
])
def test_bad_input_is_a_one_line_error(argv: list[str], message: str, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hardware", "calibrate", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("filic: error:") and message in err and "\n" not in err.strip()


def test_hardware_run_keeps_the_recorded_friction_feed_forward_only_with_a_calibration(calibrated: Path) -> None:
    from filic.hardware.run_policy import _hardware_loop_config
    from filic.policy.configuration_filic import make_config

    recorded = {"estimator": "inverse_dynamics", "friction_compensation": 1.0}
    policy = SimpleNamespace(config=dataclasses.replace(make_config("cpu", "pos_ef"), extra=recorded))
    without = _hardware_loop_config(policy)
    assert (without.friction_compensation, without.calibration) == (0.0, None)
    cal = EstimatorCalibration.from_json(calibrated / "calibration.json", 6)
    full = _hardware_loop_config(policy, cal)
    assert (full.friction_compensation, full.calibration) == (1.0, cal)


def test_hold_and_run_read_the_calibration_file(calibrated: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "hold"
    assert main(["hardware", "hold", "--sim", "--seconds", "0.4", "--calibration", str(calibrated / "calibration.json"),
                 "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["calibration"] == str(calibrated / "calibration.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"torque_scale": [1.0] * 5, "coulomb_nm": [0.0] * 5, "viscous_nm_s_per_rad": [0.0] * 5}))
    capsys.readouterr()
    for command in (["hold"], ["run", "--checkpoint", "nowhere"]):
        assert main(["hardware", *command, "--sim", "--calibration", str(bad), "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert "filic: error:" in err and "Traceback" not in err
    assert main(["hardware", "hold", "--sim", "--calibration", str(bad), "--out", str(tmp_path / "y")]) == 2
    assert "calibration torque_scale must be 6 finite numbers" in capsys.readouterr().err
