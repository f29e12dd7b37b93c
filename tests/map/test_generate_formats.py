"""Every generated kind, written as OpenDRIVE and as Lanelet2 (short two-node lanelets, right_of_way
and traffic_sign elements, one_way tags), imports to the same scene: kind, entries, routes, zones,
and who goes first in every conflicting pair of every zone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopcli.geometry.polyline import project
from coopcli.map.generate import GeneratedKind, GenerateParams, write_map
from coopcli.map.importer import ImportOptions, import_map
from coopcli.map.scenario import ScenarioMap, SceneKind

EXPECTED_KIND = {
    GeneratedKind.MAIN_ROAD: SceneKind.MAIN_ROAD,
    GeneratedKind.T_JUNCTION: SceneKind.MAIN_ROAD,
    GeneratedKind.RIGHT_BEFORE_LEFT: SceneKind.RIGHT_BEFORE_LEFT,
    GeneratedKind.NARROWING: SceneKind.NARROWING,
}


def _route_map(a: ScenarioMap, b: ScenarioMap) -> dict[str, str]:
    """Route id in b -> the route of a between the same gates nearest to it (parallel routes, e.g. the
    inner and outer ring lane, are numbered by lane ids, which differ between the formats)."""

    def dist(rb, ra) -> float:
        inside = (rb.s >= rb.s_entry) & (rb.s <= rb.s_exit)
        return float(np.mean(np.abs(project(ra.centerline, ra.s, rb.centerline[inside])[1])))

    out = {}
    for rb in b.routes:
        same = [ra for ra in a.routes if (ra.entry_id, ra.exit_id) == (rb.entry_id, rb.exit_id)]
        out[rb.id] = min(same, key=lambda ra: dist(rb, ra)).id
    return out


@pytest.mark.parametrize("kind", list(GeneratedKind), ids=lambda k: k.value)
def test_both_formats_give_the_same_scene(kind: GeneratedKind, tmp_path: Path) -> None:
    p = GenerateParams()
    a = import_map(write_map(kind, tmp_path / f"{kind.value}.xodr"))
    b = import_map(write_map(kind, tmp_path / f"{kind.value}.osm", fmt="lanelet2"), ImportOptions(origin=(p.origin_lat, p.origin_lon)))
    assert a.kind == b.kind == EXPECTED_KIND.get(kind, SceneKind.ROUNDABOUT)
    assert [g.id for g in a.entries] == [g.id for g in b.entries]
    assert len(a.routes) == len(b.routes) and len(a.conflict_zones) == len(b.conflict_zones)
    assert a.major_entries == b.major_entries
    m = _route_map(a, b)
    assert sorted(m.values()) == sorted(r.id for r in a.routes)  # one to one
    centre = {z.id: z.polygon.mean(axis=0) for z in a.conflict_zones}
    zones_a = {z.id: z for z in a.conflict_zones}
    for zb in b.conflict_zones:
        za = zones_a[min(centre, key=lambda k: float(np.linalg.norm(centre[k] - zb.polygon.mean(axis=0))))]
        assert za.kind == zb.kind
        first_a = {frozenset((q.high, q.low)): q.high for q in za.priority}
        first_b = {frozenset((m[q.high], m[q.low])): m[q.high] for q in zb.priority}
        assert first_a == first_b, f"{kind.value}: zone {zb.id} (OpenDRIVE {za.id})"


@pytest.mark.parametrize("lanes", [1, 2, 3])
def test_rings_of_one_to_three_lanes_are_one_roundabout_in_both_formats(lanes: int, tmp_path: Path) -> None:
    from coopcli.map.generate.lanelet2 import to_lanelet2
    from coopcli.map.generate.roundabout import build_roundabout
    from coopcli.map.generate.xodr import to_xodr
    from coopcli.map.lanelet2_reader import read_lanelet2
    from coopcli.map.opendrive import read_opendrive
    from coopcli.map.roundabout import find_rings

    p = GenerateParams()
    scene = build_roundabout(f"ring{lanes}", 4, p, lanes=lanes)
    xodr = tmp_path / "r.xodr"
    xodr.write_text(to_xodr(scene, p), encoding="utf-8")
    net_x = read_opendrive(xodr)
    osm = tmp_path / "r.osm"
    osm.write_text(to_lanelet2(scene, net_x, p), encoding="utf-8")
    net_l = read_lanelet2(osm, origin=(p.origin_lat, p.origin_lon))
    for net in (net_x, net_l):
        rings = find_rings(net)
        assert len(rings) == 1, net.source_format
        ring = rings[0]
        assert np.linalg.norm(ring.center) < 1.0
        # each ring lane circulates: a lane on every lane centre radius is in the ring
        mean_r = [float(np.mean(np.linalg.norm(net.lanes[k].centerline, axis=1))) for k in ring.circulating]
        for m in range(lanes):
            centre = p.two_lane_inner_radius + (m + 0.5) * p.ring_lane_width if lanes > 1 else p.roundabout_radius
            assert min(abs(r - centre) for r in mean_r) < 0.3, (net.source_format, m)
    ring_roads = {r.id for r in scene.roads if r.role == "ring" and r.junction == "-1"}
    assert {k for k, lane in net_x.lanes.items() if lane.road_id in ring_roads} <= find_rings(net_x)[0].circulating
