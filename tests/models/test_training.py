"""Training MLP_gap / MLP_acc on small synthetic labels; model files without pickle; torch parity."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from coopcli.evaluation.synthetic import synthetic_tracks  # noqa: E402
from coopcli.labels import extract_labels, write_labels  # noqa: E402
from coopcli.models.mlp import MLPAcc, MLPGap  # noqa: E402
from coopcli.models.model_files import ModelFileError, load_model, reference_forward  # noqa: E402
from coopcli.training.train_mlp import TrainConfig, TrainingError, save_trained, train_acc, train_gap  # noqa: E402
from tests.prediction.scenes import shipped  # noqa: E402


@pytest.fixture(scope="module")
def label_dirs(tmp_path_factory):
    out = []
    for name, seed in (("main-road", 10), ("roundabout-4", 20)):
        m = shipped(name)
        d = tmp_path_factory.mktemp(name)
        write_labels(extract_labels(synthetic_tracks(m, 5, duration=25.0, flow=0.15, seed=seed), m), d)
        out.append(d)
    return out


CFG = TrainConfig(epochs=25, seed=1)
PAPER = TrainConfig(epochs=25, seed=1, gap_inputs="paper", refit=False)  # the paper's MLP_gap, validated weights


def test_gap_training_beats_constant_baseline_and_round_trips(label_dirs, tmp_path):
    tr = train_gap(label_dirs, PAPER)
    v = tr.meta["validation"]
    assert v["val_bce"] < v["baseline_bce"]
    assert v["val_accuracy"] >= v["baseline_accuracy"]
    assert tr.meta["balance"]["resampled"]
    save_trained(tr, tmp_path / "gap")
    raw = (tmp_path / "gap" / "model.safetensors").read_bytes()
    assert b"pickle" not in raw and not raw.startswith(b"\x80")  # safetensors: a JSON header, no pickle
    meta = json.loads((tmp_path / "gap" / "model.json").read_text())
    assert meta["features"] == ["d_targ_i", "v_i", "d_stop_j", "v_j"]
    assert len(meta["training_data"]["sha256"]) == 64 and meta["torch_version"] == torch.__version__
    loaded = load_model(tmp_path / "gap")
    assert isinstance(loaded.model, MLPGap)
    x = np.random.default_rng(0).uniform([0, 0, -5, 0], [60, 14, 100, 14], (500, 4))
    mean, std = np.array(meta["normalization"]["mean"]), np.array(meta["normalization"]["std"])
    with torch.no_grad():
        ref32 = tr.module(torch.tensor((x - mean) / std, dtype=torch.float32)).numpy()
        ref64 = tr.module.double()(torch.tensor((x - mean) / std)).numpy()
    assert np.allclose(reference_forward(loaded.net, x), ref64, atol=1e-5)
    assert np.allclose(reference_forward(loaded.net, x), ref32, atol=1e-5)
    assert np.allclose(loaded.net(x), ref64, atol=2e-3)  # the fast float32 / Pade-tanh inference


def test_acc_training_beats_constant_baseline(label_dirs, tmp_path):
    tr = train_acc(label_dirs, CFG)
    v = tr.meta["validation"]
    assert v["val_mse"] < v["baseline_mse"]
    save_trained(tr, tmp_path / "acc")
    loaded = load_model(tmp_path / "acc")
    assert isinstance(loaded.model, MLPAcc) and loaded.model.out_scale == pytest.approx(tr.out_scale)
    # validation recordings are whole recordings, never split
    assert all(":" in k for k in v["recordings_val"])


def test_split_is_by_recording_and_needs_two(label_dirs, tmp_path):
    import pandas as pd

    d = tmp_path / "one"
    d.mkdir()
    g = pd.read_parquet(label_dirs[0] / "gap.parquet")
    g[g["recording_id"] == g["recording_id"].iloc[0]].to_parquet(d / "gap.parquet")
    with pytest.raises(TrainingError, match="at least 2 recordings"):
        train_gap([d], CFG)


def test_bad_model_folder(tmp_path):
    with pytest.raises(ModelFileError, match="model.json"):
        load_model(tmp_path)
    (tmp_path / "model.json").write_text("{}")
    (tmp_path / "model.safetensors").write_bytes(b"nope")
    with pytest.raises(ModelFileError):
        load_model(tmp_path)


def test_torch_is_not_imported_by_the_cli():
    import subprocess
    import sys

    code = ("import sys, coopcli.cli.main, coopcli.models.model_files, coopcli.labels, coopcli.evaluation.prediction_eval;"
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_early_stopping_keeps_the_epoch_with_the_lowest_validation_loss():
    """On labels that are pure noise every epoch after the first few only memorizes the training
    rows: the kept network is an early one, and its validation loss is below the last epoch's."""
    from coopcli.training.train_mlp import fit_rows

    rng = np.random.default_rng(0)
    x, xv = rng.normal(size=(600, 4)), rng.normal(size=(600, 4))
    y, yv = (rng.random(600) < 0.5).astype(float), (rng.random(600) < 0.5).astype(float)
    cfg = TrainConfig(epochs=200, patience=20, lr=1e-2, batch_size=64, seed=0)
    k = fit_rows(x, y, "bce", cfg, None, xv, yv)
    f = fit_rows(x, y, "bce", TrainConfig(epochs=200, lr=1e-2, batch_size=64, seed=0), None)
    kept, best_ep, full, last = k.net, k.epoch_kept, f.net, f.epoch_kept
    assert last == 200 and best_ep < 100

    def val_loss(net):
        with torch.no_grad():
            return float(torch.nn.BCEWithLogitsLoss()(net(torch.tensor(xv, dtype=torch.float32)),
                                                       torch.tensor(yv, dtype=torch.float32)[:, None]))

    assert val_loss(kept) < val_loss(full)


def test_training_records_the_kept_epoch(label_dirs):
    tr = train_gap(label_dirs, TrainConfig(epochs=25, seed=1, patience=5))
    assert 1 <= tr.meta["validation"]["epoch_kept"] <= 25
    assert tr.meta["config"]["patience"] == 5
    # early stopping is off by default: every epoch is trained and the last one kept
    assert train_gap(label_dirs, CFG).meta["validation"]["epoch_kept"] == CFG.epochs


def test_gap_training_has_weight_decay_and_acc_training_not(label_dirs):
    """MLP_gap is trained with AdamW weight decay 0.1, MLP_acc with plain Adam; both recorded."""
    assert CFG.decay("gap") == 0.1 and CFG.decay("acc") == 0.0
    assert TrainConfig(weight_decay=0.0).decay("gap") == 0.0
    assert train_gap(label_dirs, CFG).meta["weight_decay"] == 0.1
    with pytest.raises(ValueError, match="weight_decay"):
        TrainConfig(weight_decay=-1.0)


def test_weight_decay_shrinks_the_weights():
    """Same data, same seed: a strong decay gives a network of smaller weights."""
    from coopcli.training.train_mlp import fit_rows

    rng = np.random.default_rng(1)
    x = rng.normal(size=(800, 4))
    y = (x[:, 0] + 0.3 * rng.normal(size=800) > 0).astype(float)
    cfg = TrainConfig(epochs=60, lr=1e-2, batch_size=64, seed=0)

    def norm(wd: float) -> float:
        net = fit_rows(x, y, "bce", cfg, None, weight_decay=wd).net
        return float(sum((p.detach() ** 2).sum() for n, p in net.named_parameters() if n.endswith("weight")))

    assert norm(1.0) < 0.5 * norm(0.0)


def test_per_decision_weights_give_every_decision_weight_one():
    """A decision (recording, i, j, zone) seen in 4 frames weighs 1/4 per frame; intersection and
    roundabout rows end up with equal total weight."""
    import pandas as pd

    from coopcli.training.train_mlp import decision_weights

    df = pd.DataFrame({"rec_key": ["0:a"] * 5 + ["1:b"] * 2, "track_i": [1, 1, 1, 1, 2, 7, 7],
                       "track_j": [3, 3, 3, 3, 3, 8, 8], "zone_id": ["Z1"] * 7, "i_first": [False] * 7})
    kind = np.array(["intersection"] * 5 + ["roundabout"] * 2)
    w = decision_weights(df, kind)
    assert np.allclose(w[:5], [0.25] * 4 + [1.0])  # two decisions in the intersection rows: total 2
    assert w[5:].sum() == pytest.approx(w[:5].sum())  # one roundabout decision, scaled up to total 2
    with pytest.raises(TrainingError, match="track_j"):
        decision_weights(df.drop(columns="track_j"), kind)


def test_per_decision_training_runs_and_is_recorded(label_dirs):
    tr = train_gap(label_dirs, TrainConfig(epochs=5, seed=1, per_decision=True))
    assert tr.meta["per_decision"] is True and np.isfinite(tr.meta["validation"]["val_bce"])


def test_cli_train_gap_passes_weight_decay_and_per_decision(label_dirs, tmp_path):
    import subprocess
    import sys

    def coop(*args):
        return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, args)], capture_output=True, text=True)

    r = coop("train", "gap", *label_dirs, "-o", tmp_path / "g", "--epochs", 3, "--weight-decay", 0, "--per-decision")
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "g" / "model.json").read_text())
    assert meta["weight_decay"] == 0.0 and meta["per_decision"] is True
    r = coop("train", "gap", *label_dirs, "-o", tmp_path / "h", "--weight-decay", -1)
    assert r.returncode == 2 and not (tmp_path / "h").exists()
    r = coop("train", "gap", *label_dirs, "-o", tmp_path / "p", "--epochs", 3, "--inputs", "paper", "--no-refit")
    assert r.returncode == 0, r.stderr
    meta = json.loads((tmp_path / "p" / "model.json").read_text())
    assert meta["features"] == ["d_targ_i", "v_i", "d_stop_j", "v_j"] and meta["refit"] is False
    r = coop("train", "gap", *label_dirs, "-o", tmp_path / "q", "--inputs", "all")
    assert r.returncode == 2 and not (tmp_path / "q").exists()


def test_gap_training_takes_the_follow_up_flag_by_default_and_saves_it(label_dirs, tmp_path):
    """Default MLP_gap inputs: the paper's four and the follow-up flag, in model.json and in the
    loaded model, which then reads the flag: flipping it changes some decisions."""
    from coopcli.models.protocol import GapFeatures

    tr = train_gap(label_dirs, CFG)
    assert tr.meta["inputs"] == "follow-up" and tr.meta["validation"]["val_bce"] < tr.meta["validation"]["baseline_bce"]
    save_trained(tr, tmp_path / "gap")
    meta = json.loads((tmp_path / "gap" / "model.json").read_text())
    assert meta["features"] == ["d_targ_i", "v_i", "d_stop_j", "v_j", "follow_up"]
    model = load_model(tmp_path / "gap").model
    assert model.features == tuple(meta["features"]) and "follow_up" in model.inputs
    rng = np.random.default_rng(0)
    n = 4000
    f = {k: rng.uniform(lo, hi, n) for k, lo, hi in (("d_targ_i", 0, 60), ("v_i", 0, 14), ("d_stop_j", 1, 100),
                                                      ("v_j", 0, 14), ("d_stop_i", 0, 50))}
    ones = np.ones(n, bool)
    go = [model.accept_gap(GapFeatures(**f, follow_up=fu * ones, valid=ones)) for fu in (False, True)]
    assert (go[0] != go[1]).any()


def test_refit_trains_the_saved_weights_on_every_recording(label_dirs):
    """Validation metrics come from the run without the validation recordings; the saved weights
    (and normalization) from a second run on all rows, as many epochs as the first kept."""
    on = train_gap(label_dirs, CFG)
    off = train_gap(label_dirs, TrainConfig(epochs=25, seed=1, refit=False))
    assert on.meta["refit"] is True and off.meta["refit"] is False
    assert on.meta["validation"] == off.meta["validation"]
    assert on.meta["n_refit"] > on.meta["validation"]["n_train"]
    assert not np.allclose(on.net._w[0], off.net._w[0])
    assert CFG.refits("gap") and not CFG.refits("acc")
    acc = train_acc(label_dirs, TrainConfig(epochs=3, seed=1, refit=True))
    assert acc.meta["refit"] is True and np.isfinite(acc.meta["validation"]["val_rmse"])


def test_paper_inputs_and_unknown_inputs(label_dirs):
    assert train_gap(label_dirs, PAPER).features == ("d_targ_i", "v_i", "d_stop_j", "v_j")
    with pytest.raises(ValueError, match="gap_inputs"):
        TrainConfig(gap_inputs="everything")
