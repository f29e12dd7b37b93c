"""Alignment with the map frame and route association, on the samples and on hand-made tracks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from coopcli.datasets.align import align, frame_offset
from coopcli.datasets.associate import associate, match_route
from coopcli.datasets.canonical import Recording, TrackFrame, make_tracks
from coopcli.datasets.detect import find_recordings
from coopcli.datasets.errors import DatasetAlignmentError
from coopcli.geometry.polyline import position_at
from coopcli.map.network import FrameKind, MapFrame
from coopcli.map.scenario_io import load_scenario
from tests.datasets.helpers import IND_SAMPLE, INTERACTION_SAMPLE, MAPS, OPENDD_OFFSET, OPENDD_SAMPLE


@pytest.fixture(scope="module")
def main_road():
    return load_scenario(MAPS / "main-road.json")


def route_track(route, s0: float, s1: float, n: int, lateral: float = 0.3, track_id: int = 1, cls: str = "car") -> dict:
    s = np.linspace(s0, s1, n)
    xy = position_at(route.centerline, route.s, s)
    h = np.interp(s, route.s, np.unwrap(route.heading))
    xy = xy + lateral * np.column_stack([-np.sin(h), np.cos(h)])
    return dict(recording_id=["r"] * n, track_id=np.full(n, track_id), t=np.arange(n) * 0.04, x=xy[:, 0], y=xy[:, 1],
                heading=h, v=np.full(n, 8.0), a=np.zeros(n), length=np.full(n, 4.5), width=np.full(n, 1.8), agent_class=[cls] * n)


def table(*parts: dict) -> pd.DataFrame:
    return make_tracks({k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in parts[0]})


@pytest.mark.parametrize(
    ("path", "map_name", "offset"),
    [(IND_SAMPLE, "main-road", (0.0, 0.0)), (OPENDD_SAMPLE, "roundabout-4", (-OPENDD_OFFSET[0], -OPENDD_OFFSET[1])), (INTERACTION_SAMPLE, "t-junction", (0.0, 0.0))],
)
def test_samples_associate(path, map_name, offset):
    scenario = load_scenario(MAPS / f"{map_name}.json")
    for ref in find_recordings(path):
        tracks, alignment = align(ref.read(), scenario, offset)
        assert alignment.on_map_share > 0.9
        out, summary = associate(tracks, scenario)
        assert summary.vehicles >= 6 and summary.vrus >= 2
        assert summary.associated_share >= 0.9
        assoc = out[out["route_id"].notna()]
        assert assoc["lateral"].abs().max() < 1.0  # the samples weave 0.15 m about the centerline
        # s increases along each associated track
        assert (assoc.groupby("track_id")["s"].diff().dropna() > -0.5).all()
        assert out.loc[out["agent_class"].isin(["pedestrian", "bicycle"]), "route_id"].isna().all()


def test_hand_made_track_gets_its_route(main_road):
    for rid in ("E1-X3", "E2-X4", "E4-X1"):
        r = main_road.route(rid)
        tracks = table(route_track(r, r.s_entry - 20, r.s_exit + 10, 300, lateral=0.4))
        out, summary = associate(tracks, main_road)
        assert summary.associated == 1 and set(out["route_id"]) == {rid}
        np.testing.assert_allclose(out["lateral"], 0.4, atol=0.05)
        np.testing.assert_allclose(out["s"], np.linspace(r.s_entry - 20, r.s_exit + 10, 300), atol=0.05)


def test_track_starting_inside_the_scene(main_road):
    r = main_road.route("E3-X1")
    mid = 0.5 * (r.s_entry + r.s_exit)
    route, lat, dh = match_route(main_road, *_xy_h(route_track(r, mid, r.s_exit + 15, 100)))
    assert route is not None and route.id == "E3-X1"


def _xy_h(part: dict) -> tuple[np.ndarray, np.ndarray]:
    return np.column_stack([part["x"], part["y"]]), np.asarray(part["heading"])


def test_off_route_and_wrong_way_unassociated_vrus_counted(main_road):
    r = main_road.route("E1-X3")
    off = route_track(r, r.s_entry - 10, r.s_exit, 200, lateral=4.0, track_id=1)
    wrong = route_track(r, r.s_entry - 10, r.s_exit, 200, lateral=0.0, track_id=2)
    wrong["x"], wrong["y"] = wrong["x"][::-1], wrong["y"][::-1]  # driving against the route, heading kept
    wrong["heading"] = np.asarray(wrong["heading"]) + np.pi
    ok = route_track(r, r.s_entry - 10, r.s_exit, 200, track_id=3)
    ped = route_track(r, r.s_entry, r.s_exit, 50, lateral=0.0, track_id=4, cls="pedestrian")
    bike = route_track(r, r.s_entry, r.s_exit, 50, lateral=0.0, track_id=5, cls="bicycle")
    trailer = route_track(r, r.s_entry, r.s_exit, 50, lateral=0.0, track_id=6, cls="other")
    out, s = associate(table(off, wrong, ok, ped, bike, trailer), main_road)
    assert (s.tracks, s.vehicles, s.vehicles_in_scene, s.associated, s.vrus, s.others) == (6, 3, 3, 1, 2, 1)
    assert out.groupby("track_id")["route_id"].first().isna().to_dict() == {1: True, 2: True, 3: False, 4: True, 5: True, 6: True}
    assert len(out) == 200 * 3 + 150  # nothing dropped


def test_misaligned_tracks_fail_clearly(main_road):
    r = main_road.route("E1-X3")
    tracks = table(route_track(r, 0, r.length, 200))
    rec = Recording("07", tracks, TrackFrame(FrameKind.LOCAL, utm_origin=(0.0, 0.0)), 25.0)
    align(rec, main_road)
    with pytest.raises(DatasetAlignmentError, match=r"do not lie on map 'main-road'.*--offset"):
        align(rec, main_road, (30.0, 0.0))
    shifted = Recording("07", tracks.assign(x=tracks["x"] + 1000.0), rec.frame, 25.0)
    with pytest.raises(DatasetAlignmentError, match=r"e.g. --offset -10\d\d,-?\d,?"):
        align(shifted, main_road)
    moved, alignment = align(shifted, main_road, (-1000.0, 0.0))
    assert alignment.offset == (-1000.0, 0.0) and alignment.on_map_share == 1.0


def test_frame_offsets():
    ind = TrackFrame(FrameKind.LOCAL, utm_origin=(300000.0, 5600000.0))
    utm_map = MapFrame(kind=FrameKind.UTM, utm_zone=32, offset=(-300000.0, -5600000.0))
    assert frame_offset(ind, utm_map) == (0.0, 0.0)  # map imported with --projection utm minus the origin
    assert frame_offset(ind, MapFrame(kind=FrameKind.UTM, utm_zone=32)) == (300000.0, 5600000.0)
    assert frame_offset(ind, MapFrame(offset=(1.0, 2.0))) == (1.0, 2.0)
    opendd = TrackFrame(FrameKind.UTM, utm_zone=32)
    assert frame_offset(opendd, MapFrame(kind=FrameKind.UTM, utm_zone=32, offset=(-5.0, -6.0))) == (-5.0, -6.0)
    assert frame_offset(opendd, MapFrame()) == (0.0, 0.0)
    with pytest.raises(DatasetAlignmentError, match="zone 33"):
        frame_offset(opendd, MapFrame(kind=FrameKind.UTM, utm_zone=33))


def test_ind_on_utm_map(main_road):
    """A levelX recording aligns with a map in UTM through the recording's UTM origin."""
    origin = (301000.0, 5630000.0)
    utm_map = dataclasses.replace(main_road, frame=MapFrame(kind=FrameKind.UTM, utm_zone=32, offset=(-origin[0], -origin[1])))
    r = main_road.route("E2-X4")
    rec = Recording("01", table(route_track(r, 0, r.length, 100)), TrackFrame(FrameKind.LOCAL, utm_origin=origin), 25.0)
    tracks, alignment = align(rec, utm_map)
    assert alignment.on_map_share == 1.0
    assert set(associate(tracks, utm_map)[0]["route_id"]) == {"E2-X4"}


@pytest.fixture(scope="module")
def two_lane(tmp_path_factory):
    """The generated two-lane roundabout, and the same scene with only the routes that keep to the
    outer ring lane (as Lanelet2 maps draw two-lane rings whose inner lane only lane changes reach)."""
    from coopcli.map.generate import GeneratedKind, write_map
    from coopcli.map.importer import import_map

    m = import_map(write_map(GeneratedKind.ROUNDABOUT_TWO_LANE, tmp_path_factory.mktemp("m") / "two.xodr"))

    def ring_distance(r) -> float:
        inside = (r.s >= r.s_entry) & (r.s <= r.s_exit)
        return float(np.min(np.linalg.norm(r.centerline[inside] - m.center, axis=1)))

    outer = tuple(r for r in m.routes if ring_distance(r) > 18.0)
    assert 0 < len(outer) < len(m.routes)
    return m, dataclasses.replace(m, routes=outer)


def test_vehicle_on_a_lane_no_route_uses_is_in_its_routes_corridor(two_lane):
    full, outer = two_lane
    inner = [r for r in full.routes if r not in outer.routes and r.entry_id == "E1" and r.exit_id == "X3"][0]
    out, summary = associate(table(route_track(inner, 60.0, inner.length - 30.0, 300, lateral=0.2)), outer)
    assert summary.associated == 1 and summary.unassociated == ()
    rid = out["route_id"].iat[0]
    assert outer.route(rid).entry_id == "E1" and outer.route(rid).exit_id == "X3"


def test_lane_change_between_parallel_routes(two_lane):
    full, outer = two_lane
    a = [r for r in full.routes if r.entry_id == "E1" and r.exit_id == "X4"]
    assert len(a) == 2
    first, second = route_track(a[0], 60.0, 110.0, 200), route_track(a[1], 115.0, a[1].length - 30.0, 200)
    track = {k: np.concatenate([np.asarray(first[k]), np.asarray(second[k])]) for k in first}
    track["t"] = np.arange(len(track["t"])) * 0.04
    for scenario in (full, outer):
        out, summary = associate(table(track), scenario)
        assert summary.associated == 1, scenario.name
        assert out["route_id"].iat[0] in {r.id for r in a} | {r.id for r in outer.routes if (r.entry_id, r.exit_id) == ("E1", "X4")}


def test_standing_and_u_turn_vehicles_are_counted_by_reason(main_road):
    r = main_road.route("E1-X3")
    parked = route_track(r, r.s_entry + 20.0, r.s_entry + 21.0, 100, lateral=6.0, track_id=1)  # beside the lane, still
    ahead = route_track(r, r.s_entry, r.s_entry + 30.0, 100, track_id=2)
    back = route_track(r, r.s_entry + 30.0, r.s_entry, 100, lateral=-4.0, track_id=2)
    back["heading"] = np.asarray(back["heading"]) + np.pi  # drives back the way it came: a U-turn
    u_turn = {k: np.concatenate([np.asarray(ahead[k]), np.asarray(back[k])]) for k in ahead}
    u_turn["t"] = np.arange(200) * 0.04
    passing = route_track(r, 0.0, r.length, 300, track_id=3)
    out, summary = associate(table(parked, u_turn, passing), main_road)
    assert summary.vehicles_in_scene == 3 and summary.associated == 2
    assert dict(summary.unassociated) == {"standing": 1}
    assert summary.passing == 2 and summary.associated_share == 1.0
    # the U-turn keeps an E1 route up to where it turned back; the way back has none
    turn = out[out["track_id"] == 2]
    assert turn["route_id"].iloc[:100].notna().all() and turn["route_id"].iloc[100:].isna().all()
    assert main_road.route(turn["route_id"].iat[0]).entry_id == "E1"
