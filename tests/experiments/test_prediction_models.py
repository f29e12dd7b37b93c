"""`coop simulate --models DIR`: the planner predicts with DIR's MLP_acc + MLP_gap."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

import coopcli.experiments.runner as runner
from coopcli.cli.main import app
from coopcli.experiments.errors import SweepError
from coopcli.experiments.spec import SweepSpec, expand
from coopcli.map.scenario_io import load_scenario
from coopcli.models.mlp import MLPAcc, MLPGap

REPO = Path(__file__).resolve().parents[2]
TJ = REPO / "maps" / "t-junction.json"


@pytest.fixture
def models(tmp_path):
    d = tmp_path / "pred"
    for sub in ("gap", "acc"):
        shutil.copytree(REPO / "models" / sub, d / sub)
    return d


def test_the_setting_reaches_the_planner_and_enters_the_run_id(models, monkeypatch):
    seen = {}

    def fake_simulate_run(scenario, planner, cav_share, seed, config, **kw):
        seen["config"] = config
        return "run"

    import coopcli.simulation.simulate as simulate

    monkeypatch.setattr(simulate, "simulate_run", fake_simulate_run)
    setting = runner.prediction_models_setting(models)
    assert runner.simulate_with_options(load_scenario(TJ), "fifo", 0.5, 0, {"duration": 5.0, "prediction_models": setting}) == "run"
    drv = seen["config"].prediction_driver
    assert isinstance(drv.acc, MLPAcc) and isinstance(drv.gap, MLPGap)
    base = dict(maps=(str(TJ),), planners=("fifo",), cav_shares=(0.5,), seeds=(0,))
    (id_default, _), = expand(SweepSpec(**base))
    (id_models, _), = expand(SweepSpec(**base, sim={"prediction_models": setting}))
    assert id_default != id_models


def test_changed_weights_are_refused(models):
    setting = runner.prediction_models_setting(models)
    (models / "acc" / "model.json").write_text((models / "acc" / "model.json").read_text() + " ")
    runner._load_prediction_driver.cache_clear()
    with pytest.raises(SweepError, match="changed"):
        runner.prediction_driver(setting)
    assert runner.prediction_models_setting(models)["sha256"] != setting["sha256"]


def test_cli_refuses_a_folder_without_models(tmp_path):
    (tmp_path / "gap").mkdir()
    r = CliRunner().invoke(app, ["simulate", "--map", str(TJ), "--planner", "fifo", "--cav-share", "0.5", "--seeds", "0",
                                 "--no-progress", "--models", str(tmp_path), "-o", str(tmp_path / "r.sqlite")])
    assert r.exit_code != 0
    assert "cannot read prediction model" in r.output + str(r.exception)  # the CLI's entry point prints it
    assert not (tmp_path / "r.sqlite").exists()
