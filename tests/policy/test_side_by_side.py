"""Trainings side by side in their own processes (``filic.policy.side_by_side``): same weights as one alone."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from policy_fixtures import tiny_set_args
from safetensors.torch import load_file

from filic.errors import FilicError
from filic.policy import train
from filic.policy.side_by_side import TrainJob, logged_step, threads_per_job, train_side_by_side

ARGS = ("--steps", "6", "--val-every", "0", "--log-every", "2", "--seed", "3")


def _job(dataset: Path, run: Path, variant: str) -> TrainJob:
    argv = ("--dataset", str(dataset), "--out", str(run), "--variant", variant, *tiny_set_args(), *ARGS)
    return TrainJob(variant, run, argv, 6)


def test_side_by_side_runs_give_the_weights_of_a_run_alone(tiny_dataset: Path, tmp_path: Path) -> None:
    jobs = [_job(tiny_dataset, tmp_path / v, v) for v in ("pos", "pos_ef")]
    train_side_by_side(jobs, max_jobs=2, threads=1, poll_s=0.2)
    alone = tmp_path / "alone"
    assert train.main(["--dataset", str(tiny_dataset), "--out", str(alone), "--variant", "pos_ef", *tiny_set_args(),
                       *ARGS, "--threads", "1"]) == 0
    a = load_file(str(alone / "checkpoints/step_000006/model.safetensors"))
    b = load_file(str(tmp_path / "pos_ef/checkpoints/step_000006/model.safetensors"))
    assert a.keys() == b.keys() and all((a[k] - b[k]).abs().max().item() == 0.0 for k in a)
    for v in ("pos", "pos_ef"):
        metrics = json.loads((tmp_path / v / "metrics.json").read_text())
        assert (metrics["variant"], metrics["steps"], metrics["torch_threads"]) == (v, 6, 1)
        assert logged_step(tmp_path / v / "log.jsonl") == 6
        assert (tmp_path / v / "train.log").read_text().strip()  # the job's own output


def test_a_failed_job_is_named_and_the_others_finish(tiny_dataset: Path, tmp_path: Path) -> None:
    good = _job(tiny_dataset, tmp_path / "good", "pos")
    bad = _job(tmp_path / "no_such_dataset", tmp_path / "bad", "pos_jt")
    with pytest.raises(FilicError, match=r"training pos_jt failed \(exit [1-9]\d*\): .*no_such_dataset"):
        train_side_by_side([bad, good], max_jobs=1, threads=1, poll_s=0.2)
    assert json.loads((tmp_path / "good" / "metrics.json").read_text())["steps"] == 6


def test_threads_are_the_cores_shared_out() -> None:
    assert threads_per_job(3, cores=2) == 1
    assert threads_per_job(3, cores=16) == 5
    assert threads_per_job(1, cores=4) == 4
    with pytest.raises(FilicError, match="at least one job"):
        train_side_by_side([], max_jobs=0, threads=1)


def test_train_rejects_zero_threads(tiny_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(FilicError, match="--threads must be at least 1"):
        train.main(["--dataset", str(tiny_dataset), "--out", str(tmp_path / "r"), "--threads", "0"])
