"""Closed-loop measures: which collisions a rollout is charged with (hand-made t-junction scenes)."""

from pathlib import Path

import numpy as np
import pytest

from coopcli.evaluation.closed_loop import collision_at_start
from coopcli.map.scenario_io import load_scenario
from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.protocol import Driver
from coopcli.prediction.rollout import predict
from coopcli.scene.index import build_scene_index
from coopcli.scene.state import make_state

MAPS = Path(__file__).resolve().parents[2] / "maps"


class _NoBrakes:
    """Keeps its speed whatever happens (drives into everything)."""

    def accel(self, f):
        return np.zeros_like(f.v)


@pytest.fixture(scope="module")
def idx():
    return build_scene_index(load_scenario(MAPS / "t-junction.json"))


def _roll(idx, route, s, v, acc):
    st = make_state(np.array(route), np.array(s, float), np.array(v, float), idx.n_routes, is_cav=False)
    pr = predict(idx, st, np.zeros((1, st.n, st.n), dtype=bool), Driver(acc, RuleGapAcceptance()), horizon=6.0,
                 keep_previous_for=0.0, engine="numpy")
    return st, pr


def test_two_conflicting_vehicles_in_one_zone_at_t0_are_a_collision_at_start(idx):
    # zone 5: route 2 (stop 103.2, target 113.7) and route 4 (stop 96.5, target 106.5) conflict
    st, pr = _roll(idx, [2, 4], [108.0, 100.0], [0.0, 0.0], IDM())
    assert pr.zone_conflict[0, 0, 1]  # the rollout sees it ...
    start = collision_at_start(idx, st, pr)
    assert start[0, 1] and start[1, 0]  # ... but it was in the recorded state already


def test_a_rear_end_made_by_the_rollout_is_not_at_start(idx):
    # same route, standing leader 25 m ahead of a follower at 12 m/s
    st, pr = _roll(idx, [0, 0], [60.0, 35.0], [0.0, 12.0], _NoBrakes())
    assert pr.overlap[0, 0, 1]
    assert not collision_at_start(idx, st, pr).any()
    st, pr = _roll(idx, [0, 0], [60.0, 35.0], [0.0, 12.0], IDM())  # IDM brakes in time
    assert not pr.overlap[0].any()


def test_closed_loop_eval_tells_a_careful_driver_from_a_reckless_one():
    from coopcli.evaluation.closed_loop import closed_loop_eval
    from coopcli.evaluation.synthetic import synthetic_tracks
    from tests.prediction.scenes import shipped

    m = shipped("main-road")
    tracks = synthetic_tracks(m, 1, duration=25.0, flow=0.12, seed=7)
    gap = RuleGapAcceptance()
    res = closed_loop_eval(tracks, m, {"idm": Driver(IDM(), gap), "reckless": Driver(_NoBrakes(), gap)}, horizon=10.0)
    idm, reck = res["idm"], res["reckless"]
    assert idm["scenes"] == reck["scenes"] > 10
    assert reck["collision_rate"] > idm["collision_rate"]
    assert reck["collision_rate"] <= reck["zone_collision_rate"] + reck["overlap_collision_rate"]
    assert 0.0 <= idm["scenes_with_collision_at_t0"] <= 1.0 and idm["horizon_s"] == 10.0


def test_the_recorded_vehicles_are_predicted_as_humans(monkeypatch):
    """Evaluation judges the driver model: no recorded vehicle may be a CAV (CAVs are predicted by
    their controller, whatever the driver model is)."""
    import coopcli.evaluation.closed_loop as cl
    from coopcli.evaluation.synthetic import synthetic_tracks
    from tests.prediction.scenes import shipped

    m = shipped("main-road")
    tracks = synthetic_tracks(m, 1, duration=12.0, flow=0.12, seed=3)
    seen, real = [], cl.predict

    def spy(idx, st, *a, **k):
        seen.append(st.is_cav.copy())
        return real(idx, st, *a, **k)

    monkeypatch.setattr(cl, "predict", spy)
    cl.closed_loop_eval(tracks, m, {"idm": Driver(IDM(), RuleGapAcceptance())}, horizon=4.0)
    assert seen and not any(x.any() for x in seen)
