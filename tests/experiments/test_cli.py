"""`coop simulate` and `coop report` end to end (the fake simulator in-process; the real one when present)."""

from __future__ import annotations

import sqlite3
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


@pytest.fixture
def fake_simulator(monkeypatch):
    monkeypatch.setattr(runner, "require_simulator", lambda: None)
    monkeypatch.setattr(runner, "check_sim_config", lambda options: None)
    monkeypatch.setattr(runner, "simulate_with_options", fake_run)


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


def test_simulate_without_simulator_fails_clearly(tmp_path):
    if runner.simulator_available():
        pytest.skip("the simulator is installed")
    r = invoke("simulate", "--map", str(TJ), "-o", str(tmp_path / "r.sqlite"))
    assert r.exit_code != 0 and "simulator" in str(r.exception)
    assert not (tmp_path / "r.sqlite").exists()


def test_report_of_missing_store(tmp_path):
    r = invoke("report", str(tmp_path / "none.sqlite"), "-o", str(tmp_path / "rep"))
    assert r.exit_code != 0 and "results store not found" in str(r.exception)


@pytest.mark.skipif(not runner.simulator_available(), reason="the simulator has not landed")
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
