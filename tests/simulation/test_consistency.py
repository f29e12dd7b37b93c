"""The planner predicts what the vehicles do: the prediction of a held plan against the simulation
of it (CAV-only scenes, no reinsertion after the hold). Fails when the predictor and the simulator
step apart (any difference in the CAV controller, the HDV step, perception refreshes, latency)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.planning.held import HoldPlanner
from coopcli.planning.planners import make_planner, predict_plan
from coopcli.simulation.config import SimConfig
from coopcli.simulation.simulate import planner_config, scene_index, simulate_run

MAPS = Path(__file__).resolve().parents[2] / "maps"
HOLD = 2.0  # [s]
HORIZON = 12.0  # [s]


def _errors(name: str, planner: str, latency: float, seed: int = 1, driver=None, share: float = 1.0,
            base: SimConfig = SimConfig()) -> tuple[np.ndarray, int]:
    """Max position error [m] per vehicle over the horizon while on its first trip, and how many
    pairs the held plan has (driver: the planner's prediction model, default IDM + rule)."""
    m = load_scenario(MAPS / f"{name}.json")
    cfg = replace(base, duration=HOLD + HORIZON, latency=latency, reinsert_until=HOLD)
    if driver is not None:
        cfg = replace(cfg, prediction_driver=driver)
    hp = HoldPlanner(make_planner(planner, planner_config(cfg)), HOLD)
    run = simulate_run(m, hp, share, seed, cfg)
    pred = predict_plan(hp.problem, hp.held.priority, hp.config)
    assert pred.t_min is not None  # the step engine
    idx = scene_index(m)
    k0 = int(round(HOLD / cfg.dt))
    ks = k0 + np.arange(len(pred.t))
    same = run.trip[ks] == run.trip[k0][None, :]  # (T+1, N)
    x, y, _ = idx.pose_xyh(pred.route[:, None], pred.s[0])
    err = np.hypot(run.x[ks].T - x, run.y[ks].T - y)
    return np.where(same.T, err, 0.0).max(axis=1), int(hp.held.priority.sum())


@pytest.mark.parametrize("name", ["roundabout-4", "main-road", "t-junction"])
def test_a_held_plan_is_simulated_as_predicted(name):
    err, pairs = _errors(name, "opt", 0.0)
    assert pairs > 0 or name == "t-junction"
    assert err.max() < 1e-6, err


@pytest.mark.parametrize("name", ["roundabout-4"])
def test_with_latency_the_previous_maneuver_applies_until_the_plan_is_received(name):
    err, _ = _errors(name, "fifo", 0.1)
    assert err.max() < 1e-6, err


def test_with_the_learned_prediction_models_the_cavs_stay_exact():
    from coopcli.models.model_files import load_model
    from coopcli.models.protocol import Driver

    models = MAPS.parent / "models"
    learned = Driver(load_model(models / "acc").model, load_model(models / "gap").model)
    err, pairs = _errors("roundabout-4", "opt", 0.0, driver=learned)
    assert pairs > 0
    assert err.max() < 1e-6, err


def test_hdvs_that_drive_as_predicted_make_a_mixed_scene_exact():
    """The simulated HDVs differ from the prediction only by parameters of the same step: with the
    prediction driver's values (examples/diagnosis_hdv_as_predicted.toml) a 40 % scene is exact."""
    import tomllib

    from coopcli.experiments.runner import build_sim_config

    toml = MAPS.parent / "examples" / "diagnosis_hdv_as_predicted.toml"
    base = build_sim_config(SimConfig, tomllib.loads(toml.read_text())["simulation"])
    for name in ("main-road", "roundabout-4"):
        err, _ = _errors(name, "opt", 0.0, seed=0, share=0.4, base=base)
        assert err.max() < 1e-6, (name, err)
    err, _ = _errors("main-road", "opt", 0.0, seed=0, share=0.4)  # the default humans: another driver
    assert err.max() > 0.1
