"""``filic bench policy`` runs and reports the contract's keys (no timing assertions)."""

from __future__ import annotations

import json
from pathlib import Path

from filic.policy import bench


def test_bench_cpu_preset_reports_contract_keys(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    args = ["--preset", "cpu", "--out", str(out), "--iters", "5", "--warmup", "1", "--rounds", "1", "--no-search",
            "--no-compile"]
    assert bench.main(args) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["params"] > 1_000_000 and m["backend"] in ("torch", "onnx")
    assert 0 < m["p50_ms"] <= m["p95_ms"]
    names = {c["setting"] for c in m["configs"]}
    assert {"torch-fp32-t1-96x128", "onnx-fp32-t1-96x128", "onnx-int8-t2-96x128"} <= names
    fp32 = [c for c in m["configs"] if c["precision"] == "fp32"]
    assert all(c["max_err_action_std"] < 1e-3 for c in fp32)  # same weights, same answer
