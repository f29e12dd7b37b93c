"""Small Lanelet2 OSM files written in tests: a 4-arm junction, with the faults of hand-drawn maps.

`junction_osm(faults)` draws a cross junction around ORIGIN (lat/lon, as JOSM saves it): per arm
an incoming and an outgoing one-way lanelet (3.5 m wide, 10..80 m from the centre, borders with a
node every 10 m) and connecting lanelets for the straight and right-turn movements that share the
arms' end nodes, and a lone lanelet FAULTY away from the junction. Each fault in `faults` breaks the file the way mapping tools do:

- "no_right_border":  lanelet FAULTY loses its right border member
- "no_left_border":   lanelet FAULTY loses its left border member
- "two_left_borders": lanelet FAULTY gets a second left border that does not join the first
- "split_left_border": lanelet SPLIT's left border drawn as two ways that join end to end (repairable)
- "missing_node":     a node in the middle of FAULTY's right border is deleted (repairable)
- "no_border_nodes":  every node of FAULTY's right border is deleted
- "missing_way":      FAULTY's right border refers to a way not in the file
- "missing_regulatory_element": lanelet SPLIT refers to a regulatory element not in the file (repairable)
- "deleted_way":      FAULTY's right border way is marked action=delete (as JOSM keeps it)
- "traffic_light":    a `traffic_light` regulatory element on every incoming lanelet
"""

from __future__ import annotations

import numpy as np
import pyproj

ORIGIN = (49.0, 8.4)
_TO_LATLON = pyproj.Transformer.from_crs(
    pyproj.CRS.from_proj4(f"+proj=aeqd +lat_0={ORIGIN[0]} +lon_0={ORIGIN[1]} +ellps=WGS84 +units=m"),
    "EPSG:4326",
    always_xy=True,
)
HALF = 3.5  # [m] lane width
INNER, OUTER = 10.0, 80.0  # [m] arm lanelets span this distance from the centre
FAULTY = 1400  # a lone lanelet 150 m north of the junction (as a parking aisle): no route uses it
SPLIT = 1100  # incoming lanelet of the west arm


def _rot(k: int, xy: np.ndarray) -> np.ndarray:
    c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
    return np.asarray(xy, float) @ np.array([[c, s], [-s, c]])


class _Osm:
    def __init__(self) -> None:
        self.nodes: dict[tuple[float, float], int] = {}
        self.ways: dict[int, tuple[list[int], dict[str, str]]] = {}
        self.rels: dict[int, tuple[list[tuple[str, int, str]], dict[str, str]]] = {}
        self.next_id = 1

    def node(self, xy) -> int:
        key = (round(float(xy[0]), 3), round(float(xy[1]), 3))
        if key not in self.nodes:
            self.nodes[key] = self.next_id
            self.next_id += 1
        return self.nodes[key]

    def way(self, pts, tags=None) -> int:
        wid = 100_000 + len(self.ways)
        self.ways[wid] = ([self.node(p) for p in pts], {"type": "line_thin", "subtype": "solid", **(tags or {})})
        return wid

    def text(self, deleted_ways: set[int] = frozenset(), deleted_nodes: set[int] = frozenset()) -> str:
        out = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='JOSM'>"]
        for (x, y), i in sorted(self.nodes.items(), key=lambda kv: kv[1]):
            if i in deleted_nodes:
                continue
            lon, lat = _TO_LATLON.transform(x, y)
            out.append(f"  <node id='{i}' visible='true' version='1' lat='{lat:.11f}' lon='{lon:.11f}' />")
        for i, (refs, tags) in self.ways.items():
            action = " action='delete'" if i in deleted_ways else ""
            out.append(f"  <way id='{i}' visible='true' version='1'{action}>")
            out += [f"    <nd ref='{r}' />" for r in refs]
            out += [f"    <tag k='{k}' v='{v}' />" for k, v in tags.items()]
            out.append("  </way>")
        for i, (members, tags) in self.rels.items():
            out.append(f"  <relation id='{i}' visible='true' version='1'>")
            out += [f"    <member type='{t}' ref='{r}' role='{role}' />" for t, r, role in members]
            out += [f"    <tag k='{k}' v='{v}' />" for k, v in tags.items()]
            out.append("  </relation>")
        out.append("</osm>")
        return "\n".join(out) + "\n"


LANELET_TAGS = {"type": "lanelet", "subtype": "road", "location": "urban", "one_way": "yes"}


def _line(a, b, step: float = 10.0) -> np.ndarray:
    n = max(int(np.ceil(np.linalg.norm(np.subtract(b, a)) / step)), 1)
    return np.asarray(a, float) + np.linspace(0.0, 1.0, n + 1)[:, None] * np.subtract(b, a)


def _bezier(a, c, b, n: int = 8) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return (1 - t) ** 2 * np.asarray(a, float) + 2 * t * (1 - t) * np.asarray(c, float) + t**2 * np.asarray(b, float)


def junction_osm(faults: tuple[str, ...] = ()) -> str:
    """The junction as Lanelet2 OSM text, with the given faults (see the module docstring)."""
    osm = _Osm()
    borders: dict[int, dict[str, np.ndarray]] = {}
    # west arm (k=0), then rotated: incoming lanelet 1100+k (toward the centre, y in [-HALF, 0]),
    # outgoing lanelet 1000+k (away from it, y in [0, HALF])
    for k in range(4):
        inc_left, inc_right = _line((-OUTER, 0.0), (-INNER, 0.0)), _line((-OUTER, -HALF), (-INNER, -HALF))
        out_left, out_right = _line((-INNER, 0.0), (-OUTER, 0.0)), _line((-INNER, HALF), (-OUTER, HALF))
        borders[1100 + k] = {"left": _rot(k, inc_left), "right": _rot(k, inc_right)}
        borders[1000 + k] = {"left": _rot(k, out_left), "right": _rot(k, out_right)}
    for k in range(4):
        inc = borders[1100 + k]
        straight = borders[1000 + (k + 2) % 4]  # leaving on the opposite arm
        borders[1200 + k] = {
            "left": np.vstack([inc["left"][-1], straight["left"][0]]),
            "right": np.vstack([inc["right"][-1], straight["right"][0]]),
        }
        right_arm = borders[1000 + (k + 1) % 4]  # the arm to the right of arm k's travel
        borders[1300 + k] = {
            "left": _bezier(inc["left"][-1], (0.0, 0.0), right_arm["left"][0]),
            "right": _bezier(inc["right"][-1], _rot(k, (-HALF, -HALF)), right_arm["right"][0]),
        }
    borders[FAULTY] = {"left": _line((-30.0, 150.0 + HALF), (30.0, 150.0 + HALF)), "right": _line((-30.0, 150.0), (30.0, 150.0))}
    ways: dict[int, dict[str, int]] = {}
    for lid, b in borders.items():
        if lid == SPLIT and "split_left_border" in faults:
            mid = len(b["left"]) // 2
            ways[lid] = {"left": osm.way(b["left"][: mid + 1]), "left2": osm.way(b["left"][mid:]), "right": osm.way(b["right"])}
        else:
            ways[lid] = {role: osm.way(pts, {"type": "virtual"} if lid >= 1200 else None) for role, pts in b.items()}
    deleted_ways: set[int] = set()
    deleted_nodes: set[int] = set()
    for lid, w in ways.items():
        members = [("way", w["left"], "left"), ("way", w["right"], "right")]
        if "left2" in w:
            members.insert(1, ("way", w["left2"], "left"))
        if lid == FAULTY:
            if "no_right_border" in faults:
                members = [m for m in members if m[2] != "right"]
            if "no_left_border" in faults:
                members = [m for m in members if m[2] != "left"]
            if "two_left_borders" in faults:
                members.append(("way", ways[1100]["right"], "left"))  # far away: does not join
            if "missing_way" in faults:
                members = [m if m[2] != "right" else ("way", 999_999, "right") for m in members]
            if "deleted_way" in faults:
                deleted_ways.add(w["right"])
            if "missing_node" in faults:
                refs = osm.ways[w["right"]][0]
                deleted_nodes.add(refs[len(refs) // 2])
            if "no_border_nodes" in faults:
                deleted_nodes.update(osm.ways[w["right"]][0])
        if lid == SPLIT and "missing_regulatory_element" in faults:
            members.append(("relation", 888_888, "regulatory_element"))
        osm.rels[lid] = (members, dict(LANELET_TAGS))
    if "traffic_light" in faults:
        for k in range(4):
            stop = osm.way(np.vstack([borders[1100 + k]["left"][-1], borders[1100 + k]["right"][-1]]), {"type": "stop_line"})
            head = _rot(k, np.array([(-INNER, -HALF - 1.0), (-INNER, -HALF - 1.3)]))
            light = osm.way(head, {"type": "traffic_light", "subtype": "red_yellow_green"})
            rid = 2000 + k
            osm.rels[rid] = ([("way", light, "refers"), ("way", stop, "ref_line")], {"type": "regulatory_element", "subtype": "traffic_light"})
            members, tags = osm.rels[1100 + k]
            osm.rels[1100 + k] = (members + [("relation", rid, "regulatory_element")], tags)
    return osm.text(deleted_ways, deleted_nodes)
