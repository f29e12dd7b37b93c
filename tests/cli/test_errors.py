"""One error format: every bad option of every command is ONE line `coop: error: WHERE: WHAT` on
stderr with exit code 2 (not click's usage box); messages name the file they are about; a reversed
seed range says so; Ctrl-C on a sweep says how many runs are saved and that a rerun resumes (130).

Most cases call `coopcli.cli.main.main` in-process (the same edge as the console script); the
subprocess cases check `python -m coopcli.cli.main` itself.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from enum import Enum
from pathlib import Path

import pytest
import typer

from coopcli.cli.main import app, main
from tests.cli.params import item_type
from tests.cli.test_help import COMMANDS

REPO = Path(__file__).resolve().parents[2]
MAPS = REPO / "maps"
TJ = MAPS / "t-junction.json"


def run_main(capsys, *args) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as done:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return done.value.code, out.out, out.err


def one_line(code: int, err: str, *fragments: str) -> str:
    assert code == 2, (code, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("coop: error: "), lines[0]
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


def coop(*args, cwd: Path = REPO, **kw) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=600, **kw)


IDS = [" ".join(p) for p in COMMANDS]


@pytest.mark.parametrize("path", list(COMMANDS), ids=IDS)
def test_unknown_option_is_one_line(capsys, path) -> None:
    code, out, err = run_main(capsys, *path, "--no-such-option")
    one_line(code, err, "--no-such-option", "no such option")
    assert out == ""


def base_type(cmd, p) -> type:
    """The Python type a parameter's values have (the item type of a list)."""
    ann = item_type(cmd, p)
    return ann if isinstance(ann, type) else str


def bad_values(cmd) -> list[tuple[str, list[str]]]:
    """(what, args) for every option or argument that takes a number or a choice: a value it refuses."""
    out = []
    for p in cmd.params:
        kind = base_type(cmd, p)
        bad = "bogus" if issubclass(kind, Enum) else "not-a-number" if kind in (int, float) else None
        if bad is None or p.name == "help":
            continue
        if p.param_type_name == "argument":
            out.append((p.name.upper(), [bad]))
        elif not p.is_flag:
            out.append((max(p.opts, key=len), [max(p.opts, key=len), bad]))
    return out


CASES = [(path, what, args) for path, cmd in COMMANDS.items() for what, args in bad_values(cmd)]


def test_every_command_has_a_checked_option() -> None:
    assert {" ".join(p) for p, _, _ in CASES} >= {"simulate", "render", "show-map", "import-map", "train gap", "demo"} - {"demo"}


@pytest.mark.parametrize("path, what, args", CASES, ids=[f"{' '.join(p)} {w}" for p, w, _ in CASES])
def test_bad_option_value_is_one_line_naming_it(capsys, path, what, args) -> None:
    code, out, err = run_main(capsys, *path, *args)
    one_line(code, err, what)
    assert out == ""


REQUIRED = [path for path, cmd in COMMANDS.items() if any(p.required for p in cmd.params)]


@pytest.mark.parametrize("path", REQUIRED, ids=[" ".join(p) for p in REQUIRED])
def test_missing_required_option_is_one_line(capsys, path) -> None:
    code, _, err = run_main(capsys, *path)
    one_line(code, err, "missing")


def test_command_line_errors_are_one_line(capsys) -> None:
    one_line(*run_main(capsys, "no-such-command")[::2], "no such command 'no-such-command'")
    one_line(*run_main(capsys, "report", "a.sqlite", "b.sqlite", "-o", "rep")[::2], "coop report", "unexpected extra argument")
    one_line(*run_main(capsys, "simulate", "--map")[::2], "--map", "requires an argument")


def test_option_errors_through_the_console_edge(tmp_path) -> None:
    res = coop("show-map", TJ, "-o", tmp_path / "x.png", "--dpi", "-3")
    line = one_line(res.returncode, res.stderr, "--dpi", "must be")
    assert line.startswith("coop: error: --dpi: ") and "must be in [20, 1200]" in line
    assert "Usage:" not in res.stderr and "╭" not in res.stderr
    assert not (tmp_path / "x.png").exists()


def test_reversed_seed_range_says_so(capsys, tmp_path) -> None:
    code, _, err = run_main(capsys, "simulate", "--map", TJ, "--seeds", "9-3", "-o", tmp_path / "r.sqlite")
    one_line(code, err, "--seeds", "9-3", "reversed", "3-9")
    assert not (tmp_path / "r.sqlite").exists()


def test_unknown_planner_in_a_list_names_the_option(capsys, tmp_path) -> None:
    code, _, err = run_main(capsys, "simulate", "--map", TJ, "--planners", "none,bogus", "-o", tmp_path / "r.sqlite")
    one_line(code, err, "--planners", "bogus", "fifo")


# --- messages name the file ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def tracks(tmp_path_factory) -> Path:
    from coopcli.evaluation.synthetic import synthetic_tracks
    from coopcli.map.scenario_io import load_scenario

    path = tmp_path_factory.mktemp("rec") / "tracks.parquet"
    synthetic_tracks(load_scenario(MAPS / "main-road.json"), 1, duration=20.0, flow=0.12, seed=3).to_parquet(path)
    return path


def test_extract_labels_names_the_bad_tracks_file(capsys, tracks, tmp_path) -> None:
    import pandas as pd

    bad = tmp_path / "other-map.parquet"
    pd.read_parquet(tracks).assign(route_id="not-a-route").to_parquet(bad)
    code, _, err = run_main(capsys, "extract-labels", tracks, bad, "--map", MAPS / "main-road.json", "-o", tmp_path / "lab")
    line = one_line(code, err, "other-map.parquet", "not-a-route")
    assert str(tracks) not in line
    assert not (tmp_path / "lab").exists()


def test_extract_labels_names_both_files_of_one_recording(capsys, tracks, tmp_path) -> None:
    copy = tmp_path / "copy.parquet"
    copy.write_bytes(tracks.read_bytes())
    code, _, err = run_main(capsys, "extract-labels", tracks, copy, "--map", MAPS / "main-road.json", "-o", tmp_path / "lab")
    one_line(code, err, str(tracks), "copy.parquet", "syn00 are in")


def test_train_names_the_labels_folder(capsys, tmp_path) -> None:
    import numpy as np
    import pandas as pd

    from coopcli.models.protocol import GAP_FEATURE_NAMES

    lab = tmp_path / "labels-one-recording"
    lab.mkdir()
    rng = np.random.default_rng(0)
    gap = pd.DataFrame(rng.uniform(0, 20, (40, len(GAP_FEATURE_NAMES))), columns=list(GAP_FEATURE_NAMES))
    gap.assign(i_first=rng.random(40) < 0.5, follow_up=False, recording_id="r0", scene_kind="main_road").to_parquet(lab / "gap.parquet")
    code, _, err = run_main(capsys, "train", "gap", lab, "-o", tmp_path / "model", "--epochs", "1")
    one_line(code, err, "labels-one-recording", "2 recordings")
    assert not (tmp_path / "model").exists()


def test_simulate_names_the_missing_map_and_config(capsys, tmp_path) -> None:
    code, _, err = run_main(capsys, "simulate", "--map", tmp_path / "gone.json", "-o", tmp_path / "r.sqlite")
    one_line(code, err, "gone.json", "not found")
    code, _, err = run_main(capsys, "simulate", "--map", TJ, "--config", tmp_path / "gone.toml", "-o", tmp_path / "r.sqlite")
    one_line(code, err, "gone.toml", "not found")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('planners = ["none", "bogus"]\n')
    code, _, err = run_main(capsys, "simulate", "--map", TJ, "--config", cfg, "-o", tmp_path / "r.sqlite")
    one_line(code, err, "sweep.toml", "bogus")
    assert not (tmp_path / "r.sqlite").exists()


# --- Ctrl-C on a sweep -----------------------------------------------------------------------------


def test_interrupted_sweep_says_what_is_saved(capsys, tmp_path, monkeypatch) -> None:
    import coopcli.experiments.runner as runner
    from tests.experiments.fake_runs import fake_run

    calls = []

    def interrupting(scenario, planner, cav_share, seed, options):
        calls.append(seed)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return fake_run(scenario, planner, cav_share, seed, options)

    monkeypatch.setattr(runner, "check_sim_config", lambda options: None)
    monkeypatch.setattr(runner, "simulate_with_options", interrupting)
    store = tmp_path / "r.sqlite"
    code, _, err = run_main(capsys, "simulate", "--map", TJ, "--planners", "none", "--cav-shares", "0", "--seeds", "0-9",
                            "--duration", "10", "--jobs", "1", "--batch", "1", "-o", store)  # one run per task: each is saved
    assert code == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0] == (f"coop: interrupted: {store}: 3 of 10 runs saved; rerun the same command to resume "
                        "(it does only the missing runs)")


@pytest.mark.slow
def test_ctrl_c_on_a_real_sweep(tmp_path) -> None:
    store = tmp_path / "r.sqlite"
    proc = subprocess.Popen([sys.executable, "-m", "coopcli.cli.main", "simulate", "--map", TJ, "--planners", "none",
                             "--cav-shares", "0", "--seeds", "0-40", "--duration", "10", "--jobs", "1", "-o", store],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        time.sleep(0.5)
        if store.is_file():
            try:
                with sqlite3.connect(store) as db:
                    if db.execute("SELECT COUNT(*) FROM runs WHERE status = 'ok'").fetchone()[0] >= 1:
                        break
            except sqlite3.DatabaseError:
                pass
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: SIGINT to the process group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "runs saved; rerun the same command to resume" in err
    assert "Traceback" not in err


def test_no_args_shows_the_help() -> None:
    res = coop()
    assert res.returncode == 2
    assert "Usage: coop" in res.stderr and "simulate" in res.stderr


def test_app_has_no_rich_markup() -> None:
    assert typer.main.get_command(app).rich_markup_mode is None
