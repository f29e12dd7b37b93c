"""Serialize a generated `Scene` to OpenDRIVE 1.7 XML text, deterministically.

Numbers are written with 12 significant digits (sub-nanometre at scene scale), tiny values as 0,
so the same scene always gives byte-identical text.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

from .params import GenerateParams
from .scene import LaneSection, LaneSpec, Poly3, Road, RoadLink, Scene

_BOUNDS_STEP = 1.0  # [m] sampling step along reference lines for the header bounding box


def num(value: float) -> str:
    """Deterministic compact decimal text of a float."""
    if abs(value) < 1e-12:
        return "0"
    text = f"{value:.12g}"
    return text


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, attrs)


def _poly(parent: ET.Element, tag: str, p: Poly3, s_name: str = "sOffset") -> None:
    _sub(parent, tag, **{s_name: num(p.s_offset), "a": num(p.a), "b": num(p.b), "c": num(p.c), "d": num(p.d)})


def _link(parent: ET.Element, tag: str, link: RoadLink) -> None:
    attrs = {"elementType": link.element_type, "elementId": link.element_id}
    if link.contact_point is not None:
        attrs["contactPoint"] = link.contact_point
    _sub(parent, tag, **attrs)


def _lane(parent: ET.Element, lane: LaneSpec) -> None:
    el = _sub(parent, "lane", id=str(lane.id), type=lane.type, level="false")
    if lane.predecessors or lane.successors:
        link = _sub(el, "link")
        for p in lane.predecessors:
            _sub(link, "predecessor", id=str(p))
        for s in lane.successors:
            _sub(link, "successor", id=str(s))
    for w in lane.widths:
        _poly(el, "width", w)
    _sub(el, "roadMark", sOffset="0", type="solid", weight="standard", color="standard", width="0.12")


def _section(parent: ET.Element, section: LaneSection) -> None:
    el = _sub(parent, "laneSection", s=num(section.s))
    left = sorted((ln for ln in section.lanes if ln.id > 0), key=lambda ln: -ln.id)
    right = sorted((ln for ln in section.lanes if ln.id < 0), key=lambda ln: -ln.id)
    if left:
        side = _sub(el, "left")
        for lane in left:
            _lane(side, lane)
    centre = _sub(_sub(el, "center"), "lane", id="0", type="none", level="false")
    mark = {"sOffset": "0", "type": section.centre_mark, "weight": "standard", "color": "standard"}
    if section.centre_mark != "none":
        mark["width"] = "0.12"
    _sub(centre, "roadMark", **mark)
    if right:
        side = _sub(el, "right")
        for lane in right:
            _lane(side, lane)


def _road(parent: ET.Element, road: Road) -> None:
    el = _sub(parent, "road", name=road.name, length=num(road.length), id=road.id, junction=road.junction, rule="RHT")
    if road.predecessor or road.successor:
        link = _sub(el, "link")
        if road.predecessor:
            _link(link, "predecessor", road.predecessor)
        if road.successor:
            _link(link, "successor", road.successor)
    road_type = _sub(el, "type", s="0", type="town", country="DE")
    _sub(road_type, "speed", max=num(road.speed_kmh), unit="km/h")
    plan = _sub(el, "planView")
    s = 0.0
    for seg in road.geometry:
        g = _sub(plan, "geometry", s=num(s), x=num(seg.start.x), y=num(seg.start.y), hdg=num(seg.start.heading),
                 length=num(seg.length))  # fmt: skip
        if seg.is_line:
            _sub(g, "line")
        else:
            _sub(g, "arc", curvature=num(seg.curvature))
        s += seg.length
    _sub(el, "elevationProfile")
    _sub(el, "lateralProfile")
    lanes = _sub(el, "lanes")
    for off in road.lane_offsets:
        _poly(lanes, "laneOffset", off, s_name="s")
    for section in road.sections:
        _section(lanes, section)
    if road.signals:
        signals = _sub(el, "signals")
        for sig in road.signals:
            sel = _sub(signals, "signal", s=num(sig.s), t=num(sig.t), id=sig.id, name=sig.name, dynamic="no",
                       orientation=sig.orientation, zOffset="1.5", country="DE", type=sig.type, subtype="-1",
                       height="0.6", width="0.6", hOffset="0")  # fmt: skip
            _sub(sel, "validity", fromLane=str(sig.lanes[0]), toLane=str(sig.lanes[1]))


def _bounds(scene: Scene, margin: float) -> tuple[float, float, float, float]:
    """(north, south, east, west) [m] of the reference lines, widened by `margin` [m] for the lanes."""
    xs: list[float] = []
    ys: list[float] = []
    for road in scene.roads:
        for seg in road.geometry:
            n = max(int(math.ceil(seg.length / _BOUNDS_STEP)), 1)
            for i in range(n + 1):
                p = seg.pose_at(seg.length * i / n)
                xs.append(p.x)
                ys.append(p.y)
    return max(ys) + margin, min(ys) - margin, max(xs) + margin, min(xs) - margin


def geo_reference(params: GenerateParams) -> str:
    """PROJ string of the scene's frame: transverse Mercator around the origin (the map centre)."""
    return (
        f"+proj=tmerc +lat_0={num(params.origin_lat)} +lon_0={num(params.origin_lon)} +k=1 +x_0=0 +y_0=0"
        " +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
    )


def to_xodr(scene: Scene, params: GenerateParams) -> str:
    """The OpenDRIVE 1.7 document of `scene` as text (UTF-8 XML declaration, 2-space indent)."""
    root = ET.Element("OpenDRIVE")
    north, south, east, west = _bounds(scene, 2.0 * max(params.lane_width, params.ring_lane_width))
    header = _sub(root, "header", revMajor="1", revMinor="7", name=scene.name, version="1.0",
                  north=num(north), south=num(south), east=num(east), west=num(west), vendor="coopcli")  # fmt: skip
    geo = _sub(header, "geoReference")
    geo.text = geo_reference(params)
    for road in scene.roads:
        _road(root, road)
    for junction in scene.junctions:
        jel = _sub(root, "junction", id=junction.id, name=junction.name, type="default")
        for conn in junction.connections:
            cel = _sub(jel, "connection", id=conn.id, incomingRoad=conn.incoming, connectingRoad=conn.connecting,
                       contactPoint=conn.contact_point)  # fmt: skip
            for a, b in conn.lane_links:
                _sub(cel, "laneLink", **{"from": str(a), "to": str(b)})
        for high, low in junction.priorities:
            _sub(jel, "priority", high=high, low=low)
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
