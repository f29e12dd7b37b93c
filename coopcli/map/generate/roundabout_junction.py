"""A four-arm roundabout with a T-junction nearby, as drone sites often have (two junctions in one map).

The roundabout is the one-lane `roundabout-4`; its east arm is a link road to the west arm of a
`t-junction` (main road east-west, side road from the south) whose centre lies
`nearby_junction_distance` east of the roundabout's. The two roads meet start to start (opposite
directions), so their lanes link -1 <-> +1. The T-junction's records get ids offset by `ID_OFFSET`
(roads, signals) and junction id `T_JUNCTION_ID`, so no id is used twice.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .geometry import Pose, Segment, chain
from .intersection import build_intersection
from .params import GenerateParams
from .roundabout import build_roundabout
from .scene import Connection, JunctionSpec, LaneSection, LaneSpec, Poly3, Road, RoadLink, Scene

ID_OFFSET = 2000  # added to the T-junction's road and signal ids
T_JUNCTION_ID = "3000"


def _rid(road_id: str) -> str:
    return str(int(road_id) + ID_OFFSET)


def _link(link: RoadLink | None) -> RoadLink | None:
    if link is None:
        return None
    target = T_JUNCTION_ID if link.element_type == "junction" else _rid(link.element_id)
    return replace(link, element_id=target)


def _moved(scene: Scene, dx: float) -> Scene:
    """`scene` shifted by dx [m] along x, with renumbered ids."""
    roads = []
    for r in scene.roads:
        geometry = tuple(Segment(Pose(g.start.x + dx, g.start.y, g.start.heading), g.length, g.curvature) for g in r.geometry)
        roads.append(replace(
            r, id=_rid(r.id), geometry=geometry, predecessor=_link(r.predecessor), successor=_link(r.successor),
            junction=T_JUNCTION_ID if r.junction != "-1" else "-1",
            signals=tuple(replace(s, id=_rid(s.id)) for s in r.signals),
        ))  # fmt: skip
    junctions = tuple(
        JunctionSpec(
            T_JUNCTION_ID, j.name,
            tuple(Connection(c.id, _rid(c.incoming), _rid(c.connecting), c.contact_point, c.lane_links) for c in j.connections),
            tuple((_rid(h), _rid(lo)) for h, lo in j.priorities),
        )
        for j in scene.junctions
    )  # fmt: skip
    return Scene(scene.name, tuple(roads), junctions)


def _linked_two_lane(road: Road, other: Road) -> Road:
    """`road` with its start linked to `other`'s start: lane -1 <-> +1 and +1 <-> -1."""
    w = (Poly3(0.0, road.sections[0].lanes[0].widths[0].a),)
    section = LaneSection(0.0, (LaneSpec(1, w, predecessors=(-1,)), LaneSpec(-1, w, predecessors=(1,))))
    return replace(road, sections=(section,), predecessor=RoadLink("road", other.id, "start"))


def build_roundabout_junction(name: str, params: GenerateParams) -> Scene:
    ring = build_roundabout(name, 4, params)
    tee = _moved(build_intersection(name, params, t_junction=True, priority=True), params.nearby_junction_distance)
    x0 = params.nearby_junction_distance - params.arm_length  # where the link road meets the T-junction's west arm
    roads = {r.id: r for r in ring.roads}
    east = roads["1"]
    east = replace(east, geometry=chain(Pose(x0, 0.0, math.pi), [(x0 - params.roundabout_entry_distance, 0.0)]))
    tee_roads = list(tee.roads)
    west_i = next(i for i, r in enumerate(tee_roads) if r.name == "arm_west")
    west = tee_roads[west_i]
    roads["1"] = _linked_two_lane(east, west)
    tee_roads[west_i] = _linked_two_lane(west, east)
    return Scene(name, (*roads.values(), *tee_roads), (*ring.junctions, *tee.junctions))
