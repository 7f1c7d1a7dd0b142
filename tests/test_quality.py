"""The linter and the type checker configured in pyproject.toml run as part of the tests."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("ruff") is None, reason="ruff not installed (pip install -e .[dev])")
def test_ruff_clean():
    result = subprocess.run(["ruff", "check", "src", "tests", "scripts"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-4000:]


def test_mypy_clean():
    pytest.importorskip("mypy")
    result = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-4000:]


def test_cli_help_and_unknown_command():
    ok = subprocess.run([sys.executable, "-m", "filic", "--help"], capture_output=True, text=True)
    assert ok.returncode == 0 and "estimator static-load" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "filic", "frobnicate"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown command" in bad.stderr
    err = subprocess.run([sys.executable, "-m", "filic", "estimator", "static-load", "--out", "/tmp/x", "--robot",
                          "nope"], capture_output=True, text=True)
    assert err.returncode == 2
    assert err.stderr.strip().startswith("filic: error: unknown robot") and "Traceback" not in err.stderr
