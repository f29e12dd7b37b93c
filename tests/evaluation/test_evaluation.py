"""Prediction evaluation on a short synthetic recording; learn commands end to end through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coopcli.evaluation.prediction_eval import EvalParams, evaluate_prediction
from coopcli.evaluation.synthetic import synthetic_tracks
from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver
from tests.prediction.scenes import MAPS, shipped

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    m = shipped("main-road")
    path = tmp_path_factory.mktemp("rec") / "tracks.parquet"
    synthetic_tracks(m, 1, duration=25.0, flow=0.12, seed=7).to_parquet(path)
    return m, path


def test_curve_and_accuracy(recording):
    import pandas as pd

    m, path = recording
    drv = Driver(IDM(), RuleGapAcceptance())
    res = evaluate_prediction(pd.read_parquet(path), m, {"IDM": drv}, EvalParams(horizon=4.0, known_routes=True))
    c = res.curve
    assert c["t"].iloc[0] == 0.0 and c["t"].iloc[-1] == pytest.approx(4.0)
    assert c["rmse"].iloc[0] < 0.5  # the start state is the observed one (up to smoothing and noise)
    row = res.table.iloc[0]
    assert np.isfinite(row["rmse_2s"]) and res.n_scenes > 10
    acc = row["order_accuracy"]
    assert np.isnan(acc) or 0.0 <= acc <= 1.0
    cv = res.table.set_index("model").loc["cv"]
    assert np.isfinite(cv["rmse_2s"])
    rm = res.rmse_at_seconds()
    assert set(rm["horizon_s"]) == {1, 2, 3, 4}
    assert {"IDM", "cv", "arrival_order", "majority_class", "critical_gap"} <= set(res.summary["all"])


def test_train_takes_a_folder_of_label_folders(tmp_path):
    from coopcli.labels.files import label_folders

    for name in ("b", "a/x"):
        (tmp_path / "lab" / name).mkdir(parents=True)
        (tmp_path / "lab" / name / "gap.parquet").write_bytes(b"")
    assert label_folders([tmp_path / "lab"]) == [tmp_path / "lab" / "a" / "x", tmp_path / "lab" / "b"]
    assert label_folders([tmp_path / "lab" / "b"]) == [tmp_path / "lab" / "b"]


def _coop(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd)


def test_cli_extract_evaluate_end_to_end(recording, tmp_path):
    import pandas as pd

    _, path = recording
    r = _coop("extract-labels", path, "--map", MAPS / "main-road.json", "-o", tmp_path / "lab")
    assert r.returncode == 0, r.stderr
    assert {p.name for p in (tmp_path / "lab").iterdir()} == {"events.parquet", "precedence.parquet", "gap.parquet",
                                                               "acc.parquet", "counts.json"}
    r = _coop("extract-labels", path, "--map", MAPS / "main-road.json", "-o", tmp_path / "lab")
    assert r.returncode == 2 and "--force" in r.stderr
    if not (MODELS / "gap" / "model.json").exists():
        pytest.skip("no shipped models")
    # --tracks (repeatable; positional TRACKS work as well) and --models
    r = _coop("evaluate-prediction", "--tracks", path, "--map", MAPS / "main-road.json", "--models", MODELS,
              "--horizon", "4", "-o", tmp_path / "ev2")
    assert r.returncode == 0, r.stderr
    assert {"table.csv", "table.json", "curve.csv", "rmse.png", "rmse.csv", "summary.json", "report.md"} <= {
        p.name for p in (tmp_path / "ev2").iterdir()}
    assert (tmp_path / "ev2" / "rmse.png").read_bytes()[:4] == b"\x89PNG"
    rm = pd.read_csv(tmp_path / "ev2" / "rmse.csv")
    assert list(rm.columns) == ["horizon_s", "model", "rmse_m"]
    assert {"learned", "idm", "cv"} <= set(rm["model"]) and set(rm["horizon_s"]) == {1, 2, 3, 4}
    summ = json.loads((tmp_path / "ev2" / "summary.json").read_text())
    for m in ("learned", "idm"):
        assert set(summ[m]) >= {"crossing_order_accuracy", "gap_acceptance_accuracy", "scenes"}
    assert summ["learned"]["scenes"] > 10
    assert summ["majority_class"]["gap_acceptance_accuracy"] is None or 0.5 <= summ["majority_class"]["gap_acceptance_accuracy"] <= 1


@pytest.mark.parametrize("args", [
    ("extract-labels", "{bad}", "--map", "{map}", "-o", "{out}"),
    ("evaluate-prediction", "{bad}", "--map", "{map}", "-o", "{out}"),
    ("train", "gap", "{tmp}", "-o", "{out}"),
    ("train", "acc", "{tmp}", "--method", "ppo", "-o", "{out}"),
])
def test_cli_bad_input_one_line_exit_2_no_output(tmp_path, args):
    bad = tmp_path / "bad.parquet"
    bad.write_text("not parquet")
    out = tmp_path / "out"
    a = [x.format(bad=bad, map=MAPS / "main-road.json", out=out, tmp=tmp_path) for x in args]
    r = _coop(*a)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("coop: error:"), r.stderr
    assert not out.exists()
    if "ppo" in a:  # needs the [rl] extra or reports the missing labels: either is one line
        assert "[rl]" in lines[0] or "labels" in lines[0]


def test_entry_on_observed_matches_zone_entry_on_the_own_route_and_follows_shared_paths(recording):
    """Own route: the rollout's zone_entry_t. Another route of the entry: the same times for zones
    whose stop line lies before the two routes part, 'never' for zones beyond."""
    import pandas as pd

    from coopcli.evaluation.prediction_eval import _Recording, _scene_times
    from coopcli.labels.events import conflict_events, route_divergence
    from coopcli.labels.tracks import prepare_tracks
    from coopcli.prediction.rollout import predict
    from coopcli.scene.index import build_scene_index

    m, path = recording
    tr = prepare_tracks(pd.read_parquet(path), m)
    idx = build_scene_index(m)
    g = tr[tr["recording_id"] == tr["recording_id"].iat[0]]
    rec = _Recording(g, conflict_events(tr, m), idx, m)
    p = EvalParams(known_routes=True)
    t0 = _scene_times(g, p)[5]
    st, _, _ = rec.scene(t0, p)
    drv = Driver(IDM(), RuleGapAcceptance())
    pr = predict(idx, st, np.zeros((1, st.n, st.n), dtype=bool), drv, horizon=10.0, dt=0.2,
                 keep_previous_for=0.0, check_collisions=False)
    e = rec.entry_on_observed(t0, pr.route, pr.s[0], pr.t)
    ref = pr.zone_entry_t[0]
    fin = np.isfinite(ref) & (ref > 0)
    assert fin.any() and np.allclose(e[fin], ref[fin], atol=0.05)
    # the same progress read on a sibling route: zones before the parting point keep their times
    div = route_divergence(m)
    _, veh = rec._present(t0)
    obs = rec.route[veh]
    sib = np.array([next((b for b in range(idx.n_routes) if b != a and np.isfinite(div[a, b])), a) for a in obs])
    e2 = rec.entry_on_observed(t0, sib, pr.s[0], pr.t)
    line = rec.s_stop[veh, : idx.n_zones]
    before = np.isfinite(line) & (line < div[sib, obs][:, None])
    assert np.allclose(e2[before & fin], e[before & fin])
    assert np.isinf(e2[(sib != obs)[:, None] & np.isfinite(line) & ~before]).all()


def test_cli_both_route_modes_side_by_side(recording, tmp_path):
    _, path = recording
    if not (MODELS / "gap" / "model.json").exists():
        pytest.skip("no shipped models")
    common = ("--tracks", path, "--map", MAPS / "main-road.json", "--models", MODELS, "--horizon", "3")
    r = _coop("evaluate-prediction", *common, "--both-routes", "-o", tmp_path / "both")
    assert r.returncode == 0, r.stderr
    assert "routes: assumed routes" in r.stdout and "known routes: crossing order" in r.stdout
    k = _coop("evaluate-prediction", *common, "--known-routes", "-o", tmp_path / "known")
    assert k.returncode == 0, k.stderr
    side = json.loads((tmp_path / "both" / "summary_known_routes.json").read_text())
    assert side == json.loads((tmp_path / "known" / "summary.json").read_text())
    report = (tmp_path / "both" / "report.md").read_text()
    assert "Routes: assumed routes" in report and "## Both route modes" in report
    assert "Routes: known routes" in (tmp_path / "known" / "report.md").read_text()
    row = next(ln for ln in report.splitlines() if ln.startswith("| learned |") and ln.count("|") == 6)
    cells = [c.strip() for c in row.strip("|").split("|")]
    o = side["learned"]["crossing_order_accuracy"]
    assert cells[2] == ("-" if o is None else f"{o:.3f}")


def test_gap_accuracy_per_recording_and_overall_beside_the_baselines():
    """Accuracy of given decisions per recording and over all; the majority class is that of the
    samples themselves; `gap_accuracy` adds the critical-gap rule's decisions."""
    import pandas as pd

    from coopcli.evaluation.prediction_eval import OVERALL, gap_accuracy, gap_accuracy_of, gap_decisions

    gap = pd.DataFrame({"recording_id": ["a", "a", "a", "b"], "i_first": [True, False, False, True],
                        "d_targ_i": 10.0, "v_i": 0.0, "d_stop_j": [100.0, 5.0, 100.0, 100.0], "v_j": 10.0,
                        "d_stop_i": 1.0, "follow_up": False})
    acc = gap_accuracy_of(gap, {"m": np.array([True, True, False, False])})
    assert acc["a"]["m"] == pytest.approx(2 / 3) and acc["b"]["m"] == 0.0 and acc[OVERALL]["m"] == 0.5
    assert acc["a"]["majority_class"] == pytest.approx(2 / 3) and acc[OVERALL]["samples"] == 4
    # the rule: j 100 m away at 10 m/s arrives in 10 s > t_c + i's ~1.2 s to its line; 5 m away it does not
    assert gap_decisions(gap, {})["critical_gap"].tolist() == [True, False, True, True]
    assert gap_accuracy(gap, {})[OVERALL]["critical_gap"] == 0.75
    assert gap_accuracy(gap.iloc[:0], {}) == {}
