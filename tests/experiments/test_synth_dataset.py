"""Synthetic recordings: written in each layout, read back by the importers, associated."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from coopcli.datasets.importer import import_dataset
from coopcli.experiments import synth_dataset
from coopcli.experiments.synth_dataset import OPENDD_OFFSET, SynthParams, longest_stand, synth_recording, write_synth_dataset
from coopcli.map.scenario_io import load_scenario
from tests.prediction.scenes import MAPS

TINY = SynthParams(minutes=0.5, recording_minutes=0.25, seed=3)


@pytest.mark.parametrize("fmt, name", [("ind", "main-road"), ("opendd", "roundabout-4"), ("interaction", "t-junction")])
def test_written_layout_imports_and_associates(tmp_path, fmt, name):
    m = load_scenario(MAPS / f"{name}.json")
    recs = write_synth_dataset(m, fmt, tmp_path / "rec", TINY)
    assert len(recs) == 2
    meta = json.loads((tmp_path / "rec" / "synth.json").read_text())
    assert meta["synthetic"] is True and len(meta["recordings"]) == 2
    for rec in meta["recordings"]:
        assert TINY.min_vehicles <= rec["demand"] <= TINY.max_vehicles and rec["tries"] >= 1
        assert rec["longest_stand_s"] <= TINY.max_stand or not rec["stall_free"]
    offset = (-OPENDD_OFFSET[0], -OPENDD_OFFSET[1]) if fmt == "opendd" else (0.0, 0.0)
    tracks, reports = import_dataset(tmp_path / "rec", m, offset=offset)
    assert len(reports) == 2
    entered = sum(r.summary.vehicles_in_scene for r in reports)
    assocd = sum(r.summary.associated for r in reports)
    assert entered > 5 and assocd >= 0.95 * entered
    assert (tracks["agent_class"] == "pedestrian").any()


def test_noise_border_and_frame_grid():
    m = load_scenario(MAPS / "main-road.json")
    r = synth_recording(m, 0, "ind", TINY)
    t = r.tracks
    assert np.allclose(t["t"] * 25.0, np.round(t["t"] * 25.0))
    d = np.hypot(t["x"] - m.center[0], t["y"] - m.center[1])
    view = synth_dataset.view_radius(m, TINY)
    assert d.max() <= view + 1e-9
    # the view shows every approach approach_view (60 m) before its first stop line (main-road: 7 m from the centre)
    assert view == pytest.approx(7.2 + TINY.approach_view, abs=0.2) and view > m.radius + TINY.border_margin
    # reinserted vehicles appear at the border, not inside the view: every car track that starts
    # after the recording's first second starts near the border
    car = t[t["agent_class"] == "car"].sort_values("t")
    first = car.groupby("track_id").first()
    later = first[first["t"] > 1.0]
    assert len(later) >= 1
    d0 = np.hypot(later["x"] - m.center[0], later["y"] - m.center[1])
    assert (d0 > view - 3.0).all()
    # the same seed gives the same recording; noise is present (positions off the lane centre)
    r2 = synth_recording(m, 0, "ind", TINY)
    assert t.equals(r2.tracks)
    jitter = np.diff(car.groupby("track_id")["x"].diff().dropna().to_numpy())
    assert 0.1 < np.std(jitter) < 1.0  # ~0.2 m white noise -> second differences ~0.5 m


def _run(v: np.ndarray, trip: np.ndarray, dt: float = 0.1) -> SimpleNamespace:
    return SimpleNamespace(t=np.arange(len(v)) * dt, v=v, trip=trip)


def test_longest_stand_counts_one_trip_of_one_slot():
    v = np.full((100, 2), 10.0)
    trip = np.tile([0, 1], (100, 1))
    v[10:41, 0] = 0.0  # slot 0 stands 30 steps = 3.0 s
    v[50:100, 1] = 0.0  # slot 1 stands from step 50, but its trip changes at step 70
    trip[70:, 1] = 2
    assert longest_stand(_run(v, trip)) == pytest.approx(3.0)
    trip[70:, 1] = 1  # the same trip: 49 steps standing
    assert longest_stand(_run(v, trip)) == pytest.approx(4.9)
    trip[:, 1] = -1  # an empty slot never stands
    assert longest_stand(_run(v, trip)) == pytest.approx(3.0)


def test_partial_stall_is_replaced_by_the_next_seed(monkeypatch):
    m = load_scenario(MAPS / "t-junction.json")
    stands = iter([100.0, 60.0, 2.0])
    monkeypatch.setattr(synth_dataset, "longest_stand", lambda run: next(stands))
    r = synth_recording(m, 1, "interaction", TINY)
    assert r.tries == 3 and r.stall_free and r.longest_stand == 2.0
    assert r.seed == TINY.seed * 100_000 + 100 * 1 + 2
    assert TINY.min_vehicles <= r.demand <= TINY.max_vehicles


def test_no_stall_free_try_keeps_the_shortest_stand(monkeypatch):
    m = load_scenario(MAPS / "t-junction.json")
    stands = iter([90.0, 50.0, *([70.0] * (synth_dataset.MAX_TRIES - 2))])
    monkeypatch.setattr(synth_dataset, "longest_stand", lambda run: next(stands))
    r = synth_recording(m, 0, "interaction", TINY)
    assert not r.stall_free and r.tries == synth_dataset.MAX_TRIES
    assert r.longest_stand == 50.0 and r.seed == TINY.seed * 100_000 + 1


def test_demand_is_drawn_per_recording():
    m = load_scenario(MAPS / "t-junction.json")
    p = SynthParams(minutes=0.1, recording_minutes=0.1, min_vehicles=2, max_vehicles=9, seed=4)
    demands = {synth_recording(m, k, "interaction", p).demand for k in range(6)}
    assert demands <= set(range(2, 10)) and len(demands) > 1
    fixed = SynthParams(minutes=0.1, recording_minutes=0.1, min_vehicles=4, max_vehicles=4)
    assert synth_recording(m, 0, "interaction", fixed).demand == 4
    with pytest.raises(ValueError, match="min <= max"):
        SynthParams(min_vehicles=5, max_vehicles=3)


@pytest.mark.parametrize("bad", ["abc", "3-x", "5-2", "0"])
def test_cli_rejects_bad_vehicles(tmp_path, bad):
    res = subprocess.run([sys.executable, "-m", "coopcli.cli.main", "synth-dataset", "--map", str(MAPS / "t-junction.json"),
                          "--vehicles", bad, "-o", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1 and lines[0].startswith("coop: error: "), res.stderr
    assert not (tmp_path / "o").exists()


def test_drivers_change_lanes_on_a_two_lane_ring_and_stay_associated(tmp_path):
    import dataclasses

    from coopcli.datasets.associate import associate
    from coopcli.geometry.polyline import project
    from coopcli.map.generate import GeneratedKind, write_map
    from coopcli.map.importer import import_map

    m = import_map(write_map(GeneratedKind.ROUNDABOUT_TWO_LANE, tmp_path / "two.xodr"))
    parallel = synth_dataset.parallel_routes(m)
    assert len(parallel) >= len(m.routes) // 2  # inner and outer ring lane between the same arms
    params = SynthParams(minutes=2.0, recording_minutes=2.0, seed=1)
    rec = synth_recording(m, 0, "interaction", params)
    off = dataclasses.replace(params, lane_change_share=0.0)
    still = synth_recording(m, 0, "interaction", off)
    cars = rec.tracks[rec.tracks["agent_class"] == "car"]
    # the same traffic, but some recorded paths moved by about a ring lane (4 m) for a stretch
    shift = np.hypot(cars["x"].to_numpy() - still.tracks.loc[cars.index, "x"].to_numpy(),
                     cars["y"].to_numpy() - still.tracks.loc[cars.index, "y"].to_numpy())
    moved = cars.loc[shift > 3.0, "track_id"].unique()
    assert len(moved) >= 3
    # association: every vehicle, also on the scene whose routes keep to the outer lane
    outer = dataclasses.replace(m, routes=tuple(r for r in m.routes
                                                if np.min(np.linalg.norm(r.centerline[(r.s >= r.s_entry) & (r.s <= r.s_exit)]
                                                                         - m.center, axis=1)) > 18.0))  # fmt: skip
    for scenario in (m, outer):
        out, summary = associate(rec.tracks, scenario)
        assert summary.associated_share >= 0.98, (scenario is outer, summary)
        # a vehicle that changed lanes is on a route between its own entry and exit: where it is first
        # and last seen lies on that route or on a route parallel to it (same entry and exit)
        for tid in moved:
            track = out[out["track_id"] == tid]
            r = scenario.route(track["route_id"].iat[0])
            corridor = [q for q in m.routes if (q.entry_id, q.exit_id) == (r.entry_id, r.exit_id)]
            ends = track[["x", "y"]].to_numpy()[[0, -1]]
            lat = np.min([np.abs(project(q.centerline, q.s, ends)[1]) for q in corridor], axis=0)
            assert np.all(lat < 2.0), (tid, r.id, lat)
