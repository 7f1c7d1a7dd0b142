"""``scripts/success_by_hole.py``: a table2 OUT's successes split by where the hole was drawn."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "success_by_hole.py"


def _script():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("success_by_hole", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _out(tmp_path: Path, hole_range_m: float) -> Path:
    meta = tmp_path / "dataset" / "meta"
    meta.mkdir(parents=True)
    record = {"episodes": 4, "attempts": [], "hole_range_m": hole_range_m}
    (meta / "filic_collection.json").write_text(json.dumps(record))
    trials = [{"seed": 0, "success": True, "hole_xy_m": [0.36 + 0.002, -0.001]},  # near, dx > 0, dy < 0
              {"seed": 1, "success": False, "hole_xy_m": [0.36 - 0.025, 0.004]},  # far, dx < 0
              {"seed": 2, "success": True, "hole_xy_m": [0.36 + 0.001, 0.028]},  # far (in y), dx > 0
              {"seed": 3, "success": False, "hole_xy_m": [0.36 - 0.012, 0.0]}]  # middle, dx < 0
    (tmp_path / "eval" / "pos").mkdir(parents=True)
    (tmp_path / "eval" / "pos" / "metrics.json").write_text(json.dumps({"per_trial": trials}))
    return tmp_path


def test_trials_split_by_the_holes_offset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _script().main([str(_out(tmp_path, 0.03))]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("successes per hole offset (0-10 / 10-20 / 20-30 mm")
    assert lines[1] == "pos: 2/4; 1/1 / 0/1 / 1/2; 0/2 / 2/2; 1/1 / 1/3"


def test_an_out_without_a_recording_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _script().main([str(tmp_path)]) == 2
    assert "holds no FILIC recording" in capsys.readouterr().err
