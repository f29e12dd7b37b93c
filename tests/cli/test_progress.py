"""Progress on long work: a rich bar on stderr only when stderr is a terminal, a closing summary line
on stderr either way, never anything on stdout; one helper (coopcli/cli/progress.py) for every command."""

from __future__ import annotations

import io
import os
import pty
import re
import subprocess
import sys
from pathlib import Path

import pytest

from coopcli.cli.progress import progress

REPO = Path(__file__).resolve().parents[2]
TJ = REPO / "maps" / "t-junction.json"
SUMMARY = re.compile(r"^(?P<what>.+): (?P<done>\d+)(/(?P<total>\d+))?(?P<unit> [a-z ]+)? in \d+\.\d s(, .*)?$")
LONG_COMMANDS = ("render", "evaluate-prediction", "train", "import-dataset", "simulate", "generate-urgency-data",
                 "synth-dataset", "demo", "extract-labels", "report")


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_not_a_terminal_one_summary_line_on_stderr(capsys) -> None:
    with progress("train MLP_gap", total=3, unit="epochs") as bar:
        for ep in range(1, 4):
            bar.update(ep, info=f"loss {0.5 / ep:.3f}")
    out = capsys.readouterr()
    assert out.out == ""
    lines = out.err.splitlines()
    assert len(lines) == 1 and SUMMARY.match(lines[0]), out.err
    assert lines[0].startswith("train MLP_gap: 3/3 epochs in ") and lines[0].endswith("loss 0.167")


def test_stages_close_with_their_own_line(capsys) -> None:
    with progress("demo", unit="scenes") as bar:
        bar.stage("demo: scenes", 0, 2)  # nothing done yet: renamed, not closed
        bar.stage("demo: scenes", 2, 2)
        bar.stage("demo: sweep", 0, 4, unit="runs")
        bar.stage("demo: sweep", 4, 4)
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(" in ")[0] for line in lines] == ["demo: scenes: 2/2 scenes", "demo: sweep: 4/4 runs"]


def test_no_summary_when_the_work_fails(capsys) -> None:
    with pytest.raises(ValueError):
        with progress("import", total=2, unit="recordings") as bar:
            bar.advance()
            raise ValueError("bad recording")
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_a_terminal_gets_the_bar_on_stderr(monkeypatch, capsys) -> None:
    term = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", term)
    with progress("simulate", total=4, unit="runs") as bar:
        for _ in range(4):
            bar.advance()
    assert capsys.readouterr().out == ""
    shown = term.getvalue()
    assert "simulate: 4/4 runs in " in shown
    assert "\x1b[" in shown  # rich drew (and cleared) a live bar


@pytest.mark.parametrize("tty", [False, True], ids=["stderr piped", "stderr a terminal"])
def test_command_progress_goes_to_stderr_only(tmp_path, tty) -> None:
    args = [sys.executable, "-m", "coopcli.cli.main", "synth-dataset", "--map", str(TJ), "--minutes", "0.5",
            "--recording-minutes", "0.25", "-o", str(tmp_path / "rec")]
    env = {**os.environ, "COLUMNS": "120"}
    if tty:
        primary, secondary = pty.openpty()
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=secondary, text=True, env=env)
        os.close(secondary)
        out, _ = proc.communicate(timeout=600)
        err = b""
        while True:
            try:
                chunk = os.read(primary, 65536)
            except OSError:
                break
            if not chunk:
                break
            err += chunk
        os.close(primary)
        err = err.decode(errors="replace")
    else:
        done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=600)
        proc, out, err = done, done.stdout, done.stderr
    assert proc.returncode == 0, err
    assert [line.split(":")[0] for line in out.splitlines()] == ["recording 00", "recording 01", str(tmp_path / "rec")]
    assert "\x1b" not in out and "━" not in out
    assert "synth-dataset: 2/2 recordings in " in err
    if tty:
        assert "\x1b[" in err
    else:
        assert [line for line in err.splitlines() if line.strip()] == [err.strip()]  # the one summary line
        assert SUMMARY.match(err.strip())


def test_one_progress_helper() -> None:
    cli = REPO / "coopcli" / "cli"
    for f in cli.glob("*.py"):
        text = f.read_text()
        if f.name != "progress.py":
            assert not re.search(r"(from|import) rich\b", text), f"{f.name} uses rich directly"
            assert not re.search(r"\b_progress\b", text), f.name  # no private helper shared across modules


@pytest.mark.parametrize("name", LONG_COMMANDS)
def test_long_commands_use_the_helper(name) -> None:
    import inspect

    from tests.cli.test_help import COMMANDS

    fns = [c.callback for p, c in COMMANDS.items() if p[0] == name]
    src = "".join(inspect.getsource(inspect.getmodule(f)) for f in fns)
    assert "progress(" in src, name
