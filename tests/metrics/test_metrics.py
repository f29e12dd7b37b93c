"""Metrics on hand-made runs, values worked out by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.metrics import METRICS_VERSION, run_metrics, trip_waits
from coopcli.simulation.run import CollisionKind
from tests.metrics.simruns import constant_run, make_run

MAPS = Path(__file__).resolve().parents[2] / "maps"


@pytest.fixture(scope="module")
def tjunction():
    # Z1 (index 0): merging, priority pair E1-X2 (route 0) over E3-X2 (route 5)
    return load_scenario(MAPS / "t-junction.json")


def test_vehicle_standing_3s_waits_3s_and_is_stopped(tjunction):
    # 10 s at dt 0.1: slot 0 drives 10 m/s, stands 30 samples (3 s), drives again; slot 1 never slows
    v = np.full((100, 2), 10.0)
    v[40:70, 0] = 0.0
    r = run_metrics(make_run(v, np.tile([0, 1], (100, 1))), tjunction)
    assert r.trips_counted == r.trips_completed == 2
    assert r.wait_time_s == pytest.approx((3.0 + 0.0) / 2)
    assert r.stopped_share == pytest.approx(0.5)


def test_slow_but_not_stopped_waits_without_stopping(tjunction):
    v = np.full((100, 1), 10.0)
    v[10:30, 0] = 1.0  # 3.6 km/h: below 5 km/h (waiting) but above 1 km/h (not stopped)
    r = run_metrics(make_run(v, np.zeros((100, 1), int)), tjunction)
    assert r.wait_time_s == pytest.approx(2.0)
    assert r.stopped_share == 0.0


def test_a_vehicle_still_waiting_at_the_end_counts_with_its_waiting_so_far_and_is_flagged(tjunction):
    v = np.zeros((50, 3))  # everyone stands still the whole run (5 s)
    trip = np.tile([0, 1, 2], (50, 1))
    run = make_run(v, trip, trip_t_end=[4.0, np.nan, 3.0], trip_entered=[True, True, False])
    tw = trip_waits(run)
    # trip 0 entered and left; trip 1 entered and is still waiting at the end; trip 2 began inside the scene
    assert tw.counted.tolist() == [True, True, False]
    assert tw.completed.tolist() == [True, False, False]
    assert tw.censored.tolist() == [False, True, False]
    assert tw.wait_s[1] == pytest.approx(5.0)  # its waiting so far
    r = run_metrics(run, tjunction)
    assert (r.trips_counted, r.trips_censored, r.trips_completed) == (2, 1, 1)
    assert r.wait_time_s == pytest.approx(5.0)  # (5 + 5) / 2: the censored trip counts
    assert r.stopped_share == 1.0
    # the completed-trip figure beside it: trip 0 alone
    assert r.wait_time_completed_s == pytest.approx(5.0)
    assert r.stopped_share_completed == 1.0
    # exits count for every trip leaving inside the window: trips 0 and 2
    assert r.trips_exited == 2


def test_a_starving_vehicle_raises_the_default_but_not_the_completed_figure(tjunction):
    v = np.full((100, 2), 10.0)
    v[:, 1] = 0.0  # slot 1 waits the whole 10 s and never leaves
    run = make_run(v, np.tile([0, 1], (100, 1)), trip_t_end=[9.9, np.nan])
    r = run_metrics(run, tjunction)
    assert r.wait_time_s == pytest.approx((0.0 + 10.0) / 2)
    assert r.stopped_share == pytest.approx(0.5)
    assert r.wait_time_completed_s == 0.0 and r.stopped_share_completed == 0.0


def test_a_completed_trip_counts_the_same_in_both_figures(tjunction):
    v = np.full((100, 3), 10.0)
    v[20:45, 0] = 0.0  # trip 0 stands 2.5 s
    v[10:30, 1] = 1.0  # trip 1 crawls 2 s below 5 km/h without stopping
    r = run_metrics(make_run(v, np.tile([0, 1, 2], (100, 1))), tjunction)
    assert r.trips_censored == 0
    for default, completed in (("wait_time_s", "wait_time_completed_s"), ("stopped_share", "stopped_share_completed"),
                               ("wait_time_hdv_s", "wait_time_completed_hdv_s"),
                               ("stopped_share_hdv", "stopped_share_completed_hdv")):
        assert getattr(r, default) == pytest.approx(getattr(r, completed)), default
    assert r.wait_time_s == pytest.approx((2.5 + 2.0 + 0.0) / 3)


def test_waiting_per_vehicle_kind_and_pooled(tjunction):
    v = np.full((100, 3), 10.0)
    v[:30, 0] = 0.0  # CAV trip 0 stands 3 s, then leaves
    v[:, 2] = 0.0  # HDV trip 2 stands the whole run, still inside at the end
    run = make_run(v, np.tile([0, 1, 2], (100, 1)), trip_is_cav=[True, False, False], trip_t_end=[9.9, 9.9, np.nan])
    r = run_metrics(run, tjunction)
    assert r.wait_time_cav_s == pytest.approx(3.0)
    assert r.wait_time_hdv_s == pytest.approx((0.0 + 10.0) / 2)
    assert r.wait_time_s == pytest.approx((3.0 + 0.0 + 10.0) / 3)
    assert r.wait_time_completed_hdv_s == 0.0 and r.wait_time_completed_cav_s == pytest.approx(3.0)
    assert r.stopped_share_cav == 1.0 and r.stopped_share_hdv == pytest.approx(0.5)
    assert r.stopped_share_completed_hdv == 0.0


def test_a_kind_without_trips_has_no_waiting_time(tjunction):
    r = run_metrics(constant_run(), tjunction)  # two HDV trips
    assert np.isnan(r.wait_time_cav_s) and np.isnan(r.stopped_share_completed_cav)
    assert r.wait_time_hdv_s == 0.0


def test_reinserted_slot_starts_a_new_trip(tjunction):
    v = np.full((100, 1), 10.0)
    v[20:40, 0] = 0.0  # first trip stands 2 s
    trip = np.zeros((100, 1), int)
    trip[50:, 0] = 1  # reinserted at 5 s; second trip never slows
    r = run_metrics(make_run(v, trip, trip_t_end=[4.9, 9.9]), tjunction)
    assert r.trips_counted == 2
    assert r.wait_time_s == pytest.approx(1.0)
    assert r.stopped_share == pytest.approx(0.5)


@pytest.mark.parametrize("k", [0, 1, 3, 7])
def test_throughput_k_exits_in_60s(tjunction, k):
    run = constant_run(T=601, N=8)  # t = 0 .. 60 s
    ends = [10.0 + i for i in range(k)] + [np.nan] * (8 - k)
    r = run_metrics(make_run(run.v, run.trip, trip_t_end=ends), tjunction)
    assert r.window_s == pytest.approx(60.0)
    assert r.throughput_per_h == pytest.approx(60.0 * k)


def test_throughput_uses_stated_duration(tjunction):
    run = constant_run(T=600, N=2)  # samples 0 .. 59.9 s; the simulator states 60 s
    r = run_metrics(make_run(run.v, run.trip, meta={"duration": 60.0}), tjunction)
    assert r.throughput_per_h == pytest.approx(120.0)


def test_two_trips_through_one_zone_0_6s_apart_are_one_critical_pair(tjunction):
    run = constant_run(N=2)
    # Z1: trip 0 on E1-X2 (route 0) leaves at 3.0 s, trip 1 on E3-X2 (route 5) enters at 3.6 s
    passes = [(0, 0, 2.0, 3.0), (1, 0, 3.6, 4.5)]
    r = run_metrics(make_run(run.v, run.trip, trip_route=[0, 5], passes=passes), tjunction)
    assert (r.conflict_pairs, r.critical_pairs) == (1, 1)
    assert r.critical_pet_share == 1.0
    assert r.min_pet_s == pytest.approx(0.6)


def test_pet_pairs_need_conflicting_routes_and_one_zone(tjunction):
    run = constant_run(N=4)
    passes = [
        (0, 0, 2.0, 3.0),  # Z1, E1-X2
        (1, 0, 5.0, 6.0),  # Z1, E3-X2: conflicts with trip 0, PET 2 s (not critical)
        (2, 0, 3.2, 4.0),  # Z1, E1-X2 again: same route as trip 0, no conflict; PET 1.0 to trip 1 -> not critical
        (3, 1, 3.1, 3.5),  # Z2, E1-X3: not a route of Z2's pair -> no pair
    ]
    run = make_run(run.v, run.trip, trip_route=[0, 5, 0, 1], passes=passes)
    r = run_metrics(run, tjunction)
    # pairs in Z1: (0, 1) PET 2.0, (2, 1) PET 5.0 - 4.0 = 1.0
    assert (r.conflict_pairs, r.critical_pairs) == (2, 0)
    assert r.critical_pet_share == 0.0
    assert r.min_pet_s == pytest.approx(1.0)


def test_overlapping_occupation_is_critical_and_incomplete_passages_do_not_count(tjunction):
    run = constant_run(N=3)
    passes = [(0, 0, 2.0, 4.0), (1, 0, 3.0, 5.0), (2, 0, 6.0, np.nan)]
    r = run_metrics(make_run(run.v, run.trip, trip_route=[0, 5, 5], passes=passes), tjunction)
    assert (r.conflict_pairs, r.critical_pairs) == (1, 1)
    assert r.min_pet_s == pytest.approx(-1.0)


def test_no_pairs_gives_nan_share(tjunction):
    r = run_metrics(constant_run(), tjunction)
    assert r.conflict_pairs == 0 and np.isnan(r.critical_pet_share)


def test_collisions_by_kind_counted_once_per_pair(tjunction):
    run = constant_run(N=4)
    collisions = [
        (1.0, 0, 1, "cav_cav"),
        (1.1, 1, 0, "cav_cav"),  # the same contact one step later, reversed order
        (2.0, 2, 3, CollisionKind.CAV_HDV),
        (3.0, 0, 2, "cav_hdv"),
        (4.0, 1, 3, "hdv_hdv"),
    ]
    r = run_metrics(make_run(run.v, run.trip, collisions=collisions), tjunction)
    assert r.collisions_cav_cav == 1
    assert r.collisions_cav_hdv == 2
    assert r.collisions_hdv_hdv == 1
    assert r.collisions_other == 3


def test_every_cycle_time_field_is_marked_wall_clock():
    from coopcli.metrics import WALL_CLOCK_FIELDS, RunMetrics

    fields = set(RunMetrics.__dataclass_fields__)
    assert WALL_CLOCK_FIELDS <= fields and {f for f in fields if "cycle" in f} - {"n_cycles"} <= WALL_CLOCK_FIELDS


def test_planner_cycle_statistics(tjunction):
    run = constant_run()
    r = run_metrics(make_run(run.v, run.trip, cycle_ms=[10.0, 250.0, 30.0]), tjunction)
    assert r.max_cycle_ms == 250.0 and r.n_cycles == 3 and r.any_cycle_over_budget
    r = run_metrics(make_run(run.v, run.trip, cycle_ms=[10.0, 20.0]), tjunction)
    assert r.max_cycle_ms == 20.0 and r.mean_cycle_ms == pytest.approx(15.0) and not r.any_cycle_over_budget
    r = run_metrics(make_run(run.v, run.trip, cycle_ms=list(range(1, 101))), tjunction)  # 1 .. 100 ms
    assert r.p50_cycle_ms == pytest.approx(50.5) and r.p99_cycle_ms == pytest.approx(99.01)
    r = run_metrics(run, tjunction)
    assert r.n_cycles == 0 and r.max_cycle_ms == 0.0 and not r.any_cycle_over_budget
    assert np.isnan(r.p50_cycle_ms) and np.isnan(r.p99_cycle_ms)


def test_metrics_are_frozen(tjunction):
    r = run_metrics(constant_run(), tjunction)
    with pytest.raises(AttributeError):
        r.wait_time_s = 1.0  # type: ignore[misc]
    assert r.as_dict()["trips_counted"] == 2
    assert r.metrics_version == METRICS_VERSION
