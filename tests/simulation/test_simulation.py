"""Simulator invariants and small behavioural scenes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.planning import planners as planners_mod
from coopcli.planning.problem import Constraints, Plan, Planner
from coopcli.simulation.config import SimConfig
from coopcli.simulation.io import PlanLog, read_plan_log, save_tracks, write_plan_log
from coopcli.simulation.run import CollisionKind
from coopcli.simulation.scenario_sampling import first_stop, sample_scenario
from coopcli.simulation.simulate import route_exits, scene_index, simulate_run
from tests.conftest import REPO
from tests.simulation.same_runs import MEASURED, run_differences

MAPS = {name: load_scenario(REPO / "maps" / f"{name}.json")
        for name in ("main-road", "right-before-left", "roundabout-4", "t-junction", "narrowing")}
SHORT = SimConfig(duration=20.0)


@pytest.mark.parametrize("planner", ["none", "nc", "fifo"])
@pytest.mark.parametrize("share", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("name", ["main-road", "right-before-left", "roundabout-4"])
def test_no_cav_cav_collision(name, planner, share):
    cfg = SHORT if planner != "fifo" else SimConfig(duration=10.0)
    run = simulate_run(MAPS[name], planner, share, seed=1, config=cfg)
    assert CollisionKind.CAV_CAV.value not in list(run.coll_kind)
    assert run.tmin_violations == 0
    assert int(run.slot_is_cav.sum()) == round(share * 10)
    assert len(run.cycle_ms) == 5 * cfg.duration and np.all(run.cycle_ms > 0)  # run time recorded
    assert run.meta["hdv_model"]["name"] != run.meta["prediction_model"]["name"]
    assert run.meta["hdv_model"]["hash"] and run.meta["prediction_model"]["hash"]


@pytest.mark.parametrize("name", ["t-junction", "narrowing"])
def test_no_cav_cav_collision_other_maps(name):
    for planner in ("none", "nc"):
        run = simulate_run(MAPS[name], planner, 1.0, seed=2, config=SHORT)
        assert CollisionKind.CAV_CAV.value not in list(run.coll_kind)


def test_same_seed_same_run():
    a = simulate_run(MAPS["main-road"], "fifo", 0.6, seed=4, config=SimConfig(duration=6.0))
    b = simulate_run(MAPS["main-road"], "fifo", 0.6, seed=4, config=SimConfig(duration=6.0))
    for f in dataclasses.fields(a):
        if f.name in ("cycle_ms", "cycle_overrun"):  # measured wall time: the one thing that differs
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name
        else:
            assert x == y, f.name


def test_cav_draw_nested_and_traffic_common():
    m = MAPS["roundabout-4"]
    idx = scene_index(m)
    sc = sample_scenario(idx, route_exits(m), seed=11)
    masks = [sc.cav_mask(x / 10) for x in range(11)]
    for lo, hi in zip(masks, masks[1:]):
        assert np.all(hi[lo]) and hi.sum() == lo.sum() + 1
    again = sample_scenario(idx, route_exits(m), seed=11)
    assert np.array_equal(sc.route, again.route) and np.array_equal(sc.s, again.s)
    a = simulate_run(m, "none", 0.4, seed=11, config=SimConfig(duration=0.2))
    b = simulate_run(m, "nc", 0.6, seed=11, config=SimConfig(duration=0.2))
    assert np.array_equal(a.route[0], b.route[0]) and np.array_equal(a.s[0], b.s[0])
    assert np.all(b.slot_is_cav[a.slot_is_cav])


def test_spawns_are_safe():
    for name, m in MAPS.items():
        run = simulate_run(m, "none", 0.0, seed=5, config=SimConfig(duration=0.1))
        assert len(run.coll_t) == 0, name


def test_reinsertion_before_first_zone_and_slow():
    m = MAPS["t-junction"]
    idx = scene_index(m)
    run = simulate_run(m, "none", 0.5, seed=3, config=SimConfig(duration=30.0))
    later = np.nonzero(run.trip_t_start > 0)[0]
    assert len(later) > 0
    stop0 = first_stop(idx)
    for k in later:
        step = int(np.argmax(run.trip == k) // run.trip.shape[1])
        slot = run.trip_slot[k]
        front = run.s[step, slot] + 0.5 * run.length[slot]
        assert front <= stop0[run.trip_route[k]] - 45.0 + 1e-6
        assert run.v[step, slot] <= 30 / 3.6 + 1e-9
        assert run.trip_route[k] == run.trip_route[run.trip_slot == slot][0]  # same entry (same route)


class _HoldPlanner(Planner):
    """Gives every CAV a t_min at its first stop line far in the future (for the behaviour test)."""

    name = "hold"
    T_MIN = 9.0

    def _plan(self, problem):
        idx, st = problem.index, problem.state
        cav = np.nonzero(st.is_cav & st.valid)[0]
        zone = np.array([idx.rz_zone[st.route[i], 0] for i in cav], dtype=np.intp)
        s_line = np.array([idx.rz_stop[st.route[i], 0] for i in cav])
        # only CAVs still able to stop comfortably get the constraint
        front = st.s[cav] + 0.5 * st.length[cav]
        ok = s_line - front > st.v[cav] ** 2 / (2 * 3.0) + 0.2 * st.v[cav] + 0.5
        cav, zone, s_line = cav[ok], zone[ok], s_line[ok]
        c = Constraints(vehicle=cav, zone=zone, partner=cav, s=s_line, t_min=np.full(len(cav), self.T_MIN),
                        t_max=np.full(len(cav), np.inf))
        return dataclasses.replace(Plan.empty(st.n), constraints=c)


def test_cav_waits_for_t_min(monkeypatch):
    monkeypatch.setitem(planners_mod.PLANNERS, "hold", _HoldPlanner)
    m = MAPS["narrowing"]
    log = PlanLog()
    run = simulate_run(m, "hold", 1.0, seed=2, config=SimConfig(duration=14.0), on_cycle=log.append)
    assert run.tmin_violations == 0 and run.n_aborts == 0
    held = {(mv["trip"]) for mv in log.records[0]["maneuvers"] if mv["constraints"]}
    assert held
    for k in held:
        rows = np.nonzero(run.pass_trip == k)[0]
        t_in = np.nanmin(run.pass_t_enter[rows]) if np.isfinite(run.pass_t_enter[rows]).any() else np.inf
        assert t_in >= _HoldPlanner.T_MIN - 1e-6


def test_plan_log_and_tracks(tmp_path):
    log = PlanLog()
    run = simulate_run(MAPS["main-road"], "fifo", 1.0, seed=1, config=SimConfig(duration=4.0), on_cycle=log.append)
    assert len(log.records) == len(run.cycle_ms)
    p = write_plan_log(tmp_path / "plans.jsonl", log.records)
    back = read_plan_log(p)
    assert back == json.loads(json.dumps(log.records))
    assert {"t", "maneuvers"} <= set(back[0]) and {"cav", "constraints", "nc"} <= set(back[0]["maneuvers"][0])
    out = save_tracks(run, tmp_path / "tracks.parquet")
    df = pd.read_parquet(out)
    assert list(df.columns) == ["recording_id", "track_id", "t", "x", "y", "heading", "v", "a", "length",
                                "width", "agent_class"]
    assert len(df) == int((run.trip >= 0).sum())


def test_config_checks():
    with pytest.raises(ValueError):
        SimConfig(planner_period=0.15)
    with pytest.raises(ValueError):
        simulate_run(MAPS["narrowing"], "none", 1.5, seed=0, config=SimConfig(duration=0.2))


def _same_run(a, b) -> bool:
    return run_differences(a, b, skip=(*MEASURED, "meta")) == []


@pytest.mark.parametrize("name,planner,share", [("right-before-left", "none", 1.0), ("t-junction", "fifo", 0.4),
                                                ("roundabout-4", "nc", 0.6)])
def test_compiled_step_equals_numpy_reference(name, planner, share):
    from coopcli.map.scenario_io import load_scenario

    m = load_scenario(REPO / "maps" / f"{name}.json")
    cfg = SimConfig(duration=15.0)
    a = simulate_run(m, planner, share, 1, cfg)
    b = simulate_run(m, planner, share, 1, cfg, reference=True)
    assert _same_run(a, b)


@pytest.mark.parametrize("seed", [2, 3])
def test_right_before_left_all_cavs_without_planner_does_not_deadlock(seed):
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.simulate import scene_index

    m = load_scenario(REPO / "maps" / "right-before-left.json")
    r = simulate_run(m, "none", 1.0, seed, SimConfig())
    idx = scene_index(m)
    entries = idx.entry[r.route[0]]
    done = np.isfinite(r.trip_t_end)
    for e in np.unique(entries):
        assert np.sum(done & (idx.entry[r.trip_route] == e)) > 0, f"entry {e} starved"
    assert len(r.coll_t) == 0 and r.n_deadlocks > 0


def test_the_deadlock_breaker_never_releases_a_vehicle_into_one_that_cannot_stop():
    # main-road, seed 3, 5 vehicles, heur: a CAV stood at its line waiting for a CAV that approached at
    # 12 m/s and was about to yield; the breaker released the standing one and the other, 9 m before
    # its line, could not stop: a CAV-CAV collision at 70, 80 and 90 % CAVs
    cfg = SimConfig(duration=60.0, n_vehicles=5)
    for share in (0.7, 0.8):
        run = simulate_run(MAPS["main-road"], "heur", share, 3, cfg)
        assert len(run.coll_t) == 0 and run.n_deadlocks > 0


def test_dense_sampling_falls_back_to_standing_queues():
    from coopcli.simulation.scenario_sampling import gap_ok, sample_scenario
    from coopcli.simulation.simulate import route_exits, scene_index

    m = load_scenario(REPO / "maps" / "narrowing.json")
    idx = scene_index(m)
    sc = sample_scenario(idx, route_exits(m), 0, 14)  # 14 cars do not fit moving: the fallback places them
    hl = 0.5 * sc.length
    for k in range(sc.n):
        o = np.arange(sc.n) != k
        assert gap_ok(idx, int(sc.route[k]), sc.s[k], sc.v[k], hl[k], sc.route[o], sc.s[o], sc.v[o], hl[o], headway=0.0)


def test_short_approaches_reinsert_and_complete_trips():
    """inD bendplatz is drawn only ~30 m before its zones and its routes end at the exit border:
    vehicles must still be reinserted (at the route start, slow enough to stop before the zone),
    and every trip that left the scene must count as completed and, inserted inside the scene, as entered."""
    m = load_scenario(REPO / "maps" / "real" / "ind" / "bendplatz.json")
    idx = scene_index(m)
    stop0 = first_stop(idx)
    assert np.all(stop0 - 45.0 < 2 * 2.25)  # no route has room for the 45 m rule
    run = simulate_run(m, "none", 0.0, seed=0, config=SimConfig(duration=30.0))
    later = np.nonzero(run.trip_t_start > 0)[0]
    assert len(later) >= 10
    for k in later:
        step = int(np.argmax(run.trip == k) // run.trip.shape[1])
        slot = run.trip_slot[k]
        front = run.s[step, slot] + 0.5 * run.length[slot]
        room = stop0[run.trip_route[k]] - front - 5.0
        assert room >= 0 and run.v[step, slot] <= np.sqrt(2 * 2.0 * room) + 1e-9
        if run.s[step, slot] >= m.routes[run.trip_route[k]].s_entry:
            assert run.trip_entered_scene[k]
    # a slot's every trip but its last has ended (left past the exit border)
    for slot in range(run.trip.shape[1]):
        ks = np.nonzero(run.trip_slot == slot)[0]
        assert np.all(np.isfinite(run.trip_t_end[ks[:-1]]))


class _SeenRoutes(Planner):
    """Records the HDVs' candidate routes the edge server sees (plans nothing)."""

    name = "seen"
    seen: list = []

    def _plan(self, problem):
        st = problem.state
        _SeenRoutes.seen.append((st.candidate_routes[st.valid & ~st.is_cav], st.route[st.valid & ~st.is_cav]))
        return Plan.empty(st.n)


@pytest.mark.parametrize("known", [False, True])
def test_the_edge_server_sees_hdv_routes_only_in_the_diagnostic_mode(monkeypatch, known):
    monkeypatch.setitem(planners_mod.PLANNERS, "seen", _SeenRoutes)
    _SeenRoutes.seen = []
    simulate_run(MAPS["t-junction"], "seen", 0.4, seed=1, config=SimConfig(duration=2.0, hdv_routes_known=known))
    cand, route = np.concatenate([c for c, _ in _SeenRoutes.seen]), np.concatenate([r for _, r in _SeenRoutes.seen])
    own = np.eye(cand.shape[1], dtype=bool)[route]
    assert np.array_equal(cand, own) == known  # default: every route of the HDV's entry
