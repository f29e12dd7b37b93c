"""Read an OpenDRIVE file into a `RoadNetwork`: runs the passes in order.

xml (safe parse) -> geometry + lanes (per road) -> connectivity (successors, junctions,
priorities) -> signals (signs, traffic lights) -> header geoReference (map frame). Lane ids are
`"{road_id}/{section_index}/{lane_id}"`, with a `"~"` suffix for the reversed twin of a
bidirectional lane. Every failure is a `MapFormatError` naming the file (a file without roads: a
`MapContentError`).
"""

from __future__ import annotations

import logging
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from coopcli.errors import MapContentError, MapFormatError
from coopcli.map.network import FrameKind, Junction, Lane, MapFrame, RoadNetwork

from .connectivity import DirLane, directions, lane_successors, priority_rules
from .lanes import RoadRecord, lane_geometry, parse_road, speed_limit
from .signals import lane_signs, lane_traffic_lights
from .xml import parse_xml

log = logging.getLogger(__name__)

_SNIFF_BYTES = 1024
_SNIFF = re.compile(rb"<([A-Za-z_][\w.-]*:)?OpenDRIVE[\s>/]")


def looks_like_opendrive(head: bytes) -> bool:
    """True if the first KB of a file contains an `<OpenDRIVE` root tag."""
    return _SNIFF.search(head[:_SNIFF_BYTES]) is not None


def _lane_id(road: RoadRecord, key: DirLane) -> str:
    rid, k, lid, d = key
    lane = road.sections[k].lanes[lid]
    base = f"{rid}/{k}/{lid}"
    return base if (d > 0) == lane.along else base + "~"


def parse_geo_reference(text: str | None, offset: tuple[float, float]) -> MapFrame:
    """MapFrame from a `<geoReference>` PROJ string (kept as text if pyproj cannot parse it).

    A `+geoidgrids=...` that is not installed is dropped and the string retried without it.
    origin_lat/origin_lon come from `+lat_0`/`+lon_0` whenever present.
    """
    if text is None or not text.strip():
        return MapFrame(kind=FrameKind.LOCAL, offset=offset)
    proj = " ".join(text.split())

    def param(name: str) -> float | None:
        m = re.search(rf"\+{name}=([-+0-9.eE]+)", proj)
        try:
            return float(m.group(1)) if m else None
        except ValueError:
            return None

    from pyproj import CRS
    from pyproj.exceptions import CRSError

    chosen = proj
    for candidate in (proj, re.sub(r"\s*\+geoidgrids=\S+", "", proj)):
        try:
            CRS.from_proj4(candidate)
        except CRSError:
            continue
        chosen = candidate
        break
    return MapFrame(kind=FrameKind.LOCAL, proj=chosen, origin_lat=param("lat_0"), origin_lon=param("lon_0"), offset=offset)


def _read(path: Path, offset: tuple[float, float]) -> RoadNetwork:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MapFormatError(f"cannot read file: {exc.strerror or exc}") from None
    root = parse_xml(data)
    roads: dict[str, RoadRecord] = {}
    for i, el in enumerate(root.findall("road")):
        road = parse_road(el, i)
        if road.id in roads:
            raise MapFormatError(f"duplicate road id {road.id!r}", where=f"road #{i}")
        roads[road.id] = road
    if not roads:
        raise MapContentError("the file has no roads (no <road> records): nothing to import")
    junction_els: list[ET.Element] = root.findall("junction")
    successors, stats = lane_successors(roads, junction_els)
    signs = lane_signs(roads)
    lights = lane_traffic_lights(roads, root)

    lanes: dict[str, Lane] = {}
    lanes_of_road: dict[str, list[str]] = {}
    ids: dict[DirLane, str] = {}
    pieces = []
    for road in roads.values():
        for sec in road.sections:
            if not sec.kept:
                continue
            geo = lane_geometry(road, sec, offset)
            for lid, g in geo.items():
                lane = sec.lanes[lid]
                for d in directions(lane):
                    key = (road.id, sec.index, lid, d)
                    ids[key] = _lane_id(road, key)
                    pieces.append((road, sec, lane, key, g))
    for road, sec, lane, key, g in pieces:
        d = key[3]
        twin = (*key[:3], -d)
        lid = ids[key]
        lanes[lid] = Lane(
            id=lid,
            centerline=g.center if d > 0 else g.center[::-1],
            width=g.width if d > 0 else g.width[::-1],
            speed_limit=speed_limit(road, sec, lane),
            successors=tuple(sorted(ids[s] for s in successors.get(key, ()) if s in ids)),
            road_id=road.id,
            junction_id=road.junction,
            opposite_of=ids.get(twin),
            sign=signs.get(key),
        )
        lanes_of_road.setdefault(road.id, []).append(lid)

    junctions: dict[str, Junction] = {}
    for jel in junction_els:
        jid = (jel.get("id") or "").strip()
        members = tuple(l.id for l in lanes.values() if l.junction_id == jid)
        junctions[jid] = Junction(id=jid, name=jel.get("name", ""), lane_ids=members)
    rules, dropped_rules = priority_rules(junction_els, {k: tuple(v) for k, v in lanes_of_road.items()})
    if stats.total or stats.corrected_contact_points or dropped_rules:
        log.info(
            "%s: dropped %d links to unknown roads, %d to unknown lanes, %d geometrically inconsistent; corrected %d junction contact points; dropped %d priority records",
            path, stats.unknown_roads, stats.unknown_lanes, stats.inconsistent, stats.corrected_contact_points, dropped_rules,
        )
    header = root.find("header")
    geo = None if header is None else header.find("geoReference")
    frame = parse_geo_reference(None if geo is None else "".join(geo.itertext()), offset)
    return RoadNetwork(
        lanes=lanes,
        junctions=junctions,
        priority_rules=rules,
        frame=frame,
        source_format="opendrive",
        name=path.stem,
        traffic_lights={ids[k]: v for k, v in lights.items() if k in ids and ids[k] in lanes},
    )


def read_opendrive(path: Path, *, offset: tuple[float, float] = (0.0, 0.0)) -> RoadNetwork:
    """Read the OpenDRIVE file `path` into a RoadNetwork; `offset` (dx, dy) [m] is added to every point."""
    path = Path(path)
    offset = (float(offset[0]), float(offset[1]))
    try:
        return _read(path, offset)
    except (MapFormatError, MapContentError) as exc:
        if exc.path is None:
            raise type(exc)(exc.message, path=str(path), where=exc.where) from exc
        raise
