"""Crossing order per conflicting pair (both vehicles enter within the horizon) beside the per-scene figure."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from coopcli.evaluation.prediction_eval import _order_correct, _pairs_correct, EvalParams, evaluate_prediction
from coopcli.evaluation.synthetic import synthetic_tracks
from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver
from tests.prediction.scenes import MAPS, shipped

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_a_pair_counts_only_when_both_vehicles_enter_and_a_scene_only_when_every_pair_is_right():
    """Three vehicles, one zone, observed entries at 1 s, 2 s and never (within the horizon):
    predicted 1 s, 3 s, 2 s. The one pair of which both entered (0, 1) is right; the scene is
    wrong, because 2 is predicted before 1 although 1 entered and 2 did not."""
    te = np.array([[1.0], [2.0], [np.inf]])
    m = np.triu(np.ones((3, 3), bool), 1)[..., None]
    pairs = (m, te[:, None, :] < te[None, :, :], te[None, :, :] < te[:, None, :],
             m & np.isfinite(te)[:, None, :] & np.isfinite(te)[None, :, :])
    pred = np.array([[1.0], [3.0], [2.0]])
    assert _pairs_correct(pred, pairs, 10.0) == 1 and not _order_correct(pred, pairs, 10.0)
    assert _pairs_correct(np.array([[2.0], [1.0], [5.0]]), pairs, 10.0) == 0
    # both predicted beyond the horizon: no order predicted, wrong
    assert _pairs_correct(np.array([[11.0], [12.0], [np.inf]]), pairs, 10.0) == 0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    m = shipped("t-junction")
    path = tmp_path_factory.mktemp("rec") / "tracks.parquet"
    synthetic_tracks(m, 1, duration=60.0, flow=0.15, seed=3).to_parquet(path)
    return m, path


def test_summary_has_the_per_pair_and_the_per_scene_figure(recording):
    m, path = recording
    res = evaluate_prediction(pd.read_parquet(path), m, {"idm": Driver(IDM(), RuleGapAcceptance())},
                              EvalParams(horizon=6.0, known_routes=True))
    s = res.summary["all"]
    assert s["idm"]["order_pairs"] > 0 and s["idm"]["order_scenes"] > 0
    for model in ("idm", "arrival_order"):
        p, sc = s[model]["crossing_order_accuracy"], s[model]["crossing_order_scene_accuracy"]
        assert 0.0 <= p <= 1.0 and 0.0 <= sc <= 1.0
    row = res.table.set_index("model").loc["idm"]
    assert row["order_accuracy"] == pytest.approx(s["idm"]["crossing_order_accuracy"])
    assert row["order_scene_accuracy"] == pytest.approx(s["idm"]["crossing_order_scene_accuracy"])
    assert row["n_order_pairs"] == s["idm"]["order_pairs"]


def test_cli_writes_both_figures_to_summary_and_report(recording, tmp_path):
    m, path = recording
    if not (MODELS / "gap" / "model.json").exists():
        pytest.skip("no shipped models")
    r = subprocess.run([sys.executable, "-m", "coopcli.cli.main", "evaluate-prediction", "--tracks", str(path),
                        "--map", str(MAPS / "t-junction.json"), "--models", str(MODELS), "--horizon", "6",
                        "-o", str(tmp_path / "ev")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    summ = json.loads((tmp_path / "ev" / "summary.json").read_text())
    assert {"crossing_order_accuracy", "crossing_order_scene_accuracy", "order_pairs"} <= set(summ["learned"])
    report = (tmp_path / "ev" / "report.md").read_text()
    sec = report[report.index("## Crossing order"):]
    rows = {ln.split("|")[2].strip(): ln for ln in sec.splitlines() if ln.startswith("| all |")}
    assert {"learned", "idm", "arrival_order"} <= set(rows)
    cells = [c.strip() for c in rows["arrival_order"].strip("|").split("|")]
    a = summ["arrival_order"]
    assert cells[2:] == [f"{a['crossing_order_accuracy']:.3f}", f"{a['crossing_order_scene_accuracy']:.3f}",
                         str(a["order_pairs"]), str(a["order_scenes"])]
    assert "per pair" in r.stdout and "per scene" in r.stdout
