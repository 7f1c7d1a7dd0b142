"""scripts/cue_equivalence.py: the held-out R^2 of a linear readout, and its command on a recording."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "cue_equivalence.py"


def _script():
    spec = importlib.util.spec_from_file_location("cue_equivalence", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_held_out_r2_is_one_for_an_affine_target_and_not_above_zero_for_noise() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3))
    groups = np.repeat(np.arange(20), 20)
    affine = np.column_stack([x @ [1.0, -2.0, 0.5] + 3.0, 0.1 * rng.normal(size=400) + x[:, 0]])
    r2 = _script().held_out_r2(x, affine, groups, 5)
    assert r2[0] > 0.999 and 0.95 < r2[1] < 1.0
    assert _script().held_out_r2(x, rng.normal(size=(400, 1)), groups, 5)[0] < 0.05


def test_the_command_reads_a_recording_and_refuses_a_missing_one(tmp_path: Path, capsys) -> None:
    from filic.cli import main as cli_main

    ds = tmp_path / "ds"
    assert cli_main(["collect", "--episodes", "2", "--out", str(ds), "--workers", "1", "--image-size", "16x16"]) == 0
    capsys.readouterr()
    assert _script().main([str(ds), "--folds", "2"]) == 0
    assert "held-out R^2 of the true contact force" in capsys.readouterr().out
    assert _script().main([str(tmp_path / "none")]) == 2
    assert "cue_equivalence:" in capsys.readouterr().err
