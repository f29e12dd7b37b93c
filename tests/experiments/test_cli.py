"""`coop simulate` and `coop report` end to end (the fake simulator in-process, and the real one)."""

from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

import coopcli.experiments.runner as runner
from coopcli.cli.main import app
from coopcli.report.sweep_report import CSV_COLUMNS
from tests.experiments.fake_runs import fake_run

REPO = Path(__file__).resolve().parents[2]
TJ = REPO / "maps" / "t-junction.json"
CLI = CliRunner()


def invoke(*args: str):
    return CLI.invoke(app, list(args), catch_exceptions=True)


def coop(*args, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """The real entry point: exit code and stderr as a user sees them."""
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def one_error_line(r: subprocess.CompletedProcess[str], code: int = 2) -> str:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("coop: error: "), r.stderr
    return lines[0]


@pytest.fixture
def fake_simulator(monkeypatch):
    monkeypatch.setattr(runner, "check_sim_config", lambda options: None)
    monkeypatch.setattr(runner, "simulate_with_options", fake_run)
    # a batch of runs is each run of the (patched) single-run simulator
    monkeypatch.setattr(runner, "simulate_batch_with_options", lambda scenario, keys, options: [
        runner.simulate_with_options(scenario, k.planner, k.cav_share, k.seed, options) for k in keys])


def count_runs(store: Path) -> dict:
    with sqlite3.connect(store) as db:
        return dict(db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall())


def test_simulate_and_report_with_fake_simulator(tmp_path, fake_simulator):
    store = tmp_path / "r.sqlite"
    args = ["simulate", "--map", str(REPO / "maps" / "t-*.json"), "--map", str(REPO / "maps" / "narrowing.json"),
            "--planners", "none,fifo", "--cav-shares", "0:1:0.5", "--seeds", "0-1", "--duration", "10",
            "--jobs", "1", "--no-progress", "-o", str(store)]
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    assert "24 runs (0 already done, 24 ok, 0 failed)" in r.output
    assert count_runs(store) == {"ok": 24}
    r = invoke(*args)  # rerun: nothing to do
    assert r.exit_code == 0 and "24 already done, 0 ok" in r.output
    rep, csv = tmp_path / "rep", tmp_path / "runs.csv"
    r = invoke("report", str(store), "-o", str(rep), "--csv", str(csv), "--n-boot", "200")
    assert r.exit_code == 0, r.output
    assert (rep / "report.md").is_file() and (rep / "report.html").is_file()
    assert (rep / "metrics-main_road.png").is_file() and (rep / "metrics-narrowing.png").is_file()
    df = pd.read_csv(csv)
    assert list(df.columns[: len(CSV_COLUMNS)]) == CSV_COLUMNS and len(df) == 24
    r = invoke("report", str(store), "-o", str(rep))
    assert r.exit_code != 0  # exists without --force


def test_opt_variants_are_planners_of_their_own_in_the_store_and_the_report(tmp_path, fake_simulator):
    store, rep = tmp_path / "r.sqlite", tmp_path / "rep"
    r = invoke("simulate", "--map", str(TJ), "--planners", "none,opt,opt+cut+complete,opt+complete+cut",
               "--cav-shares", "1", "--seeds", "0-1", "--duration", "10", "--jobs", "1", "--no-progress", "-o", str(store))
    assert r.exit_code == 0, r.output
    assert "6 runs (0 already done, 6 ok, 0 failed)" in r.output  # one variant, spelt twice, runs once
    r = invoke("report", str(store), "-o", str(rep), "--n-boot", "100")
    assert r.exit_code == 0, r.output
    md = (rep / "report.md").read_text()
    assert "| opt |" in md and "| opt+complete+cut |" in md


def test_simulate_config_file_with_overrides(tmp_path, fake_simulator):
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(f'maps = ["{TJ}"]\nplanners = ["none", "nc", "fifo"]\ncav_shares = [0.0, 0.4]\nseeds = "0-4"\nduration = 10.0\n')
    store = tmp_path / "r.sqlite"
    r = invoke("simulate", "--config", str(cfg), "--planner", "fifo", "--seeds", "0", "--jobs", "1", "--no-progress",
               "-o", str(store))
    assert r.exit_code == 0, r.output
    with sqlite3.connect(store) as db:
        rows = db.execute("SELECT planner, cav_share, seed FROM runs ORDER BY cav_share").fetchall()
    assert rows == [("fifo", 0.0, 0), ("fifo", 0.4, 0)]


def test_simulate_bad_options(tmp_path, fake_simulator):
    r = invoke("simulate", "--map", str(TJ), "--planner", "fifo", "--planners", "none", "-o", str(tmp_path / "r.sqlite"))
    assert r.exit_code != 0
    r = invoke("simulate", "--map", str(tmp_path / "nothing-*.json"), "-o", str(tmp_path / "r.sqlite"))
    assert r.exit_code != 0 and "no map matches" in str(r.exception)


def test_report_of_missing_store(tmp_path):
    r = invoke("report", str(tmp_path / "none.sqlite"), "-o", str(tmp_path / "rep"))
    assert r.exit_code != 0 and "results store not found" in str(r.exception)


def test_real_simulator_tiny_sweep(tmp_path):
    store = tmp_path / "r.sqlite"
    args = ["simulate", "--map", str(TJ), "--planners", "none,fifo", "--cav-share", "1.0", "--seeds", "0",
            "--duration", "10", "--jobs", "2", "--no-progress", "-o", str(store)]
    r = invoke(*args)
    assert r.exit_code == 0, r.output
    assert count_runs(store) == {"ok": 2}
    r = invoke(*args)
    assert "2 already done" in r.output
    r = invoke("report", str(store), "-o", str(tmp_path / "rep"), "--csv", str(tmp_path / "runs.csv"), "--n-boot", "100")
    assert r.exit_code == 0, r.output
    df = pd.read_csv(tmp_path / "runs.csv")
    assert set(df.status) == {"ok"} and (df.collisions_cav_cav == 0).all()


# ----------------------------------------------------------------------------- bad input: one line, exit 2, no store


@pytest.mark.parametrize("case", ["not-a-scenario-map", "not-json", "unknown-planner", "unknown-planner-option",
                                  "models-folder", "jobs-0"])
def test_simulate_checks_every_input_before_the_first_run(tmp_path, case):
    """A bad map, planner, model folder or option fails in one line (exit 2) and writes no store."""
    bad = tmp_path / "w.json"
    bad.write_text('{"hello": 1}\n' if case != "not-json" else "hello\n")
    (tmp_path / "empty" / "gap").mkdir(parents=True)
    args = {"not-a-scenario-map": ["--map", bad], "not-json": ["--map", TJ, "--map", bad],
            "unknown-planner": ["--map", TJ, "--planners", "none,fiffo"],
            "unknown-planner-option": ["--map", TJ, "--planners", "none,opt+fast"],
            "models-folder": ["--map", TJ, "--models", tmp_path / "empty"],
            "jobs-0": ["--map", TJ, "--jobs", "0"]}[case]
    store = tmp_path / "r.sqlite"
    r = coop("simulate", *args, "--duration", "5", "--seeds", "0", "--no-progress", "-o", store)
    line = one_error_line(r)
    expect = {"not-a-scenario-map": f"{bad}: $: missing field 'schema_version'", "not-json": f"{bad}: not JSON",
              "unknown-planner": "unknown planner(s) fiffo", "unknown-planner-option": "unknown option(s) fast of planner 'opt'",
              "models-folder": "cannot read prediction model",
              "jobs-0": "--jobs"}[case]
    assert expect in line
    assert not store.exists() and not any(p.name.startswith("r.sqlite") for p in tmp_path.iterdir())


def test_simulate_exits_1_with_the_count_and_the_first_error_when_runs_fail(tmp_path, fake_simulator, monkeypatch):
    def failing(scenario, planner, cav_share, seed, options):
        if seed == 1:
            raise ValueError(f"simulated failure for seed {seed}\nsecond line")
        return fake_run(scenario, planner, cav_share, seed, options)

    monkeypatch.setattr(runner, "simulate_with_options", failing)
    store = tmp_path / "r.sqlite"
    args = ["simulate", "--map", str(TJ), "--planners", "none,fifo", "--cav-shares", "0,1", "--seeds", "0-2",
            "--duration", "10", "--jobs", "1", "--no-progress", "-o", str(store)]
    r = invoke(*args)
    assert r.exit_code == 1, r.output
    assert "12 runs (0 already done, 8 ok, 4 failed)" in r.stdout
    lines = coop_lines(r.stderr)  # besides the progress summary line
    assert len(lines) == 1 and lines[0].startswith(f"coop: error: {store}: 4 of 12 runs failed"), r.stderr
    assert "rerun retries them" in lines[0]
    assert lines[0].endswith("first: t-junction/none/cav_share=0/seed=1: ValueError: simulated failure for seed 1 second line")
    assert count_runs(store) == {"ok": 8, "error": 4}
    monkeypatch.setattr(runner, "simulate_with_options", fake_run)  # fixed: the rerun does the 4, exit 0
    r = invoke(*args)
    assert r.exit_code == 0 and "8 already done, 4 ok, 0 failed" in r.stdout and not coop_lines(r.stderr)
    assert count_runs(store) == {"ok": 12}


# ----------------------------------------------------------------------------- only a coop store is resumed


@pytest.mark.parametrize("kind", ["opendd-database", "text-file"])
def test_simulate_and_report_refuse_a_file_that_is_not_a_coop_store(tmp_path, kind):
    target = tmp_path / "trajectories.sqlite"
    if kind == "opendd-database":
        shutil.copy(REPO / "datasets" / "opendd-roundabout-4" / "trajectories_rdb1_v3.sqlite", target)
    else:
        target.write_text("map,planner\n" * 50)
    before = target.read_bytes()
    r = coop("simulate", "--map", TJ, "--planner", "none", "--cav-share", "0", "--seeds", "0", "--duration", "5",
             "--no-progress", "-o", target)
    line = one_error_line(r)
    assert f"coop: error: {target}: not a coop results store" in line
    if kind == "opendd-database":
        assert "rdb1_1" in line  # says what the file is
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectories.sqlite"]  # no -wal / -shm left
    r = coop("report", target, "-o", tmp_path / "rep")
    assert f"{target}: not a coop results store" in one_error_line(r)
    assert target.read_bytes() == before and not (tmp_path / "rep").exists()


# ----------------------------------------------------------------------------- settings are never pooled


def coop_lines(stderr: str) -> list[str]:
    """The coop: error / warning lines of stderr (the progress helper's closing summary goes there too)."""
    return [line for line in stderr.splitlines() if line.startswith("coop:")]


def test_rerun_with_other_settings_says_so_and_the_report_keeps_them_apart(tmp_path, fake_simulator):
    store = tmp_path / "r.sqlite"
    base = ["simulate", "--map", str(TJ), "--planners", "none,fifo", "--cav-shares", "0,1", "--seeds", "0-1",
            "--jobs", "1", "--no-progress", "-o", str(store)]
    r = invoke(*base, "--duration", "5")
    assert r.exit_code == 0 and not coop_lines(r.stderr), r.output
    r = invoke(*base, "--duration", "10")
    assert r.exit_code == 0, r.output
    assert "8 runs (0 already done, 8 ok, 0 failed)" in r.stdout  # other settings: other runs
    (warning,) = coop_lines(r.stderr)
    assert warning.startswith(f"coop: warning: {store}: the store also holds runs of other settings")
    assert "8 runs with duration=5; this sweep: duration=10" in warning and "never pooled" in warning
    r = invoke(*base, "--duration", "10")  # the same settings again: nothing new to say
    assert "8 already done" in r.stdout and "coop: warning" in r.stderr  # the 5 s runs are still there

    rep, csv = tmp_path / "rep", tmp_path / "runs.csv"
    r = invoke("report", str(store), "-o", str(rep), "--csv", str(csv), "--n-boot", "100")
    assert r.exit_code == 0, r.output
    assert f"{store}: runs of 2 different settings, reported apart (never pooled):" in r.stdout
    assert f"{rep / 'settings-1' / 'report.md'} (duration=5): 8 runs (8 ok)" in r.stdout
    assert f"{rep / 'settings-2' / 'report.md'} (duration=10): 8 runs (8 ok)" in r.stdout
    assert r.stdout.count("claim | holds? | evidence") == 2
    index = (rep / "report.md").read_text()
    assert "holds runs of 2 different settings" in index and "never pooled" in index
    assert "| settings-1/report.md | duration=5 | 8 | 8 |" in index and "| settings-2/report.md | duration=10 | 8 | 8 |" in index
    for k, seconds in ((1, 5), (2, 10)):
        md = (rep / f"settings-{k}" / "report.md").read_text()
        assert md.startswith(f"# coop sweep report: duration={seconds}\n") and "8 runs (8 ok, 0 failed), 1 map, 2 seeds" in md
        claims = pd.read_csv(rep / f"settings-{k}" / "table-comparison.csv")
        assert claims["n_scenarios"].max() == 2  # 2 seeds of one map: the other setting's runs are not pooled in
    df = pd.read_csv(csv)
    assert len(df) == 16 and df.groupby("settings").size().to_dict() == {'{"duration":10.0}': 8, '{"duration":5.0}': 8}


def test_report_of_one_setting_stays_in_one_folder(tmp_path, fake_simulator):
    store = tmp_path / "r.sqlite"
    r = invoke("simulate", "--map", str(TJ), "--planners", "none,fifo", "--cav-share", "1", "--seeds", "0",
               "--duration", "5", "--jobs", "1", "--no-progress", "-o", str(store))
    assert r.exit_code == 0, r.output
    assert "2 runs (0 already done" in r.stdout
    r = invoke("report", str(store), "-o", str(tmp_path / "rep"), "--n-boot", "50")
    assert r.exit_code == 0, r.output
    assert not list((tmp_path / "rep").glob("settings-*")) and "different settings" not in r.stdout
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "2 runs (2 ok, 0 failed), 1 map, 1 seed, " in md and "issue 6" not in md and "the paper's claims" in md.lower()
