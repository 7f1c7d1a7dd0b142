"""Several ``filic train`` runs side by side, one process each (``filic experiment table2 --train-jobs``).

A cpu-preset training barely gains from a second torch thread (86.5 against 83.7 samples/s on 2 cores), so on a
CPU machine N trainings with cores / N threads each finish sooner than the same trainings one after another with
every core. Each job runs ``python -m filic train ARGV --threads T`` with its output in ``RUN/train.log``; a
progress bar per job follows its ``RUN/log.jsonl``. A job's weights depend on T only: the same job run alone with
``filic train --threads T`` gives the same checkpoint.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from filic.errors import FilicError


@dataclass(frozen=True)
class TrainJob:
    """One ``filic train`` invocation: ``argv`` holds its arguments (``--out`` among them, not ``--threads``)."""

    name: str
    run: Path
    argv: tuple[str, ...]
    steps: int  # the run's total steps, for the progress bar


def available_cores() -> int:
    """Cores this process may use (its CPU affinity, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def threads_per_job(jobs: int, cores: int | None = None) -> int:
    """Torch threads of each of ``jobs`` side-by-side trainings: the cores shared out, at least one."""
    return max(1, (available_cores() if cores is None else cores) // max(1, jobs))


def train_side_by_side(jobs: Sequence[TrainJob], max_jobs: int, threads: int, poll_s: float = 2.0) -> None:
    """Run ``jobs``, at most ``max_jobs`` at a time, each with ``threads`` torch threads.

    A job that fails does not stop the others (each keeps its completed checkpoints); once all have ended, the
    first failure is a FilicError with its log's last line. Ctrl-C stops every job, leaving its last checkpoint."""
    if max_jobs < 1 or threads < 1:
        raise FilicError(f"side-by-side training needs at least one job and one thread, got {max_jobs} and {threads}")
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    env.pop("FILIC_PROGRESS", None)  # the jobs write to files: their own bars would only fill the logs
    waiting = list(jobs)
    running: list[tuple[TrainJob, subprocess.Popen[bytes]]] = []
    failed: list[tuple[TrainJob, int]] = []
    bars = _Bars(jobs)
    try:
        while waiting or running:
            while waiting and len(running) < max_jobs:
                job = waiting.pop(0)
                job.run.mkdir(parents=True, exist_ok=True)
                with open(job.run / "train.log", "ab") as log:
                    cmd = [sys.executable, "-m", "filic", "train", *job.argv, "--threads", str(threads)]
                    running.append((job, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)))
            time.sleep(poll_s)
            for job, proc in list(running):
                bars.update(job)
                if proc.poll() is not None:
                    running.remove((job, proc))
                    if proc.returncode != 0:
                        failed.append((job, proc.returncode))
    except BaseException:
        for _, proc in running:
            proc.terminate()
        for _, proc in running:
            proc.wait()
        raise
    finally:
        bars.close()
    if failed:
        job, rc = failed[0]
        raise FilicError(f"training {job.name} failed (exit {rc}): {_last_line(job.run / 'train.log')} "
                         f"(full output in {job.run / 'train.log'})")


def _last_line(path: Path) -> str:
    try:
        lines = [line for line in path.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return "no output"
    return lines[-1].strip() if lines else "no output"


def logged_step(log_path: Path) -> int:
    """The last step a run's ``log.jsonl`` records (0 before its first line)."""
    try:
        lines = log_path.read_text().splitlines()
    except OSError:
        return 0
    for line in reversed(lines):
        try:
            return int(json.loads(line)["step"])
        except (ValueError, KeyError, TypeError):
            continue  # a line being written
    return 0


class _Bars:
    """One tqdm bar per job on stderr; silent when stderr is not a terminal unless FILIC_PROGRESS=1."""

    def __init__(self, jobs: Sequence[TrainJob]) -> None:
        from tqdm import tqdm

        disable = not (sys.stderr.isatty() or os.environ.get("FILIC_PROGRESS") == "1")
        self._bars = {job.name: tqdm(total=job.steps, desc=f"train {job.name}", position=i, disable=disable,
                                     dynamic_ncols=True, leave=False) for i, job in enumerate(jobs)}

    def update(self, job: TrainJob) -> None:
        bar = self._bars[job.name]
        bar.update(max(0, min(job.steps, logged_step(job.run / "log.jsonl")) - bar.n))

    def close(self) -> None:
        for bar in self._bars.values():
            bar.close()
