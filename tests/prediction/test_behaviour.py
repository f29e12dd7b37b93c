"""Behavioural scenes: right of way, priority pairs, car following, cost.

Each scene runs on a map built in code (tests/prediction/scenes.py) and, where the issue asks
for it, on the shipped maps (maps/*.json; a missing one is an error).
"""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.map.scenario import PrioritySource, ZoneKind
from coopcli.prediction.cost import weights

from . import scenes as S

V = 50 / 3.6


def _front(pred, st, i):
    return pred.s[0, i] + 0.5 * st.length[i]


def _rear(pred, st, i):
    return pred.s[0, i] - 0.5 * st.length[i]


def _main_side(map_name: str | None):
    if map_name is None:
        m = S.crossing()
        return m, "z0", "main", "side"
    m = S.shipped(map_name)
    z, hi, lo = S.find_pair(m, ZoneKind.CROSSING, major_high=True)
    return m, z, hi, lo


@pytest.mark.parametrize("map_name", [None, "main-road", "t-junction"])
def test_side_road_vehicle_stops_for_approaching_main_road_vehicle(map_name):
    m, z, hi, lo = _main_side(map_name)
    ss_lo, _ = S.lines(m, z, lo)
    _, st_hi = S.lines(m, z, hi)
    pred, idx, st = S.run(m, [(hi, S.s_before(m, z, hi, 70.0), V), (lo, S.s_before(m, z, lo, 15.0), 6.0)])
    f_lo = _front(pred, st, 1)
    rear_hi = _rear(pred, st, 0)
    passed = np.nonzero(rear_hi > st_hi)[0][0]
    # the side vehicle stays behind its stop line until the main vehicle has left the zone ...
    assert np.all(f_lo[:passed] < ss_lo)
    # ... and comes (nearly) to a halt there
    assert pred.v[0, 1, :passed].min() < 1.0
    assert not pred.collision[0]
    zi = idx.zone_ids.index(z)
    assert pred.zone_rank[0, 0, zi] < pred.zone_rank[0, 1, zi]


def _large_gap(m, z, hi, lo, is_cav):
    # the main-road vehicle arrives in about 10 s, the side-road vehicle in about 2 s
    s_hi = max(S.s_before(m, z, hi, 120.0), 2.5)
    ss_hi, _ = S.lines(m, z, hi)
    v_hi = min(V, (ss_hi - s_hi) / 10.0)  # arrives at its stop line after about 10 s
    return S.run(m, [(hi, s_hi, v_hi), (lo, S.s_before(m, z, lo, 15.0), 8.0)], is_cav=is_cav)


@pytest.mark.parametrize("map_name", [None, "main-road", "t-junction"])
def test_side_road_vehicle_goes_when_the_gap_is_large(map_name):
    """HDVs: the driver model's critical-gap rule (t_c 5 s) accepts a 7 s gap."""
    m, z, hi, lo = _main_side(map_name)
    pred, idx, st = _large_gap(m, z, hi, lo, False)
    zi = idx.zone_ids.index(z)
    assert pred.zone_entered[0, 1, zi]
    assert pred.v[0, 1].min() > 2.0  # it does not stop
    assert pred.zone_entry_t[0, 1, zi] < 4.0
    assert not pred.collision[0]


@pytest.mark.parametrize("map_name", [None, "main-road", "t-junction"])
def test_a_side_road_cav_is_predicted_by_its_own_conservative_gap_acceptance(map_name):
    """The same scene with CAVs: the predictor runs the CAV controller, which assumes the main-road
    vehicle may accelerate (CAVParams.a_reach) and needs 5.5 s: it waits, as the simulated CAV does."""
    m, z, hi, lo = _main_side(map_name)
    pred, idx, st = _large_gap(m, z, hi, lo, True)
    zi = idx.zone_ids.index(z)
    assert pred.zone_rank[0, 0, zi] < pred.zone_rank[0, 1, zi] or not pred.zone_entered[0, 1, zi]
    assert pred.v[0, 1].min() < 1.0


@pytest.mark.parametrize("map_name", [None, "main-road"])
def test_priority_pair_reverses_the_order_of_two_cavs(map_name):
    m, z, hi, lo = _main_side(map_name)
    veh = [(hi, S.s_before(m, z, hi, 40.0), V), (lo, S.s_before(m, z, lo, 30.0), 8.0)]
    pred, idx, st = S.run(m, veh, sets=[[], [(1, 0)]], keep_previous_for=0.0)
    zi = idx.zone_ids.index(z)
    # map rule: main first; with <side, main>: side first, main waits
    assert pred.zone_entry_t[0, 0, zi] < pred.zone_entry_t[0, 1, zi]
    assert pred.zone_entry_t[1, 1, zi] < pred.zone_entry_t[1, 0, zi]
    assert pred.order[0, 0, 1] and not pred.order[0, 1, 0]
    assert pred.order[1, 1, 0] and not pred.order[1, 0, 1]
    # main waits at its stop line until the side vehicle's rear has passed its target line
    ss_hi, _ = S.lines(m, z, hi)
    _, st_lo = S.lines(m, z, lo)
    out = np.nonzero(pred.s[1, 1] - 0.5 * st.length[1] > st_lo)[0][0]
    assert np.all(pred.s[1, 0, :out] + 0.5 * st.length[0] < ss_hi)
    assert pred.feasible.all()
    assert not pred.unfulfilled.any()


def test_keep_previous_applies_the_previous_set_first():
    m = S.crossing()
    veh = [("main", S.s_before(m, "z0", "main", 40.0), V), ("side", S.s_before(m, "z0", "side", 30.0), 8.0)]
    a, _, _ = S.run(m, veh, sets=[[(1, 0)]], keep_previous_for=0.0)
    b, _, _ = S.run(m, veh, sets=[[(1, 0)]], keep_previous_for=1.0)
    # in the first second the empty previous set applies: the side vehicle yields (slows down)
    assert b.v[0, 1, 5] < a.v[0, 1, 5]


@pytest.mark.parametrize("map_name", [None, "roundabout-3", "roundabout-4"])
def test_roundabout_entry_yields_to_circulating_traffic(map_name):
    if map_name is None:
        m, z, circ, entry = S.roundabout(), "z0", "circ", "entry"
    else:
        m = S.shipped(map_name)
        z, circ, entry = S.find_pair(m, ZoneKind.MERGING, PrioritySource.ROUNDABOUT)
    ss_e, _ = S.lines(m, z, entry)
    _, st_c = S.lines(m, z, circ)
    pred, idx, st = S.run(m, [(circ, S.s_before(m, z, circ, 35.0), 8.0), (entry, S.s_before(m, z, entry, 12.0), 6.0)])
    passed = np.nonzero(_rear(pred, st, 0) > st_c)[0][0]
    assert np.all(_front(pred, st, 1)[:passed] < ss_e)
    assert pred.v[0, 1, :passed].min() < 1.5
    assert pred.zone_entered[0, 1, idx.zone_ids.index(z)]
    assert not pred.collision[0]


@pytest.mark.parametrize("scene", ["crossing", "merge", "roundabout"])
def test_a_follower_never_passes_its_leader(scene):
    m = getattr(S, scene)()
    low = "side" if scene != "roundabout" else "entry"
    high = "main" if scene != "roundabout" else "circ"
    z = "z0"
    # a queue of three on the low-priority road, all yielding to a stream on the main road
    veh = [(low, S.s_before(m, z, low, 10.0), 6.0), (low, S.s_before(m, z, low, 22.0), 8.0),
           (low, S.s_before(m, z, low, 36.0), 10.0)]
    veh += [(high, S.s_before(m, z, high, d), V) for d in (30.0, 60.0)]
    pred, idx, st = S.run(m, veh)
    for lead, foll in ((0, 1), (1, 2), (3, 4)):
        gap = (pred.s[0, lead] - pred.s[0, foll]) - 0.5 * (st.length[lead] + st.length[foll])
        assert gap.min() > 0.5, (lead, foll, gap.min())
    assert not pred.collision[0]


@pytest.mark.parametrize("cav", [False, True])
def test_a_u_turn_follows_a_vehicle_where_their_routes_share_the_ring_a_second_time(cav):
    # openDD rdb1: E2-X2 and E3-X3 both go round the ring; E3-X3's end of the ring is E2-X2's start of it
    # (offset +22.9 m), besides the stretch where E2-X2's end is E3-X3's start (-61.9 m)
    m = S.shipped("real/opendd/rdb1")
    rid = m.route_index()
    pred, idx, st = S.run(m, [("E3-X3", 75.0, 0.0), ("E2-X2", 70.0, 8.0)], is_cav=[cav, cav])
    a, b = rid["E2-X2"], rid["E3-X3"]
    on, pos = idx.on_path(a, b, pred.s[0, 0])  # the leader's position on the follower's path (T, S)
    assert on[0, 1] and not on[0, 0]
    gap = pos[:, 1] - pred.s[0, 1] - 4.5
    assert gap[on[:, 1]].min() > 1.0
    assert not pred.collision[0]


def test_merging_vehicle_follows_on_the_shared_lane():
    m = S.merge()
    # the side vehicle merges in front of a far main-road vehicle; afterwards the main vehicle follows it
    pred, idx, st = S.run(m, [("side", S.s_before(m, "z0", "side", 5.0), 6.0),
                              ("main", S.s_before(m, "z0", "main", 100.0), V)])
    rm, rs = m.route_index()["main"], m.route_index()["side"]
    on_main = pred.s[0, 0] >= idx.sh_lo[rm, rs, 0]
    assert on_main.any()
    gap = pred.s[0, 0] + idx.sh_off[rm, rs, 0] - pred.s[0, 1] - 4.5
    assert gap[on_main].min() > 1.0
    assert pred.zone_entry_t[0, 0, 0] < pred.zone_entry_t[0, 1, 0]
    assert not pred.collision[0]


def test_narrowing_the_obstructed_direction_waits():
    m = S.shipped("narrowing")
    z, hi, lo = S.find_pair(m)
    ss_lo, _ = S.lines(m, z, lo)
    pred, idx, st = S.run(m, [(hi, S.s_before(m, z, hi, 20.0), 10.0), (lo, S.s_before(m, z, lo, 20.0), 10.0)])
    _, st_hi = S.lines(m, z, hi)
    passed = np.nonzero(_rear(pred, st, 0) > st_hi)[0]
    end = passed[0] if len(passed) else pred.s.shape[-1]
    assert np.all(_front(pred, st, 1)[:end] < ss_lo)
    assert not pred.collision[0]


def test_free_flow_at_the_speed_limit_has_zero_time_loss():
    m = S.same_entry()
    pred, idx, st = S.run(m, [("straight", 110.0, V), ("right", 10.0, V)])  # no one ahead of anyone
    assert pred.time_loss[0] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(pred.v[0], V)
    assert pred.cost[0] == pytest.approx(0.0, abs=1e-9)


def test_weights_follow_one_plus_t_slow_over_ten_seconds():
    assert np.allclose(weights(np.array([0.0, 5.0, 10.0, 30.0])), [1.0, 1.5, 2.0, 4.0])
    m = S.crossing()
    veh = [("main", S.s_before(m, "z0", "main", 40.0), V), ("side", S.s_before(m, "z0", "side", 10.0), 2.0)]
    a, _, _ = S.run(m, veh, t_slow=[0.0, 0.0])
    b, _, _ = S.run(m, veh, t_slow=[0.0, 20.0])
    assert np.allclose(b.weights, [1.0, 3.0])
    # the main vehicle drives freely (no loss), so the weighted loss triples with w_side = 3
    assert b.time_loss[0] == pytest.approx(3.0 * a.time_loss[0], rel=1e-9)
    assert a.time_loss[0] > 1.0


def test_switching_cost_counts_new_ordered_pairs():
    m = S.crossing()
    veh = [("main", S.s_before(m, "z0", "main", 40.0), V), ("side", S.s_before(m, "z0", "side", 30.0), 8.0)]
    prev_order = np.array([[False, True], [False, False]])  # main before side
    pred, _, _ = S.run(m, veh, sets=[[], [(1, 0)]], previous_order=prev_order, keep_previous_for=0.0)
    assert pred.switching_cost[0] == 0.0
    assert pred.switching_cost[1] == 1.0
    assert np.allclose(pred.cost, pred.time_loss + pred.switching_cost)


def test_hdv_is_assumed_on_its_most_conflicting_route():
    from coopcli.scene.interactions import assumed_routes
    from coopcli.scene.index import build_scene_index
    from coopcli.scene.state import make_state

    m = S.shipped("main-road")
    idx = build_scene_index(m)
    rid = m.route_index()
    cand = np.zeros((1, len(m.routes)), dtype=bool)
    for r in ("E1-X1", "E1-X2", "E1-X3"):
        cand[0, rid[r]] = True
    st = make_state([rid["E1-X1"]], [20.0], [10.0], len(m.routes), is_cav=False, candidate_routes=cand)
    route, s = assumed_routes(idx, st)
    n_zones = {r: int(idx.rz_valid[rid[r]].sum()) for r in ("E1-X1", "E1-X2", "E1-X3")}
    assert n_zones[m.routes[route[0]].id] == max(n_zones.values())
    assert s[0] == pytest.approx(20.0, abs=0.5)


def test_a_cav_does_not_yield_to_cavs_on_its_nc_list():
    m = S.crossing()
    veh = [("main", S.s_before(m, "z0", "main", 70.0), V), ("side", S.s_before(m, "z0", "side", 15.0), 6.0)]
    yielding, idx, st = S.run(m, veh)
    nc = np.array([[False, False], [True, False]])  # main is on the side CAV's NC list
    told, _, _ = S.run(m, veh, nc=nc)
    assert yielding.zone_rank[0, 1, 0] == 1 and told.zone_rank[0, 1, 0] == 0
    assert told.v[0, 1].min() > 3.0
    assert not told.collision[0]  # the main vehicle waits for the occupied zone


def test_right_before_left_on_the_shipped_map():
    m = S.shipped("right-before-left")
    z, hi, lo = S.find_pair(m, ZoneKind.CROSSING, PrioritySource.RIGHT_BEFORE_LEFT)
    ss_lo, _ = S.lines(m, z, lo)
    _, st_hi = S.lines(m, z, hi)
    pred, idx, st = S.run(m, [(hi, S.s_before(m, z, hi, 40.0), 10.0), (lo, S.s_before(m, z, lo, 15.0), 6.0)])
    passed = np.nonzero(_rear(pred, st, 0) > st_hi)[0][0]
    assert np.all(_front(pred, st, 1)[:passed] < ss_lo)
    assert not pred.collision[0]


def test_hdvs_and_mlp_drivers_run_through_the_same_rollout():
    from coopcli.models.mlp import MLP, MLPAcc, MLPGap
    from coopcli.models.protocol import ACC_FEATURE_NAMES, Driver

    rng = np.random.default_rng(0)
    drv = Driver(MLPAcc(MLP.random(len(ACC_FEATURE_NAMES), 1, rng)), MLPGap(MLP.random(4, 1, rng)))
    m = S.roundabout()
    veh = [("circ", S.s_before(m, "z0", "circ", 30.0), 8.0), ("entry", S.s_before(m, "z0", "entry", 15.0), 6.0)]
    pred, idx, st = S.run(m, veh, driver=drv, is_cav=[True, False], sets=[[], []])
    assert pred.s.shape == (2, 2, 61) and np.all(np.isfinite(pred.s)) and np.all(pred.v >= 0)
    assert np.array_equal(pred.s[0], pred.s[1])
