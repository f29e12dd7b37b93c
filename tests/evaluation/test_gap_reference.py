"""evaluation/gap_reference.py: the reference classifiers beside the per-map MLP_gap verdict."""

import numpy as np
import pytest
import pandas as pd

from coopcli.evaluation.gap_reference import cv_reference
from coopcli.models.gap_acceptance import GapAcceptanceParams, RuleGapAcceptance
from coopcli.models.protocol import GapFeatures


def _samples(n: int, t_c: float, seed: int = 0) -> pd.DataFrame:
    """Gap samples labelled by the critical-gap rule with t_c (t_f = 0.6 t_c), i standing at its line."""
    rng = np.random.default_rng(seed)
    g = pd.DataFrame({"d_targ_i": rng.uniform(5, 60, n), "v_i": rng.uniform(0, 12, n),
                      "d_stop_j": rng.uniform(0, 100, n), "v_j": rng.uniform(2, 14, n),
                      "follow_up": rng.random(n) < 0.2})
    g["d_stop_i"] = g["d_targ_i"] - 5.0
    f = GapFeatures(*(g[c].to_numpy(float) for c in ("d_targ_i", "v_i", "d_stop_j", "v_j", "d_stop_i")),
                    follow_up=g["follow_up"].to_numpy(bool), valid=np.ones(n, bool))
    g["i_first"] = RuleGapAcceptance(GapAcceptanceParams(critical_gap=t_c, follow_up=0.6 * t_c)).accept_gap(f)
    return g


def test_the_fitted_rule_finds_the_critical_gap_that_made_the_labels():
    g = _samples(3000, t_c=6.5)
    fold = np.arange(len(g)) % 3
    pred, info = cv_reference(g, fold)
    assert info["fitted_t_c"] == [6.5, 6.5, 6.5]
    assert np.mean(pred["critical_gap_fitted"] == g["i_first"]) == 1.0


@pytest.mark.slow  # ~60 s of boosted trees; the rule-fit test of this file runs in CI
def test_boosting_learns_the_rule_out_of_fold_and_gains_from_the_follow_up_flag():
    g = _samples(6000, t_c=6.5, seed=1)
    fold = np.arange(len(g)) % 3
    pred, _ = cv_reference(g, fold)
    y = g["i_first"].to_numpy()
    acc4, acc5 = (np.mean(pred[k] == y) for k in ("boosting_4", "boosting_4_follow_up"))
    assert acc4 > 0.9  # d_targ_i - 5 m = d_stop_i here, so the four inputs nearly decide it
    assert acc5 > acc4  # the flag switches t_c to t_f: information the four inputs lack
