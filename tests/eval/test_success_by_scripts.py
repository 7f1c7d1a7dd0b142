"""``scripts/success_by_hole.py`` and ``success_by_payload.py``: a table2 OUT's successes split by where the hole was
drawn and by the tool's payload."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _script(name: str = "success_by_hole"):  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _out(tmp_path: Path, hole_range_m: float, trials: list[dict[str, object]] | None = None,
         **record: float) -> Path:
    meta = tmp_path / "dataset" / "meta"
    meta.mkdir(parents=True)
    (meta / "filic_collection.json").write_text(json.dumps({"episodes": 4, "attempts": [],
                                                             "hole_range_m": hole_range_m, **record}))
    trials = trials or [{"seed": 0, "success": True, "hole_xy_m": [0.36 + 0.002, -0.001]},  # near, dx > 0, dy < 0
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


def test_trials_split_by_payload(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    trials = [{"seed": 0, "success": True, "payload_kg": 0.05}, {"seed": 1, "success": False, "payload_kg": 0.15},
              {"seed": 2, "success": True, "payload_kg": 0.95}, {"seed": 3, "success": False, "payload_kg": 0.25}]
    out = _out(tmp_path, 0.001, trials, payload_kg=1.0)
    assert _script("success_by_payload").main([str(out), "--bins", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "successes per payload range (0-500 / 500-1000 g)"
    assert lines[1] == "pos: 2/4; 1/3 / 1/1; mean payload of failures 200 g, of successes 500 g"


def test_a_recording_without_a_payload_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _script("success_by_payload").main([str(_out(tmp_path, 0.001))]) == 2
    assert "recorded without a payload" in capsys.readouterr().err


def test_a_corrupt_evaluation_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _out(tmp_path, 0.03)
    (out / "eval" / "pos_ef").mkdir()
    (out / "eval" / "pos_ef" / "metrics.json").write_text('{"success_rate": 0.5')  # truncated
    assert _script().main([str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("success_by_hole: ") and "pos_ef" in err and len(err.splitlines()) == 1


def test_an_out_trained_on_another_dataset_reads_that_recording(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    """``table2 --dataset D``: OUT holds no recording of its own; its metrics.json names D, or ``--dataset D`` does."""
    out = _out(tmp_path, 0.03)
    shared = tmp_path / "shared"
    (out / "dataset").rename(shared)
    assert _script().main([str(out)]) == 2
    assert "give --dataset D" in capsys.readouterr().err
    assert _script().main([str(out), "--dataset", str(shared)]) == 0
    (out / "metrics.json").write_text(json.dumps({"dataset": str(shared)}))
    assert _script().main([str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "pos: 2/4; 1/1 / 0/1 / 1/2; 0/2 / 2/2; 1/1 / 1/3"


def _seed_out(root: Path, successes: dict[str, int], record: dict[str, object]) -> Path:
    """A table2 OUT of one training seed: its recording's record and 4 trials per variant, the first ones won."""
    (root / "dataset" / "meta").mkdir(parents=True)
    (root / "dataset" / "meta" / "filic_collection.json").write_text(json.dumps(record))
    for v, won in successes.items():
        trials = [{"trial": i, "seed": i, "success": i < won, "time_s": 5.0, "peak_force_n": 10.0,
                   "payload_kg": 0.1 + 0.25 * i} for i in range(4)]
        (root / "eval" / v).mkdir(parents=True)
        (root / "eval" / v / "metrics.json").write_text(json.dumps({"per_trial": trials}))
    return root


def test_seeds_run_as_separate_outs_pool_as_table2_pools_its_seeds(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    record = {"episodes": 4, "attempts": [], "payload_kg": 1.0}
    a = _seed_out(tmp_path / "s0", {"pos": 1, "pos_jt": 3, "pos_ef": 4}, record)
    b = _seed_out(tmp_path / "s1", {"pos": 2, "pos_jt": 4, "pos_ef": 3}, record)
    assert _script("pool_seeds").main([str(a), str(b), "--out", str(tmp_path / "pooled.md")]) == 0
    text = capsys.readouterr().out
    assert text == (tmp_path / "pooled.md").read_text()
    assert "| EE position | 1/4 | 2/4 | 37.5% (13.7-69.4) | 68.0% |" in text
    assert "| EE position + EE force | 4/4 | 3/4 | 87.5% (52.9-97.8) | 90.0% |" in text
    assert "| pos_ef vs pos_jt | +0.0 (per seed +25, -25) |" in text and "| comparison | Mantel-Haenszel" in text
    assert "| EE position | 2/2 (100%) | 1/4 (25%) | 0/2 (0%) |" in text  # payloads 0.1 | 0.35, 0.6 | 0.85 kg


def test_pooling_outs_of_different_recordings_or_without_a_variant_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = _seed_out(tmp_path / "s0", {"pos": 1, "pos_jt": 3, "pos_ef": 4}, {"attempts": [], "payload_kg": 1.0})
    b = _seed_out(tmp_path / "s1", {"pos": 2, "pos_jt": 4, "pos_ef": 3}, {"attempts": [], "payload_kg": 0.4})
    c = _seed_out(tmp_path / "s2", {"pos": 2, "pos_jt": 4}, {"attempts": [], "payload_kg": 1.0})
    assert _script("pool_seeds").main([str(a), str(b)]) == 2
    assert "not all trained on one recording" in capsys.readouterr().err
    assert _script("pool_seeds").main([str(a), str(c)]) == 2
    assert f"no pos_ef evaluation in eval of {c}" in capsys.readouterr().err
    assert _script("pool_seeds").main([str(a)]) == 2
    assert "at least two" in capsys.readouterr().err
    assert _script("pool_seeds").main([str(a), str(tmp_path / "s0" / ".")]) == 2
    assert "given twice" in capsys.readouterr().err


def test_outs_of_two_recordings_of_one_protocol_pool_with_across_recordings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """Recordings of one protocol made with other seeds differ in their seed and outcome only: pooled with
    ``--across-recordings``, each recording's pooled successes added; a different protocol is still refused."""
    protocol = {"episodes": 4, "payload_kg": 1.0, "expert_search": "spiral"}
    a = _seed_out(tmp_path / "r0s0", {"pos": 1, "pos_jt": 3, "pos_ef": 4},
                  {**protocol, "seed": 0, "attempts": [{"success": True}], "expert_success_rate": 1.0,
                   "dataset_size_mb": 14.8})
    b = _seed_out(tmp_path / "r1s0", {"pos": 2, "pos_jt": 4, "pos_ef": 3},
                  {**protocol, "seed": 1, "attempts": [], "expert_success_rate": 0.9, "seconds": 3.0,
                   "dataset_size_mb": 14.6})  # the video's size is an outcome too (forty-first session)
    c = _seed_out(tmp_path / "r1s1", {"pos": 0, "pos_jt": 2, "pos_ef": 4}, {})
    (c / "dataset").rename(tmp_path / "gone")  # c trained on b's recording (table2 --dataset), named in metrics.json
    (c / "metrics.json").write_text(json.dumps({"dataset": str(b / "dataset")}))
    assert _script("pool_seeds").main([str(a), str(b), str(c)]) == 2
    assert "--across-recordings" in capsys.readouterr().err
    figure = tmp_path / "pooled.png"
    assert _script("pool_seeds").main([str(a), str(b), str(c), "--across-recordings", "--figure", str(figure)]) == 0
    text = capsys.readouterr().out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "![each training and the pooled rates](pooled.png)" in text
    assert _script("pool_seeds").main([str(a), str(b), "--across-recordings", "--figure", str(tmp_path / "p.md")]) == 2
    assert "must name a .png" in capsys.readouterr().err
    assert text.startswith("3 table2 OUTs of 2 recordings of one protocol")
    assert "| EE position + EE force | 4/4 | 3/4 | 4/4 | 91.7% " in text
    assert f"| `{(a / 'dataset').resolve()}` (seed 0) | 1 | 1/4 (25.0%) | 3/4 (75.0%) | 4/4 (100.0%) |" in text
    assert f"| `{(b / 'dataset').resolve()}` (seed 1) | 2 | 2/8 (25.0%) | 6/8 (75.0%) | 7/8 (87.5%) |" in text
    monkeypatch.chdir(tmp_path)  # recordings under the working folder are shown relative to it, as on any machine
    assert _script("pool_seeds").main(["r0s0", "r1s0", "r1s1", "--across-recordings"]) == 0
    assert "| `r0s0/dataset` (seed 0) | 1 |" in capsys.readouterr().out
    d = _seed_out(tmp_path / "r2s0", {"pos": 1, "pos_jt": 1, "pos_ef": 1},
                  {**protocol, "seed": 2, "attempts": [], "expert_search": "direct"})
    assert _script("pool_seeds").main([str(a), str(d), "--across-recordings"]) == 2
    assert "not all recorded with one protocol" in capsys.readouterr().err


def test_archived_outs_pool_as_the_outs_do_and_an_archive_is_never_overwritten(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``scripts/archive_outs.py`` keeps each OUT's metrics and evaluations and its recording's record once; pooling the
    archive gives the OUTs' own report."""
    protocol = {"episodes": 4, "payload_kg": 1.0, "expert_search": "spiral", "attempts": []}
    a = _seed_out(tmp_path / "runs" / "r0s0", {"pos": 1, "pos_jt": 3, "pos_ef": 4}, {**protocol, "seed": 0})
    b = _seed_out(tmp_path / "runs" / "r1s0", {"pos": 2, "pos_jt": 4, "pos_ef": 3}, {**protocol, "seed": 1})
    c = _seed_out(tmp_path / "runs" / "r1s1", {"pos": 0, "pos_jt": 2, "pos_ef": 4}, {})
    (c / "dataset").rename(tmp_path / "gone")  # c trained on b's recording (table2 --dataset)
    for out, named in ((a, None), (b, None), (c, str(b / "dataset"))):
        (out / "metrics.json").write_text(json.dumps({"dataset": named, "trials": 4}))
    outs = [str(a), str(b), str(c)]
    assert _script("pool_seeds").main([*outs, "--across-recordings"]) == 0
    pooled = capsys.readouterr().out
    dest = tmp_path / "archive"
    assert _script("archive_outs").main([*outs, "--to", str(dest)]) == 0
    assert sorted(p.name for p in dest.iterdir()) == ["r0s0", "r1s0", "r1s1", "recordings"]
    assert sorted(p.name for p in (dest / "recordings").iterdir()) == ["r0s0", "r1s0"]  # c's is b's, kept once
    capsys.readouterr()
    archived = [str(dest / Path(out).name) for out in outs]
    assert _script("pool_seeds").main([*archived, "--across-recordings"]) == 0
    text = capsys.readouterr().out
    assert text.split("\n", 1)[1] == pooled.split("\n", 1)[1].replace(str(a / "dataset"), str(
        dest / "recordings" / "r0s0")).replace(str(b / "dataset"), str(dest / "recordings" / "r1s0"))
    assert _script("archive_outs").main([*outs, "--to", str(dest)]) == 0  # the same files again: nothing changes
    capsys.readouterr()
    (b / "eval" / "pos" / "metrics.json").write_text(json.dumps({"per_trial": []}))
    assert _script("archive_outs").main([str(b), "--to", str(dest)]) == 2
    assert "exists with other contents" in capsys.readouterr().err
    assert _script("archive_outs").main([str(tmp_path / "gone"), "--to", str(dest)]) == 2
    assert "no metrics.json" in capsys.readouterr().err
