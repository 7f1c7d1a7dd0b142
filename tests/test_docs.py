"""The documentation stays true to the code: its links resolve and docs/commands.md names the CLI's real flags."""

import re
from pathlib import Path

import pytest

from filic.cli import ROUTES, main

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
SECTION = re.compile(r"^## filic (.+)$", re.M)
OPTION = re.compile(r"^- `(--[a-z][a-z0-9-]*)", re.M)


def _relative_links(path: Path) -> list[str]:
    return [m for m in LINK.findall(path.read_text()) if "://" not in m and not m.startswith("mailto:")]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(path):
    missing = [link for link in _relative_links(path) if not (path.parent / link).exists()]
    assert not missing, f"{path.name} links to missing files: {missing}"


def _command_sections() -> dict[tuple[str, ...], str]:
    text = (ROOT / "docs" / "commands.md").read_text()
    heads = list(SECTION.finditer(text))
    sections = {}
    for i, head in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else len(text)
        sections[tuple(head.group(1).split())] = text[head.end():end]
    return sections


def test_every_command_has_a_section():
    assert set(_command_sections()) == set(ROUTES)


@pytest.mark.parametrize("words", sorted(ROUTES), ids=" ".join)
def test_documented_options_exist(words, capsys):
    with pytest.raises(SystemExit) as stop:
        main([*words, "--help"])
    assert stop.value.code == 0
    help_text = capsys.readouterr().out
    options = OPTION.findall(_command_sections()[words])
    unknown = [flag for flag in options if not re.search(rf"{re.escape(flag)}(?![\w-])", help_text)]
    assert not unknown, f"docs/commands.md documents options that `filic {' '.join(words)}` lacks: {unknown}"
