"""HDV route classifier: observables, the one pick function with the rule as fallback, training, CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from coopcli.evaluation.synthetic import synthetic_tracks
from coopcli.models.mlp import MLP
from coopcli.models.route_choice import (
    ROUTE_FEATURES,
    Observed,
    RouteChoiceModel,
    RouteGeometry,
    load_route_model,
    motion,
    pick_routes,
    save_route_model,
)
from tests.prediction.scenes import MAPS, shipped


def test_motion_gives_heading_and_yaw_rate_and_falls_back_when_standing():
    # on a circle of radius 20 m at 10 m/s: yaw rate 0.5 rad/s, heading tangent to the circle
    ang = np.array([0.0, 0.25, 0.5])  # 0.5 s apart
    p = [np.array([[20 * np.cos(a), 20 * np.sin(a)]]) for a in ang]
    h, yaw = motion(*p, lag=0.5)
    assert yaw[0] == pytest.approx(0.5, rel=1e-6)
    assert h[0] == pytest.approx(np.pi / 2 + 0.375, abs=1e-6)  # the chord direction of the last span
    still = np.array([[1.0, 1.0]])
    h, yaw = motion(still, still, still + 0.01, lag=0.5, fallback=np.array([0.3]))
    assert h[0] == 0.3 and yaw[0] == 0.0


def _obs(n: int) -> Observed:
    z = np.zeros(n)
    return Observed(np.zeros((n, 2)), z, z, z, z, np.zeros(n, np.intp), z)


def test_pick_routes_is_the_rule_without_a_model_or_a_choice():
    from coopcli.labels.events import route_divergence

    m = shipped("t-junction")
    geo = RouteGeometry(m, route_divergence(m))
    n_r = len(m.routes)
    ra, rb = next((i, j) for i in range(n_r) for j in range(i + 1, n_r) if m.routes[i].entry_id == m.routes[j].entry_id)
    other = next(k for k in range(n_r) if m.routes[k].entry_id != m.routes[ra].entry_id)
    cand = np.zeros((3, n_r), bool)
    cand[:2, [ra, rb]] = True
    cand[2, other] = True
    rule = np.array([ra, ra, other])
    assert list(pick_routes(None, geo, _obs(3), cand, rule)) == list(rule)
    # a model scoring every candidate by minus its lateral offset: each vehicle on the route it stands on
    w = np.zeros((len(ROUTE_FEATURES), 1))
    w[ROUTE_FEATURES.index("lateral"), 0] = -1.0
    model = RouteChoiceModel(MLP((w,), (np.zeros(1),), np.zeros(len(ROUTE_FEATURES)), np.ones(len(ROUTE_FEATURES))))
    xy = np.vstack([m.routes[rb].centerline[-20], m.routes[ra].centerline[-20], [0.0, 0.0]])
    obs = Observed(xy, np.zeros(3), np.zeros(3), np.ones(3), np.zeros(3), np.array([ra, ra, other]), np.zeros(3))
    assert list(pick_routes(model, geo, obs, cand, rule)) == [rb, ra, other]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    out = []
    for name, seed in (("t-junction", 10), ("main-road", 5)):
        m = shipped(name)
        p = tmp_path_factory.mktemp(name) / "tracks.parquet"
        synthetic_tracks(m, 4, duration=60.0, flow=0.15, seed=seed).to_parquet(p)
        out.append((name, m, p))
    return out


def test_classifier_learns_the_route_once_the_path_shows_it(recordings):
    pytest.importorskip("torch")
    import pandas as pd

    from coopcli.training.route_training import RouteSamples, route_accuracy, route_samples, train_route_classifier

    smp = RouteSamples.concat([route_samples(pd.read_parquet(p), m, tag=n) for n, m, p in recordings])
    assert len(smp.y) > 100 and smp.undecided.any() and (~smp.undecided).any()
    assert smp.cand[np.arange(len(smp.y)), smp.y].all()  # the label is always a candidate
    model, meta = train_route_classifier(smp)
    v = meta["validation"]
    assert v["samples"] > 0 and v["rule"] is not None
    dec = RouteSamples(*(getattr(smp, f)[~smp.undecided] for f in ("x", "cand", "y", "rule", "undecided", "key")))
    assert route_accuracy(model, dec)["classifier"] >= 0.95  # past the parting point the path tells the route


def test_cli_train_route_and_evaluate_with_it(recordings, tmp_path):
    pytest.importorskip("torch")
    name, m, p = recordings[0]

    def coop(*a):
        return subprocess.run([sys.executable, "-m", "coopcli.cli.main", *map(str, a)], capture_output=True, text=True)

    r = coop("train", "route", "-o", tmp_path / "route", "--tracks", p, "--map", MAPS / f"{name}.json", "--epochs", 20)
    assert r.returncode == 0, r.stderr
    assert "rule" in r.stdout
    model, meta = load_route_model(tmp_path / "route")
    assert meta["kind"] == "route" and meta["features"] == list(ROUTE_FEATURES)
    save_route_model(tmp_path / "again", model, {})
    assert np.allclose(load_route_model(tmp_path / "again")[0].net.weights[0], model.net.weights[0])
    e = coop("evaluate-prediction", "--tracks", p, "--map", MAPS / f"{name}.json", "--horizon", "4",
             "--route-model", tmp_path / "route", "-o", tmp_path / "ev")
    assert e.returncode == 0, e.stderr
    doc = json.loads((tmp_path / "ev" / "table.json").read_text())
    assert doc["route_model"] == str(tmp_path / "route")
    bad = coop("evaluate-prediction", "--tracks", p, "--map", MAPS / f"{name}.json", "--route-model", tmp_path / "nope",
               "-o", tmp_path / "ev2")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "ev2").exists()
