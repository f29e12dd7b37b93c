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
