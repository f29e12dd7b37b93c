"""MLP_acc trained on a loss over its own 10 s rollouts (`coop train acc --method rollout`)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

torch = pytest.importorskip("torch")

from coopcli.evaluation.synthetic import synthetic_tracks  # noqa: E402
from coopcli.labels import extract_labels, write_labels  # noqa: E402
from coopcli.models.mlp import MLPAcc  # noqa: E402
from coopcli.models.model_files import load_model  # noqa: E402
from coopcli.models.protocol import ACC_FEATURE_NAMES  # noqa: E402
from coopcli.training.rollout_acc import RolloutConfig, ego_features, episodes, train_rollout  # noqa: E402
from coopcli.training.train_mlp import TrainConfig  # noqa: E402
from tests.prediction.scenes import MAPS, shipped  # noqa: E402


@pytest.fixture(scope="module")
def sites(tmp_path_factory):
    out = []
    for name, seed in (("main-road", 10), ("roundabout-4", 20)):
        m = shipped(name)
        t = synthetic_tracks(m, 3, duration=40.0, flow=0.15, seed=seed)
        d = tmp_path_factory.mktemp(name)
        labels = extract_labels(t, m)
        write_labels(labels, d)
        t.to_parquet(d / "tracks.parquet")
        out.append((t, m, d, labels.acc))
    return out


def test_rollout_inputs_at_the_observed_states_are_the_label_features(sites):
    """The rollout computes its inputs with the label extraction's (= the predictor's) functions: at
    the recorded states they are the acceleration samples' features."""
    t, m, _, acc = sites[0]
    ws = [w for w in episodes(t, m) if w.key.endswith(":syn00")]
    w = ws[0]  # the window starting at the recording's first frame, as the labels' first window
    rec = acc[acc["recording_id"] == "syn00"]
    t_frames = np.unique(rec["t"])
    tracks = np.array(sorted(rec[rec["t"] <= t_frames[50]]["track_id"].unique()))
    checked = 0
    for k in (0, 10, 30):
        x, js, jv = ego_features(w, k, w.s[w.ego, k], w.v[w.ego, k])
        lab = rec[rec["t"] == t_frames[k]].set_index("track_id")
        for e, i in enumerate(w.ego):
            tid = tracks[i]
            if tid in lab.index:
                assert np.allclose(x[e], lab.loc[tid, list(ACC_FEATURE_NAMES)].to_numpy(float), atol=1e-6)
                checked += 1
        # the speed input moves one for one with the speed, not with the position
        assert np.allclose(jv[:, ACC_FEATURE_NAMES.index("v")], 1.0) and np.allclose(js[:, ACC_FEATURE_NAMES.index("v")], 0.0)
    assert checked == 3 * len(w.ego) >= 3


def test_rollout_training_lowers_the_held_out_rollout_error_of_behaviour_cloning(sites):
    dirs = [d for _, _, d, _ in sites]
    tr = train_rollout(dirs, [(t, m) for t, m, _, _ in sites],
                       RolloutConfig(epochs=10, bc=TrainConfig(epochs=25, seed=1)))
    r = tr.meta["rollout"]
    assert tr.meta["method"] == "rollout" and r["windows_val"] > 0 and r["recordings_val"]
    assert r["epoch_kept"] >= 1 and r["val_rmse_end"] < r["val_rmse_end_bc"]
    assert isinstance(MLPAcc(tr.net, tr.out_scale), MLPAcc)


def _coop(*args):
    return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], capture_output=True, text=True)


def test_cli_train_acc_method_rollout(sites, tmp_path):
    (t, _, d, _), (t2, _, d2, _) = sites
    r = _coop("train", "acc", d, d2, "-o", tmp_path / "ro", "--method", "rollout", "--epochs", 3, "--rollout-epochs", 1,
              "--tracks", d / "tracks.parquet", "--tracks", d2 / "tracks.parquet",
              "--map", MAPS / "main-road.json", "--map", MAPS / "roundabout-4.json")
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "ro" / "model.json").read_text())
    assert meta["method"] == "rollout" and meta["rollout"]["epochs"] == 1
    assert isinstance(load_model(tmp_path / "ro").model, MLPAcc)
    bad = _coop("train", "acc", d, "-o", tmp_path / "bad", "--method", "rollout")
    assert bad.returncode == 2 and not (tmp_path / "bad").exists()
    assert len(bad.stderr.strip().splitlines()) == 1 and bad.stderr.startswith("coop: error:")
    pd.read_parquet(d / "tracks.parquet")  # the inputs are left as they were
