"""``filic experiment fig3``: demonstration traces with contact events, and the static-load figure beside them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from filic.cli import main
from filic.data.lerobot import LeRobotDataset


def test_fig3_marks_touch_where_the_plant_shows_contact(tmp_path: Path) -> None:
    """A DART recording (the estimate reads several N in free air): the t1 touch mark of the corrective
    demonstration lies at the peg's first true contact, not in the air before it."""
    data, static, out = tmp_path / "demos", tmp_path / "static", tmp_path / "fig3"
    assert main(["collect", "--episodes", "2", "--out", str(data), "--workers", "1", "--image-size", "32x48",
                 "--command-noise-mm", "1.5"]) == 0
    assert main(["estimator", "static-load", "--out", str(static), "--profile", "ideal", "--poses", "1",
                 "--samples", "3"]) == 0
    assert main(["experiment", "fig3", "--out", str(out), "--dataset", str(data), "--static-load", str(static)]) == 0
    report = (out / "report.md").read_text()
    assert "![Fig. 3](fig3.png)" in report and "static_load.png" in report and "version 1" not in report
    assert (out / "fig3.png").stat().st_size > 10_000
    described = {d["episode"]: d for d in json.loads((out / "metrics.json").read_text())["episodes"]}
    corrective = next(e for e, d in described.items() if d["corrective"])
    touch = dict((name, step) for name, step in described[corrective]["events"])["touch"]
    true_force = np.linalg.norm(LeRobotDataset.open(data).episode(corrective)["observation.wrench_true"][:, :3], axis=1)
    first_contact = int(np.flatnonzero(true_force >= 1.0)[0])
    assert abs(touch - first_contact) <= 2  # frames (25 Hz)

    # a recording of the earlier expert, whose force-only cue fired early under DART: the report says so
    record_path = data / "meta" / "filic_collection.json"
    record = json.loads(record_path.read_text())
    del record["expert_version"]
    record_path.write_text(json.dumps(record))
    assert main(["experiment", "fig3", "--out", str(out), "--dataset", str(data), "--static-load", str(static)]) == 0
    assert "scripted expert (version 1)" in (out / "report.md").read_text()
