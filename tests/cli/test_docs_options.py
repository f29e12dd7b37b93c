"""The `coop ...` command lines of README.md, docs/ and examples/ use only options the command has."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.cli.test_help import COMMANDS

REPO = Path(__file__).resolve().parents[2]
FILES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *sorted((REPO / "examples").glob("*"))]
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")


def known_options(path: tuple[str, ...]) -> set[str]:
    out = {"--help"}
    for p in COMMANDS[path].params:
        out.update(getattr(p, "opts", []))
        out.update(getattr(p, "secondary_opts", []))
    return out


def command_lines() -> list[tuple[str, tuple[str, ...], str]]:
    """(where, command path, the text of its line up to the end of the code span) of every mention."""
    names = sorted({p[0] for p in COMMANDS}, key=len, reverse=True)
    start = re.compile(r"\bcoop (" + "|".join(map(re.escape, names)) + r")\b(?: (gap|acc|urgency)\b)?")
    out = []
    for f in FILES:
        for n, line in enumerate(f.read_text().splitlines(), 1):
            for m in start.finditer(line):
                path = (m[1], m[2]) if m[2] else (m[1],)
                if path not in COMMANDS:
                    continue
                rest = line[m.end():]
                rest = rest.split("`")[0].split("#")[0].split(" — ")[0]
                out.append((f"{f.name}:{n}", path, rest))
    return out


LINES = command_lines()


def test_the_docs_mention_commands() -> None:
    assert len(LINES) > 40


@pytest.mark.parametrize("where, path, text", LINES, ids=[w for w, _, _ in LINES])
def test_documented_options_exist(where, path, text) -> None:
    unknown = set(OPTION.findall(text)) - known_options(path)
    assert not unknown, f"{where}: coop {' '.join(path)} has no {sorted(unknown)}"
