"""The rendered `--help` of every command: each has help text, and nothing in brackets is lost.

Rich markup (typer's default) took every `[...]` for a style tag: units such as `[s]`, `[m]`, `[deg]`
and the extras of install hints (`pip install 'coopcli[sumo]'` was shown as `'coopcli'`) vanished.
"""

from __future__ import annotations

import re

import pytest
import typer
from typer.testing import CliRunner

from coopcli.cli.main import app

BRACKETS = re.compile(r"\[[^\]\n]*\]")


def leaf_commands() -> dict[tuple[str, ...], object]:
    """Every runnable command of `coop` by its path, e.g. ("train", "gap")."""
    out: dict[tuple[str, ...], object] = {}

    def walk(cmd, path: tuple[str, ...]) -> None:
        subs = getattr(cmd, "commands", None)
        if subs:
            for name, sub in subs.items():
                walk(sub, (*path, name))
        else:
            out[path] = cmd

    walk(typer.main.get_command(app), ())
    return out


COMMANDS = leaf_commands()


def squash(text: str) -> str:
    return " ".join(text.split())


def rendered_help(path: tuple[str, ...]) -> str:
    res = CliRunner().invoke(app, [*path, "--help"], terminal_width=100)
    assert res.exit_code == 0, res.output
    return res.output


def declared_texts(cmd) -> list[str]:
    return [cmd.help or ""] + [getattr(p, "help", None) or "" for p in cmd.params]


def test_the_command_list_is_complete() -> None:
    names = {" ".join(p) for p in COMMANDS}
    assert {"import-map", "show-map", "generate-map", "import-dataset", "synth-dataset", "extract-labels",
            "train gap", "train acc", "train urgency", "evaluate-prediction", "generate-urgency-data", "simulate",
            "report", "render", "demo"} <= names


@pytest.mark.parametrize("path", list(COMMANDS), ids=[" ".join(p) for p in COMMANDS])
def test_every_command_and_option_has_help_text(path) -> None:
    cmd = COMMANDS[path]
    assert (cmd.help or "").strip(), f"coop {' '.join(path)} has no help text"
    for p in cmd.params:
        if p.name == "help" or getattr(p, "hidden", False):
            continue
        assert (getattr(p, "help", None) or "").strip(), f"coop {' '.join(path)}: {p.name} has no help text"


@pytest.mark.parametrize("path", list(COMMANDS), ids=[" ".join(p) for p in COMMANDS])
def test_bracketed_text_survives_in_rendered_help(path) -> None:
    shown = squash(rendered_help(path))
    for text in declared_texts(COMMANDS[path]):
        for token in BRACKETS.findall(text):
            assert squash(token) in shown, f"coop {' '.join(path)} --help lost {token!r}"


@pytest.mark.parametrize("path, fragments", [
    (("simulate",), ["[s]", "pip install 'coopcli[sumo]'"]),
    (("import-map",), ["[m]"]),
    (("synth-dataset",), ["[deg]", "[min]", "[m]"]),
    (("train", "acc"), ["[rl]"]),
    (("render",), ["[s]", "[0, 1]"]),
])
def test_units_and_extras_are_shown(path, fragments) -> None:
    shown = squash(rendered_help(path))
    for f in fragments:
        assert f in shown, f"coop {' '.join(path)} --help lacks {f!r}"


def test_root_help_lists_every_command() -> None:
    shown = rendered_help(())
    for path in COMMANDS:
        assert path[0] in shown
