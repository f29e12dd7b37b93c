"""Urgency data: label sign on a hand-made scene, generation (resumable parts), pairwise fit, CLI."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from coopcli.cli.main import app
from coopcli.experiments.urgency_data import (
    COLUMNS,
    PART,
    UrgencyDataConfig,
    generate_urgency_data,
    pair_labels,
    read_urgency_data,
)
from coopcli.planning.problem import default_prediction_driver
from coopcli.planning.urgency import load_urgency_model
from coopcli.scene.index import build_scene_index
from coopcli.scene.state import make_state
from coopcli.training.urgency import (
    UrgencyTrainConfig,
    held_out_metrics,
    pair_features,
    pair_metrics,
    train_urgency,
    training_targets,
)
from tests.conftest import REPO
from tests.prediction import scenes as S

TJ = REPO / "maps" / "t-junction.json"


def test_label_sign_on_a_hand_made_scene():
    """A side-road CAV standing at its stop line for 30 s and a main-road CAV 70 m away: letting
    the standing one go first costs less, so u_side - u_main = L(main first) - L(side first) > 0."""
    m = S.crossing()
    idx = build_scene_index(m)
    rid = m.route_index()
    st = make_state([rid["side"], rid["main"]], [S.s_before(m, "z0", "side", 0.5), S.s_before(m, "z0", "main", 70.0)],
                    [0.0, 10.0], len(m.routes), t_slow=[30.0, 0.0])
    lab = pair_labels(idx, st, 0, 1, default_prediction_driver())
    assert lab["feasible_ij"]
    assert lab["loss_ij"] < lab["loss_ji"]
    assert lab["label"] == pytest.approx(lab["loss_ji"] - lab["loss_ij"]) and lab["label"] > 0
    swapped = pair_labels(idx, st, 1, 0, default_prediction_driver())
    assert swapped["label"] == pytest.approx(-lab["label"])


def test_generation_writes_one_part_per_run_and_resumes(tmp_path):
    cfg = UrgencyDataConfig(runs=2, duration=2.0, seed=1)
    out = tmp_path / "urg.parquet"
    res = generate_urgency_data([TJ], out, cfg)
    assert res == {"runs": 2, "skipped": 0, "rows": res["rows"]}
    parts = sorted(p.name for p in out.glob("part-*.parquet"))
    assert parts == [PART.format(0), PART.format(1)]
    df = read_urgency_data([out])
    assert list(df.columns) == list(COLUMNS) and len(df) == res["rows"] > 0
    assert np.allclose(df["label"], df["loss_ji"] - df["loss_ij"])
    assert (df["i"] != df["j"]).all()
    again = generate_urgency_data([TJ], out, cfg)
    assert again == {"runs": 2, "skipped": 2, "rows": 0}
    # deterministic: a part regenerated equals the first one
    (out / PART.format(1)).unlink()
    generate_urgency_data([TJ], out, cfg)
    pd.testing.assert_frame_equal(read_urgency_data([out]), df)


def _synthetic(n: int = 400, seed: int = 0) -> pd.DataFrame:
    """Rows whose true urgency is u = -d_stop / 5 (closer goes first)."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0, 60, (n, 2))
    v = rng.uniform(0, 12, (n, 2))
    cnt = rng.integers(0, 3, (n, 4)).astype(float)
    label = (d[:, 1] - d[:, 0]) / 5.0
    return pd.DataFrame({
        "run": np.arange(n) % 5, "map": "x", "t": 0.0, "i": 0, "j": 1,
        "d_stop_i": d[:, 0], "v_i": v[:, 0], "n_lead_i": cnt[:, 0], "n_foll_i": cnt[:, 1],
        "d_stop_j": d[:, 1], "v_j": v[:, 1], "n_lead_j": cnt[:, 2], "n_foll_j": cnt[:, 3],
        "loss_ij": 10.0, "loss_ji": 10.0 + label, "label": label, "feasible_ij": True, "feasible_ji": True,
    })[list(COLUMNS)]


def test_pairwise_fit_learns_the_order():
    df = _synthetic()
    net, meta = train_urgency(df, UrgencyTrainConfig(epochs=60, seed=0))
    v = meta["validation"]
    assert v["mse"] < 0.2 * v["baseline_mse"] and v["order_accuracy"] > 0.9
    x = np.array([[5.0, 5.0, 0, 0], [50.0, 5.0, 0, 0]])
    u = net(x)[:, 0]
    assert u[0] > u[1]  # the closer one is more urgent


def test_arrival_order_baseline_is_fifos_rule():
    """Targets that favour the earlier arrival (d_stop / max(v, 0.1 m/s)) give the baseline 1, the
    reversed targets 0; rows with |target| <= 0.1 s count in neither; a tie goes to i (FIFO's lower index)."""
    df = _synthetic(200)
    xi, xj = pair_features(df)
    arr_i, arr_j = xi[:, 0] / np.maximum(xi[:, 1], 0.1), xj[:, 0] / np.maximum(xj[:, 1], 0.1)
    y = arr_j - arr_i
    net, _ = train_urgency(df, UrgencyTrainConfig(epochs=1))
    m = pair_metrics(net, xi, xj, y)
    assert m["arrival_order_accuracy"] == 1.0 and m["order_rows"] == int(np.sum(np.abs(y) > 0.1))
    assert pair_metrics(net, xi, xj, -y)["arrival_order_accuracy"] == 0.0
    tie = pair_metrics(net, xi[:1], xi[:1], np.array([1.0]))
    assert tie["arrival_order_accuracy"] == 1.0
    assert pair_metrics(net, xi[:1], xj[:1], np.array([0.05]))["order_accuracy"] is None


def test_held_out_data_is_measured_not_trained_on():
    df, other = _synthetic(400, seed=0), _synthetic(300, seed=1)
    net, meta = train_urgency(df, UrgencyTrainConfig(epochs=60, seed=0), held_out=other)
    h = meta["held_out"]
    assert h == held_out_metrics(net, other)
    assert h["rows"] == 300 and h["runs"] == 5 and h["order_accuracy"] > 0.9
    assert h["both_feasible"]["rows"] == 300  # every synthetic row has both orders feasible
    other.loc[:99, "feasible_ji"] = False
    assert held_out_metrics(net, other)["both_feasible"]["rows"] == 200
    _, alone = train_urgency(df, UrgencyTrainConfig(epochs=60, seed=0))
    assert "held_out" not in alone and alone["training"] == meta["training"]


def test_rows_with_one_feasible_order_favour_it():
    df = _synthetic(20)
    df.loc[0, ["feasible_ij", "feasible_ji", "label"]] = [True, False, -3.0]
    df.loc[1, ["feasible_ij", "feasible_ji", "label"]] = [False, False, 2.0]
    use, y = training_targets(df, UrgencyTrainConfig())
    assert 1 not in use.index and y[0] == 1.0
    use, _ = training_targets(df, UrgencyTrainConfig(rows="both"))
    assert 0 not in use.index


def test_cli_generate_and_train(tmp_path):
    cli = CliRunner()
    out = tmp_path / "urg.parquet"
    r = cli.invoke(app, ["generate-urgency-data", "--map", str(REPO / "maps" / "t-*.json"), "--runs", "3",
                         "--duration", "3", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "3 runs" in r.output
    model = tmp_path / "model"
    r = cli.invoke(app, ["train", "urgency", str(out), "-o", str(model), "--epochs", "3", "--note", "test data"])
    assert r.exit_code == 0, r.output
    m, meta = load_urgency_model(model)
    assert meta["data_note"] == "test data" and meta["training"]["rows_used"] > 0
    r = cli.invoke(app, ["train", "urgency", str(out), "-o", str(model)])
    assert r.exit_code != 0  # exists without --force
    held = tmp_path / "held"
    r = cli.invoke(app, ["generate-urgency-data", "--map", str(REPO / "maps" / "t-*.json"), "--runs", "2",
                         "--duration", "3", "--seed", "1", "-o", str(held)])
    assert r.exit_code == 0, r.output
    r = cli.invoke(app, ["train", "urgency", str(out), "--held-out", str(held), "-o", str(model), "--epochs", "3",
                         "--force"])
    assert r.exit_code == 0, r.output
    assert "held-out MSE" in r.output and "arrival order" in r.output
    _, meta = load_urgency_model(model)
    assert meta["held_out"]["data"] == [str(held)] and meta["held_out"]["rows"] > 0
    r = cli.invoke(app, ["train", "urgency", str(out), "--held-out", str(out), "-o", str(tmp_path / "m2")])
    assert r.exit_code != 0 and "held-out data is also training data" in str(r.exception)
    assert not (tmp_path / "m2").exists()
    for cmd in (["generate-urgency-data", "--help"], ["train", "urgency", "--help"]):
        r = cli.invoke(app, cmd)
        assert r.exit_code == 0 and "Usage" in r.output


def test_train_urgency_cli_defaults_are_the_configs():
    from tests.cli.test_help import COMMANDS

    params = {p.name: p.default for p in COMMANDS[("train", "urgency")].params}
    cfg = UrgencyTrainConfig()
    assert (params["epochs"], params["seed"], params["rows"].value, params["infeasible_margin"]) == (
        cfg.epochs, cfg.seed, cfg.rows, cfg.infeasible_margin)
