"""``filic hardware hold`` on the simulated arm behind a virtual CAN bus: the same codec, bus, driver and wall-clock
loop as on hardware, with the plant's truth beside the estimate."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hardware_fixtures import interrupt_after

from filic.cli import main
from filic.control.runtime import ControlLoop


def _trace(out: Path) -> np.ndarray:
    with (out / "trace.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0][:4] == ["t_s", "fx_n", "fy_n", "fz_n"] and rows[0][-1] == "true_fz_n"
    return np.array(rows[1:], dtype=float)


def test_hold_on_the_simulated_arm_reads_a_push_through_the_can_path(tmp_path: Path) -> None:
    out = tmp_path / "hold"
    assert main(["hardware", "hold", "--sim", "--seconds", "1.2", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["host_ticks"] == 300 and m["seconds_held"] == pytest.approx(1.2)
    assert m["lost_replies"] == [0] * 6 and m["holds"] == [] and m["push_n"] == 10.0
    trace = _trace(out)
    pushed = trace[:, 10] > 5.0  # the true f_z while the 10 N push is on (robot on environment: +z)
    assert 5 <= pushed.sum() <= 12  # the middle third of 30 steps
    assert np.median(trace[pushed, 3]) > 6.0  # the estimate sees it, through the wire's quantisation
    assert np.median(np.abs(trace[~pushed, 3])) < 2.0
    assert (out / "wrench.png").stat().st_size > 0 and (out / "hold.rrd").read_bytes()[:4] == b"RRF2"


def test_a_push_above_the_force_limit_stops_and_holds(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "stop"
    assert main(["hardware", "hold", "--sim", "--seconds", "1.2", "--push-n", "60", "--force-limit-n", "25",
                 "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert [h["reason"] for h in m["holds"]] == ["force_limit"] and 0.35 < m["holds"][0]["t_s"] < 0.9
    assert "force stop at" in capsys.readouterr().out


def test_the_motors_are_disabled_and_the_trace_kept_when_the_run_is_interrupted(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, plant_banks: list[Any]) -> None:
    banks = plant_banks
    interrupt_after(monkeypatch, ControlLoop, "step_outer", 5)
    out = tmp_path / "int"
    assert main(["hardware", "hold", "--sim", "--seconds", "5", "--out", str(out)]) == 130
    assert len(_trace(out)) == 5 and json.loads((out / "metrics.json").read_text())["host_ticks"] == 50
    assert len(banks) == 1 and not banks[0].enabled.any()  # every motor out of motor mode


@pytest.mark.parametrize(("argv", "message"), [
    (["--push-n", "5"], "add --sim"),
    (["--sim", "--seconds", "0"], "--seconds must be in"),
    (["--sim", "--force-limit-n", "-1"], "--force-limit-n must be positive"),
    (["--sim", "--estimator", "nope"], "unknown --estimator 'nope'"),
    (["--interface", "virtual", "--channel", "filic-nobody-answers"], "did not answer enter-motor-mode"),
])
def test_bad_input_and_a_silent_bus_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                         argv: list[str], message: str) -> None:
    assert main(["hardware", "hold", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("filic: error:") and message in err and "Traceback" not in err
