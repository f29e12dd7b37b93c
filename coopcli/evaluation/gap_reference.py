"""Reference gap-acceptance classifiers for the per-map cross-validation (`evaluation.cross_validation`,
run by `bench/synthetic_pipeline.py`).

Not baselines of the done-when verdict (that is MLP_gap against the majority class and the
critical-gap rule with its literature values); they say what the verdict means:

* `boosting_4`: gradient-boosted trees (scikit-learn `HistGradientBoostingClassifier`, 200 rounds,
  learning rate 0.05, 15 leaves, >= 100 samples a leaf, seed 0) on MLP_gap's own four inputs
  (d_targ_i, v_i, d_stop_j, v_j). A second, flexible learner on the same information: if it is no
  better than MLP_gap, the network is not what limits the accuracy, the inputs are.
* `boosting_4_follow_up`: the same trees with the follow-up flag as a fifth input (i's leader is
  inside the zone, the rule's switch from t_c to t_f). MLP_gap does not see it, the rule does.
* `critical_gap_fitted`: the rule with t_c fitted on the training folds (grid 1.0..10.0 s in steps
  of 0.25 s, t_f = 0.6 t_c as the rule's 3 s / 5 s, the t_c of highest training accuracy), as a
  practitioner calibrates it on the site's data instead of taking the HCM value.

Every prediction is out of fold: a sample is predicted by a model fitted on the other folds.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from coopcli.evaluation.prediction_eval import gap_table_features
from coopcli.models.gap_acceptance import GapAcceptanceParams, RuleGapAcceptance
from coopcli.models.protocol import GAP_FEATURE_NAMES

TC_GRID = np.arange(1.0, 10.0 + 1e-9, 0.25)  # [s]
FOLLOW_UP_RATIO = GapAcceptanceParams().follow_up / GapAcceptanceParams().critical_gap  # t_f / t_c of the rule (3 s / 5 s)


def _boosting(x: np.ndarray, y: np.ndarray, fold: np.ndarray) -> np.ndarray:
    from sklearn.ensemble import HistGradientBoostingClassifier

    pred = np.zeros(len(y), bool)
    for k in np.unique(fold):
        tr = fold != k
        if len(np.unique(y[tr])) < 2:  # one class only: predict it
            pred[~tr] = bool(y[tr][0]) if tr.any() else False
            continue
        m = HistGradientBoostingClassifier(max_iter=200, learning_rate=0.05, max_leaf_nodes=15,
                                           min_samples_leaf=100, random_state=0)
        m.fit(x[tr], y[tr])
        pred[~tr] = m.predict(x[~tr]).astype(bool)
    return pred


def _fitted_rule(gap: pd.DataFrame, y: np.ndarray, fold: np.ndarray) -> tuple[np.ndarray, list[float]]:
    f = gap_table_features(gap)
    by_tc = [RuleGapAcceptance(GapAcceptanceParams(critical_gap=tc, follow_up=FOLLOW_UP_RATIO * tc)).accept_gap(f)
             for tc in TC_GRID]
    pred, chosen = np.zeros(len(y), bool), []
    for k in np.unique(fold):
        tr = fold != k
        best = int(np.argmax([np.mean(p[tr] == y[tr]) for p in by_tc]))  # ties: the smallest t_c
        chosen.append(float(TC_GRID[best]))
        pred[~tr] = by_tc[best][~tr]
    return pred, chosen


def cv_reference(gap: pd.DataFrame, fold: np.ndarray) -> tuple[dict[str, np.ndarray], dict]:
    """Out-of-fold decisions (n,) bool of the reference classifiers on the gap samples `gap`
    (columns of `labels.samples`), fold (n,) int: the fold of each sample. Also returns the
    fitted t_c per fold [s]."""
    y = gap["i_first"].to_numpy(bool)
    x4 = gap[list(GAP_FEATURE_NAMES)].to_numpy(float)
    x5 = np.column_stack([x4, gap["follow_up"].to_numpy(float)])
    rule, tc = _fitted_rule(gap, y, fold)
    pred = {"boosting_4": _boosting(x4, y, fold), "boosting_4_follow_up": _boosting(x5, y, fold),
            "critical_gap_fitted": rule}
    return pred, {"fitted_t_c": tc}
