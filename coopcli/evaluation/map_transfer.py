"""MLP_acc trained on some maps' recordings, judged on other maps' (never on the recordings it saw).

`acc_transfer`: on the training sites, MLP_gap (`train_gap`) and MLP_acc twice, by behaviour
cloning (`train_acc`) and by the rollout loss (`train_rollout`, bc then rollouts); on every test
site `evaluate_prediction` of the drivers bc (MLP_acc bc + MLP_gap), rollout (MLP_acc rollout +
MLP_gap), idm (IDM + MLP_gap) beside constant velocity, with unknown HDV routes (the default) or
known ones. Returns RMSE at the horizon per test site and model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from coopcli.evaluation.prediction_eval import EvalParams, evaluate_prediction
from coopcli.map.scenario import ScenarioMap


@dataclass(frozen=True)
class Site:
    """One map's recordings: associated tracks, the map, the labels folder extracted from them."""

    name: str
    tracks: pd.DataFrame
    scenario: ScenarioMap
    labels: Path | None = None


def acc_transfer(train: Sequence[Site], test: Sequence[Site], rollout_cfg=None, gap_cfg=None,
                 params: EvalParams = EvalParams()) -> dict:
    """{"rmse": {site: {model: RMSE [m] at the horizon}}, "train": training metadata} (module docstring).
    rollout_cfg: `training.rollout_acc.RolloutConfig` (its bc part trains the bc model); gap_cfg:
    `training.train_mlp.TrainConfig` of MLP_gap."""
    from coopcli.models.idm import IDM  # noqa: PLC0415
    from coopcli.models.mlp import MLPAcc, MLPGap  # noqa: PLC0415
    from coopcli.models.protocol import Driver  # noqa: PLC0415
    from coopcli.training.rollout_acc import RolloutConfig, train_rollout  # noqa: PLC0415 (torch on use)
    from coopcli.training.train_mlp import TrainConfig, train_acc, train_gap  # noqa: PLC0415

    rollout_cfg = rollout_cfg or RolloutConfig()
    gap_cfg = gap_cfg or TrainConfig(weight_decay=0.0)
    dirs = [s.labels for s in train]
    g = train_gap(dirs, gap_cfg)
    gap = MLPGap(g.net, g.features) if g.features else MLPGap(g.net)
    bc = train_acc(dirs, replace(rollout_cfg.bc, refit=False))
    ro = train_rollout(dirs, [(s.tracks, s.scenario) for s in train], rollout_cfg, bc=bc)
    drivers = {"bc": Driver(MLPAcc(bc.net, bc.out_scale), gap), "rollout": Driver(MLPAcc(ro.net, ro.out_scale), gap),
               "idm": Driver(IDM(), gap)}
    rmse = {}
    h = int(round(params.horizon))
    for s in test:
        res = evaluate_prediction(s.tracks, s.scenario, drivers, params)
        r = res.rmse_at_seconds()
        rmse[s.name] = {str(m): float(v) for m, v in r[r["horizon_s"] == h].set_index("model")["rmse_m"].items()}
    return {"rmse": rmse, "train": {"sites": [s.name for s in train], "bc": bc.meta["validation"],
                                    "rollout": ro.meta["rollout"], "gap": g.meta["validation"]}}
