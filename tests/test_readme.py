"""Every `python train.py ...` command of README.md and docs/ parses as written (tyro, the real CLI), and the
README stays one screen."""

from __future__ import annotations

import pathlib
import shlex

import pytest

import train

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def commands() -> list[tuple[str, list[str]]]:
    """(page: line, argv) of every `python train.py` command inside a page's code blocks."""
    found = []
    for page in PAGES:
        in_code = False
        for n, line in enumerate(page.read_text().splitlines(), 1):
            if line.startswith("```"):
                in_code = not in_code
                continue
            if in_code and "python train.py" in line:
                command = line.split("python train.py", 1)[1].split("#", 1)[0]
                found.append((f"{page.name}:{n}", shlex.split(command)))
    return found


def test_the_pages_have_commands() -> None:
    assert len([c for c in commands() if c[0].startswith("README")]) >= 8


@pytest.mark.parametrize("where, argv", commands(), ids=[c[0] for c in commands()])
def test_documented_command_parses(where: str, argv: list[str], capsys: pytest.CaptureFixture) -> None:
    if "--help" in argv:
        with pytest.raises(SystemExit) as exit_:
            train.parse(argv)
        assert exit_.value.code == 0 and "usage" in capsys.readouterr().out
    else:
        train.parse(argv)  # a bad flag or value is a SystemExit(2) from tyro


def test_readme_is_one_screen_of_at_most_6_kb() -> None:
    assert len((ROOT / "README.md").read_bytes()) <= 6 * 1024
