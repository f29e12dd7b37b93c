"""evaluation/cross_validation.py: folds by recording, out-of-fold MLP_gap, bootstrap by recording."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from coopcli.evaluation.cross_validation import block_folds, bootstrap_margin, cross_validate_gap
from coopcli.evaluation.prediction_eval import gap_accuracy_of


def test_blocks_follow_the_natural_order_of_recording_ids():
    recs = [f"rdb1_{k}" for k in (10, 2, 1, 11, 3, 12)]
    assert block_folds(recs, 2) == {"rdb1_1": 0, "rdb1_2": 0, "rdb1_3": 1, "rdb1_10": 1, "rdb1_11": 2, "rdb1_12": 2}
    with pytest.raises(ValueError):
        block_folds(recs, 0)


def _gap(n_rec: int = 12, per: int = 50, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    n = n_rec * per
    g = pd.DataFrame({"recording_id": np.repeat([f"r{k}" for k in range(n_rec)], per),
                      "d_targ_i": rng.uniform(5, 60, n), "v_i": rng.uniform(0, 12, n),
                      "d_stop_j": rng.uniform(0, 100, n), "v_j": rng.uniform(2, 14, n),
                      "follow_up": rng.random(n) < 0.2, "scene_kind": "main_road",
                      "track_i": 1, "track_j": 2, "zone_id": "Z"})
    g["d_stop_i"] = g["d_targ_i"] - 5.0
    g["i_first"] = g["d_stop_j"] / g["v_j"] > 4.0 + 0.02 * g["d_targ_i"]  # a rule of its own
    return g


def test_bootstrap_interval_is_positive_for_a_perfect_model_and_negative_for_its_opposite():
    g = _gap()
    y = g["i_first"].to_numpy()
    from coopcli.evaluation.prediction_eval import gap_decisions

    acc = gap_accuracy_of(g, {**gap_decisions(g, {}), "perfect": y, "wrong": ~y})
    lo, hi = bootstrap_margin(acc, g, "perfect", np.random.default_rng(0))
    assert 0 < lo <= hi
    lo, hi = bootstrap_margin(acc, g, "wrong", np.random.default_rng(0))
    assert lo <= hi < 0
    assert bootstrap_margin({}, g, "perfect", np.random.default_rng(0)) == []


def test_cross_validation_trains_one_model_per_fold_and_scores_every_sample_out_of_fold(tmp_path):
    pytest.importorskip("torch")
    from coopcli.training.train_mlp import TrainConfig

    g = _gap()
    recs = sorted(g["recording_id"].unique())
    res = cross_validate_gap(g, recs, 4, TrainConfig(epochs=5, seed=0), tmp_path, held_out=g[g["recording_id"].isin(recs[-4:])])
    assert res["folds"] == 3 and len(res["epoch_kept"]) == 3 and res["samples"] == len(g)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fold0", "fold1", "fold2"]
    assert res["accuracy"]["per_map"] > res["accuracy"]["majority_class"]
    assert len(res["ci90"]["per_map"]) == 2 and set(res["reference"]) >= {"boosting_4", "critical_gap_fitted"}
    assert set(res["held_out"]) == {"per_map", "majority_class", "critical_gap"}
