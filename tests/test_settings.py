"""Command-line values shared by the commands (filic.settings)."""

from __future__ import annotations

from pathlib import Path

import pytest

from filic.cli import main as cli_main
from filic.errors import FilicError
from filic.settings import parse_set, parse_size


def test_parse_size_keeps_the_written_order() -> None:
    assert parse_size("96x128", "--image-size") == (96, 128)
    assert parse_size("640X480", "--camera-size", layout="WxH") == (640, 480)
    assert parse_size("33x49", "--image-size") == (33, 49)  # odd sizes pass unless even=True


@pytest.mark.parametrize(("text", "kwargs", "message"), [
    ("96", {}, "--image-size takes HxW in pixels, e.g. 96x128"),
    ("96x128x3", {}, "takes HxW"),
    ("axb", {}, "takes HxW"),
    ("640", {"layout": "WxH"}, "takes WxH in pixels, e.g. 640x480"),
    ("8x128", {}, "must be 16..4096 pixels per side"),
    ("96x5000", {}, "must be 16..4096 pixels per side"),
    ("-96x128", {}, "must be 16..4096"),
    ("33x48", {"even": True}, "must be even per side"),
])
def test_parse_size_rejects(text: str, kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(FilicError, match=message):
        parse_size(text, "--image-size", **kwargs)  # type: ignore[arg-type]


def test_parse_set_reads_json_and_keeps_text() -> None:
    assert parse_set(["image-size=[8, 8]", "lr=1e-4", "name=abc"]) == {"image_size": (8, 8), "lr": 1e-4,
                                                                       "name": "abc"}
    with pytest.raises(FilicError, match="--expert-set expects FIELD=JSON"):
        parse_set(["lr"], "--expert-set")


@pytest.mark.parametrize("argv", [
    ["collect", "--episodes", "1", "--image-size", "31x48"],
    ["train", "--dataset", "nowhere", "--image-size", "96"],  # checked before the dataset is opened
    ["experiment", "table2", "--image-size", "96x127"],
])
def test_each_command_rejects_a_bad_size_in_one_line(argv: list[str], tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("filic: error: --image-size") and "\n" not in err
    assert not (tmp_path / "x").exists()  # refused before anything is written
