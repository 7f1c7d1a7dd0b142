"""The README's main job, end to end at toy size (the real run takes about ten minutes)."""

import json

import pytest

from filic.cli import main
from filic.eval.table2 import DEFAULT_COMMAND_NOISE_MM, DEFAULT_FRICTION_COMPENSATION, recording_note


def test_demo_small(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--demos", "3", "--steps", "5", "--trials", "1", "--workers", "1",
                 "--contact-search-mm", "1.5"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collection"]["episodes"] == 3
    # recorded with table2's protocol, and the report says which
    assert metrics["collection"]["command_noise_m"] == pytest.approx(DEFAULT_COMMAND_NOISE_MM / 1000)
    assert metrics["collection"]["friction_compensation"] == DEFAULT_FRICTION_COMPENSATION
    assert metrics["train"]["steps"] == 5
    assert metrics["eval"]["trials"] == 1
    report = (out / "report.md").read_text()
    for figure in ("static_load/static_load.png", "view/episode_1.png", "run_pos_ef/loss.png"):
        assert figure in report and (out / figure).exists()
    assert "filic experiment table2" in report
    assert recording_note(metrics["collection"]) in report
    assert metrics["eval"]["contact_search_mm"] == 1.5 and "with the contact search (1.5 mm spiral" in report
    assert metrics["collection"]["expert_version"] == 2 and "expert version 1" not in report


def test_demo_refuses_an_impossible_contact_search(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "d"), "--contact-search-mm", "20"]) == 2
    assert "contact search amplitude" in capsys.readouterr().err
    assert not (tmp_path / "d" / "dataset").exists()
