"""Scenes where the prediction's flags must fire, and priority-set handling."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.scene.cav import CAVParams

from coopcli.prediction.priority_sets import check_consistent, from_pairs, has_cycle, inconsistency, to_pairs

from . import scenes as S

V = 50 / 3.6


def test_an_infeasible_pair_is_flagged_unfulfilled():
    m = S.crossing()
    # <main, side>: the prioritized main-road CAV is 95 m away at 2 m/s and cannot reach the zone
    # within 6 s, while the side-road CAV is held at its stop line
    veh = [("main", 2.0, 2.0), ("side", S.s_before(m, "z0", "side", 20.0), 8.0)]
    pred, idx, st = S.run(m, veh, sets=[[], [(0, 1)]], horizon=6.0, keep_previous_for=0.0)
    assert pred.unfulfilled[1, 0, 1]
    assert pred.any_unfulfilled[1] and not pred.feasible[1]
    assert not pred.zone_entered[1, 0, 0]
    # no t_min can be sent (the partner does not leave within the horizon): none is applied
    assert pred.t_min is not None and pred.t_min[1, 1, 0] == -np.inf
    # without the pair, the side vehicle simply goes: nothing unfulfilled
    assert not pred.any_unfulfilled[0] and pred.feasible[0]


def test_a_pair_the_yielding_cav_cannot_honour_is_flagged():
    m = S.crossing()
    # <main, side>, but the side CAV is 2 m before its line at 12 m/s and cannot stop: it enters
    # the zone before the main CAV has left it
    veh = [("main", S.s_before(m, "z0", "main", 3.0), 8.0), ("side", S.s_before(m, "z0", "side", 2.0), 12.0)]
    pred, idx, st = S.run(m, veh, sets=[[(0, 1)]], keep_previous_for=0.0)
    assert pred.unfulfilled[0, 0, 1]
    assert not pred.feasible[0]


def test_a_vehicle_forced_into_an_occupied_zone_is_a_collision():
    m = S.crossing()
    # the main vehicle is inside the zone, crawling; the side vehicle arrives at 13.9 m/s, 3 m
    # before its stop line: even at full braking it enters the occupied zone
    ss, _ = S.lines(m, "z0", "main")
    veh = [("main", ss + 1.0, 1.0), ("side", S.s_before(m, "z0", "side", 3.0), V)]
    pred, idx, st = S.run(m, veh)
    assert pred.zone_conflict[0, 0, 1] and pred.zone_conflict[0, 1, 0]
    assert pred.overlap[0, 0, 1]
    assert pred.collision[0] and not pred.feasible[0]
    # it brakes as hard as it can: a CAV, its deceleration grows at its jerk limit (dt = 0.2 s)
    cp = CAVParams()
    np.testing.assert_allclose(pred.a[0, 1, :2], [-cp.jerk_max * 0.2, -2 * cp.jerk_max * 0.2])


def test_best_picks_the_cheapest_feasible_candidate():
    m = S.crossing()
    veh = [("main", S.s_before(m, "z0", "main", 40.0), V), ("side", S.s_before(m, "z0", "side", 30.0), 8.0)]
    pred, _, _ = S.run(m, veh, sets=[[], [(1, 0)], [(0, 1)]], keep_previous_for=0.0)
    b = pred.best()
    assert pred.feasible[b]
    assert pred.cost[b] == pred.cost[pred.feasible].min()


def test_priority_set_round_trip_and_consistency():
    p = from_pairs([[], [(0, 1)], [(0, 1), (1, 0)], [(0, 1), (1, 2), (2, 0)], [(2, 2)]], 3)
    assert to_pairs(p)[1] == [(0, 1)]
    assert has_cycle(p).tolist() == [False, False, True, True, True]
    cav = np.array([True, True, True])
    why = inconsistency(p, cav)
    assert why[0] is None and why[1] is None
    assert "both" in why[2] and "cycle" in why[3] and "itself" in why[4]
    assert "non-CAV" in inconsistency(p[1:2], np.array([True, False, True]))[0]
    conf = np.zeros((3, 3), dtype=bool)
    assert "non-conflicting" in inconsistency(p[1:2], cav, conf)[0]
    with pytest.raises(ValueError, match="priority set 2"):
        check_consistent(p, cav)
    with pytest.raises(ValueError):
        from_pairs([[(0, 3)]], 3)


def test_predict_rejects_bad_shapes():
    from coopcli.prediction.rollout import predict

    pred, idx, st = S.run(S.crossing(), [("main", 10.0, 5.0)])
    with pytest.raises(ValueError, match="candidate_sets"):
        predict(idx, st, np.zeros((2, 3, 3), bool), None)
    with pytest.raises(ValueError, match="horizon"):
        predict(idx, st, np.zeros((1, 1, 1), bool), None, dt=0.0)
