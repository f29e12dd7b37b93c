"""Write a generated scene as a Lanelet2 OSM map, drawn the way mapping tools (JOSM) draw one.

Input: the scene's lanes as coop reads them from its OpenDRIVE text (`RoadNetwork`), so both files
describe the same lanes. Drawing:
- every lane is cut into straight lanelets (two-node bounds) of at most `PIECE_LENGTH` whose chords
  stay within `CHORD_TOLERANCE` of the curve, so rings and curves become many short lanelets as in
  real maps; the bound ends are the centreline offset by half the lane width;
- a lanelet starts on the very nodes where its predecessors end (Lanelet2 links lanelets that share
  their end nodes): the bound ends of linked lanes are one node each, placed where the widest of
  those lanes has it (at the narrowing, the approach lanes' ends widen onto the shared lane);
- `one_way=no` on a lane both directions share (the reversed twin is not drawn), else `one_way=yes`;
  `subtype=road`, `location=urban`, `speed_limit` in km/h;
- right of way as `right_of_way` regulatory elements: one per OpenDRIVE `<priority>` record, and at a
  roundabout one per entry junction (its entry lanelets yield to its ring lanelets); the yielding
  lanelets refer to their element;
- signs as `traffic_sign` regulatory elements (de206 stop, de205 yield, de306 priority road) that
  every lanelet of the lane they apply to refers to, with a `traffic_sign` line beside its end.
Nodes carry lat/lon from the scene's local transverse Mercator frame (`<geoReference>` of the
OpenDRIVE file): import with `--origin origin_lat,origin_lon`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from coopcli.geometry.polyline import arc_length, normals, resample
from coopcli.map.network import RoadNetwork, Sign

from .params import GenerateParams
from .scene import Scene
from .xodr import geo_reference

PIECE_LENGTH = 5.0  # [m] longest lanelet drawn (straight roads too: hand-drawn maps cut lanes short)
CUT_STEP = 0.5  # [m] lanelet ends are placed on the lane's centreline resampled at this step
CHORD_TOLERANCE = 0.15  # [m] a lanelet's straight bounds stay this close to the curve they stand for
SIGN_SIDE = 0.75  # [m] a sign line stands this far beyond the right bound's end
_SIGN_SUBTYPE = {Sign.STOP: "de206", Sign.YIELD: "de205", Sign.PRIORITY: "de306"}


@dataclass(frozen=True)
class _Drawn:
    """One drawn lane: its lanelet pieces' bound points, left and right (k pieces of (m_i, 2) [m])."""

    lane_id: str
    left: tuple[np.ndarray, ...]
    right: tuple[np.ndarray, ...]
    width_start: float  # [m]
    width_end: float  # [m]


def _pieces(center: np.ndarray) -> np.ndarray:
    """Arc lengths (k + 1,) [m] of the lanelet ends along `center`: pieces of at most PIECE_LENGTH whose
    chord stays within CHORD_TOLERANCE of the centreline (a curve of radius r gets pieces of about
    2 sqrt(2 r CHORD_TOLERANCE): 4 m on a 14 m ring)."""
    s = arc_length(center)
    cuts = [0]
    while cuts[-1] < len(center) - 1:
        i, j = cuts[-1], cuts[-1] + 1
        while j + 1 < len(center) and s[j + 1] - s[i] <= PIECE_LENGTH and _chord_error(center[i : j + 2]) <= CHORD_TOLERANCE:
            j += 1
        cuts.append(j)
    return s[cuts]


def _chord_error(points: np.ndarray) -> float:
    """[m] largest distance of `points` from the straight line between the first and the last."""
    a, b = points[0], points[-1]
    ab = b - a
    n = float(np.hypot(*ab))
    if n < 1e-9:
        return float(np.max(np.linalg.norm(points - a, axis=1)))
    return float(np.max(np.abs(ab[0] * (points[:, 1] - a[1]) - ab[1] * (points[:, 0] - a[0])) / n))


def _drawn(lane_id: str, center: np.ndarray, width: np.ndarray) -> _Drawn:
    """A lane as lanelets whose bounds have nodes at their ends only (two-node bounds, as drawn by hand)."""
    center, _, (width,) = resample(center, CUT_STEP, width)  # cuts can fall anywhere, not only on the reader's points
    s = arc_length(center)
    s_cut = _pieces(center)
    c = np.column_stack([np.interp(s_cut, s, center[:, 0]), np.interp(s_cut, s, center[:, 1])])
    half = (np.interp(s_cut, s, width) / 2.0)[:, None]
    # normals of the lane itself at the cuts (the chord directions would tilt the bound ends)
    nrm_all = normals(center)
    nrm = np.column_stack([np.interp(s_cut, s, nrm_all[:, 0]), np.interp(s_cut, s, nrm_all[:, 1])])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    left, right = c + nrm * half, c - nrm * half
    cut = [slice(k, k + 2) for k in range(len(s_cut) - 1)]
    return _Drawn(lane_id, tuple(left[i] for i in cut), tuple(right[i] for i in cut), float(width[0]), float(width[-1]))


class _Ids:
    """One id space for nodes, ways and relations (Lanelet2 wants ids unique across layers)."""

    def __init__(self) -> None:
        self.last = 0

    def next(self) -> int:
        self.last += 1
        return self.last


def _slot_key(net: RoadNetwork, lane_id: str, end: str, side: str) -> tuple[str, str, str]:
    """(drawn lane, "start"/"end", "L"/"R") of a lane's bound end; a reversed twin is its drawn lane
    seen the other way round."""
    if lane_id.endswith("~") and lane_id[:-1] in net.lanes:
        return lane_id[:-1], ("end" if end == "start" else "start"), ("R" if side == "L" else "L")
    return lane_id, end, side


def to_lanelet2(scene: Scene, net: RoadNetwork, params: GenerateParams) -> str:
    """Lanelet2 OSM text of `scene` (its lanes in `net`), deterministic."""
    from pyproj import Transformer

    roles = {road.id: road.role for road in scene.roads}
    drawn = {k: _drawn(k, lane.centerline, lane.width) for k, lane in sorted(net.lanes.items()) if not _is_twin(net, k)}

    # bound ends that must be one node: union-find over (drawn lane, end, side)
    parent: dict[tuple[str, str, str], tuple[str, str, str]] = {}

    def find(a):
        while parent.setdefault(a, a) != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for k in sorted(net.lanes):
        for nxt in net.lanes[k].successors:
            for side in "LR":
                a, b = find(_slot_key(net, k, "end", side)), find(_slot_key(net, nxt, "start", side))
                if a != b:
                    parent[max(a, b)] = min(a, b)

    def slot_point(key) -> tuple[np.ndarray, float]:
        d = drawn[key[0]]
        bounds = d.left if key[2] == "L" else d.right
        return (bounds[0][0], d.width_start) if key[1] == "start" else (bounds[-1][-1], d.width_end)

    ids = _Ids()
    nodes: list[tuple[int, np.ndarray]] = []
    class_node: dict[tuple[str, str, str], int] = {}
    classes: dict[tuple[str, str, str], list[tuple[str, str, str]]] = {}
    for key in sorted((k, e, s) for k in drawn for e in ("start", "end") for s in "LR"):
        classes.setdefault(find(key), []).append(key)
    for root, members in sorted(classes.items()):
        # the widest lane end places the shared node (ties: the first member in id order)
        best = max(members, key=lambda m: (slot_point(m)[1], tuple(-ord(ch) for ch in "".join(m))))
        node = ids.next()
        nodes.append((node, slot_point(best)[0]))
        for m in members:
            class_node[m] = node

    ways: list[tuple[int, list[int], dict[str, str]]] = []
    pieces: dict[str, list[int]] = {}  # drawn lane -> its lanelet ids in driving order
    lanelets: list[tuple[int, int, int, dict[str, str]]] = []
    for k, d in drawn.items():
        lane = net.lanes[k]
        bound_nodes = {}
        for side, bounds in (("L", d.left), ("R", d.right)):
            joints = [class_node[(k, "start", side)]]
            for piece in bounds[:-1]:
                node = ids.next()
                nodes.append((node, piece[-1]))
                joints.append(node)
            joints.append(class_node[(k, "end", side)])
            lists = []
            for i, piece in enumerate(bounds):
                inner = []
                for p in piece[1:-1]:
                    node = ids.next()
                    nodes.append((node, p))
                    inner.append(node)
                lists.append([joints[i], *inner, joints[i + 1]])
            bound_nodes[side] = lists
        tags = {"type": "lanelet", "subtype": "road", "location": "urban",
                "one_way": "no" if lane.opposite_of is not None else "yes"}  # fmt: skip
        if lane.speed_limit is not None:
            tags["speed_limit"] = f"{lane.speed_limit * 3.6:.0f}"
        pieces[k] = []
        for left, right in zip(bound_nodes["L"], bound_nodes["R"]):
            wl, wr = ids.next(), ids.next()
            ways.append((wl, left, {"type": "line_thin", "subtype": "solid"}))
            ways.append((wr, right, {"type": "line_thin", "subtype": "solid"}))
            ll = ids.next()
            lanelets.append((ll, wl, wr, tags))
            pieces[k].append(ll)

    regs: list[tuple[int, list[tuple[str, str, int]], dict[str, str]]] = []
    refers_to: dict[int, list[int]] = {}  # lanelet -> regulatory elements it refers to

    def right_of_way(high: list[str], low: list[str]) -> None:
        hi = [ll for k in high if k in pieces for ll in pieces[k]]
        lo = [ll for k in low if k in pieces for ll in pieces[k]]
        if not hi or not lo:
            return
        reg = ids.next()
        members = [("relation", "right_of_way", ll) for ll in hi] + [("relation", "yield", ll) for ll in lo]
        regs.append((reg, members, {"type": "regulatory_element", "subtype": "right_of_way"}))
        for ll in lo:
            refers_to.setdefault(ll, []).append(reg)

    for rule in net.priority_rules:
        right_of_way(list(rule.high), list(rule.low))
    by_junction: dict[str, dict[str, list[str]]] = {}
    for k, lane in sorted(net.lanes.items()):
        role = roles.get(lane.road_id, "")
        if lane.junction_id is not None and role in ("ring", "entry"):
            by_junction.setdefault(lane.junction_id, {"ring": [], "entry": []})[role].append(k)
    for _, group in sorted(by_junction.items()):
        right_of_way(group["ring"], group["entry"])

    for k, lane in sorted(net.lanes.items()):
        if lane.sign is None or k not in drawn:
            continue
        end = drawn[k].right[-1]
        heading = end[-1] - end[-2]
        side = np.array([heading[1], -heading[0]]) / max(float(np.hypot(*heading)), 1e-9)
        base = end[-1] + side * SIGN_SIDE
        a, b = ids.next(), ids.next()
        nodes += [(a, base), (b, base + side * 0.6)]
        sign_way = ids.next()
        ways.append((sign_way, [a, b], {"type": "traffic_sign", "subtype": _SIGN_SUBTYPE[lane.sign]}))
        reg = ids.next()
        regs.append((reg, [("way", "refers", sign_way)], {"type": "regulatory_element", "subtype": "traffic_sign"}))
        for ll in pieces[k]:  # the sign applies to the whole lane, as OpenDRIVE signal validity does
            refers_to.setdefault(ll, []).append(reg)

    to_geo = Transformer.from_crs(geo_reference(params), "EPSG:4326", always_xy=True)
    root = ET.Element("osm", {"version": "0.6", "generator": "coopcli lanelet2"})
    xy = np.array([p for _, p in nodes], dtype=float).reshape(-1, 2)
    lon, lat = to_geo.transform(xy[:, 0], xy[:, 1])
    for (node, _), la, lo in zip(nodes, lat, lon):
        ET.SubElement(root, "node", {"id": str(node), "version": "1", "lat": f"{la:.10f}", "lon": f"{lo:.10f}"})
    for way, refs, tags in ways:
        el = ET.SubElement(root, "way", {"id": str(way), "version": "1"})
        for r in refs:
            ET.SubElement(el, "nd", {"ref": str(r)})
        _tags(el, tags)
    for ll, wl, wr, tags in lanelets:
        el = ET.SubElement(root, "relation", {"id": str(ll), "version": "1"})
        ET.SubElement(el, "member", {"type": "way", "ref": str(wl), "role": "left"})
        ET.SubElement(el, "member", {"type": "way", "ref": str(wr), "role": "right"})
        for reg in refers_to.get(ll, []):
            ET.SubElement(el, "member", {"type": "relation", "ref": str(reg), "role": "regulatory_element"})
        _tags(el, tags)
    for reg, members, tags in regs:
        el = ET.SubElement(root, "relation", {"id": str(reg), "version": "1"})
        for kind, role, ref in members:
            ET.SubElement(el, "member", {"type": kind, "ref": str(ref), "role": role})
        _tags(el, tags)
    ET.indent(root, space="  ")
    return "<?xml version='1.0' encoding='UTF-8'?>\n" + ET.tostring(root, encoding="unicode") + "\n"


def _is_twin(net: RoadNetwork, lane_id: str) -> bool:
    return lane_id.endswith("~") and lane_id[:-1] in net.lanes


def _tags(el: ET.Element, tags: dict[str, str]) -> None:
    for k, v in tags.items():
        ET.SubElement(el, "tag", {"k": k, "v": v})
