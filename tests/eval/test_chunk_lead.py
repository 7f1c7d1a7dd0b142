"""``scripts/chunk_lead.py``: a traced policy's z lead by the tick's place in its open-loop chunk."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "chunk_lead.py"
COLUMNS = ("t_s,state_x_m,state_y_m,state_z_m,action_x_m,action_y_m,action_z_m,wrench_est_fx_n,wrench_est_fy_n,"
           "wrench_est_fz_n,wrench_true_fx_n,wrench_true_fy_n,wrench_true_fz_n")


def _script():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("chunk_lead", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _eval_out(tmp_path: Path, execution: str = "chunk") -> Path:
    """A trace whose tip comes down to the face (z 40 mm) at tick 10, then each 5-tick chunk lifts 1 mm above the
    tip and ends 2 mm below it, leading 3 mm in +x against a 4 N side force."""
    ticks = np.arange(30)
    z = np.where(ticks < 10, 0.05 - 0.001 * ticks, 0.0395)
    lead_z = np.where(ticks < 10, -0.003, np.array([0.001, 0.0, -0.001, -0.0015, -0.002])[ticks % 5])
    rows = np.zeros((30, 13))
    rows[:, 0], rows[:, 3], rows[:, 6] = 0.04 * ticks, z, z + lead_z
    rows[:, 1], rows[:, 4] = 0.36, np.where(ticks < 10, 0.36, 0.363)
    rows[:, 10], rows[:, 12] = np.where(ticks < 10, 0.0, 4.0), np.where(ticks < 10, 0.0, -1.5)
    (tmp_path / "traces").mkdir()
    np.savetxt(tmp_path / "traces" / "trace_000.csv", rows, delimiter=",", header=COLUMNS, comments="")
    trial = {"trial": 0, "success": False, "block_top_m": 0.04}
    (tmp_path / "metrics.json").write_text(json.dumps({"execution": execution, "action_steps": 5,
                                                       "per_trial": [trial]}))
    return tmp_path


def test_the_lead_is_split_by_the_place_in_the_chunk(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _eval_out(tmp_path)
    f = _script().chunk_figures(np.genfromtxt(out / "traces" / "trace_000.csv", delimiter=",", names=True), 0.04, 5)
    assert f["landed_s"] == pytest.approx(0.40)  # tick 10: 40 mm, within 1 mm of the face
    assert f["lead_z_by_place_mm"] == pytest.approx([1.0, 0.0, -1.0, -1.5, -2.0])
    assert f["lead_xy_mm"] == pytest.approx([3.0, 0.0]) and f["side_n"] == pytest.approx(4.0)
    assert f["press_n"] == pytest.approx(1.5) and f["depth_mm"] == pytest.approx(0.5)
    assert _script().main([str(out)]) == 0
    assert "| 0 | False | 0.40 | +1.00 / +0.00 / -1.00 / -1.50 / -2.00 | -0.70 |" in capsys.readouterr().out


def test_an_ensembled_evaluation_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="ensemble execution, not chunk"):
        _script().main([str(_eval_out(tmp_path, "ensemble"))])
