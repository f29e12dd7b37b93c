"""Check and repair a Lanelet2 OSM file before `lanelet2` loads it.

lanelet2's loader keeps a lanelet it could not parse (e.g. "Lanelet has not exactly one right
border!") with an empty border, and its `RoutingGraph` then dies with a segmentation fault. Maps
drawn by hand in JOSM (the drone-dataset site maps) carry such faults, so the file is checked here,
in plain Python, and a cleaned copy is what lanelet2 sees:

- nodes without a finite lat/lon, and elements marked `action=delete` (JOSM keeps deleted elements
  in a file that was not uploaded; lanelet2 skips them too), do not exist;
- a way loses its references to nodes that do not exist; a way left without nodes is dropped;
- a relation loses its members that do not exist (nodes, ways, relations, in that order, until
  nothing changes: a dropped lanelet is a missing member of the rules that refer to it);
- a lanelet needs exactly one left and one right border, each a way of >= 2 nodes, not the same
  line. A border drawn as several ways that join end to end (a way split in JOSM) is repaired into
  one new way; a border that is missing, not a way, too short, or of several ways that do not join,
  or borders that are one line, drop the lanelet.

Every change is a `MapRepair`; ids are the file's own. Faults lanelet2 still reports after this
are added by the reader (`residual_repairs`).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from coopcli.map.network import MapRepair
from coopcli.map.opendrive.xml import parse_xml

BORDER_ROLES = ("left", "right")
_RELATION_NAMES = {"lanelet": "lanelet", "regulatory_element": "regulatory element", "multipolygon": "area"}


@dataclass(frozen=True)
class CheckedOsm:
    """The outcome of `repair_osm`: the file to load (`data`, None when nothing had to change),
    the repairs made, and what each id of the file is (for naming lanelet2's own errors)."""

    data: bytes | None
    repairs: tuple[MapRepair, ...]
    names: dict[int, str]


def _id(el: ET.Element) -> int | None:
    try:
        return int(el.get("ref" if el.tag in ("nd", "member") else "id", ""))
    except ValueError:
        return None


def _relation_name(rel: ET.Element) -> str:
    for tag in rel.findall("tag"):
        if tag.get("k") == "type":
            return _RELATION_NAMES.get(tag.get("v", ""), "relation")
    return "relation"


def _valid_node(el: ET.Element) -> bool:
    try:
        lat, lon = float(el.get("lat", "")), float(el.get("lon", ""))
    except ValueError:
        return False
    return math.isfinite(lat) and math.isfinite(lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0


def _chain(ways: list[list[int]]) -> list[int] | None:
    """The node list of ways joined end to end (each may be reversed), or None if they do not join."""
    rest = [list(w) for w in ways[1:]]
    line = list(ways[0])
    while rest:
        for k, w in enumerate(rest):
            if w[0] == line[-1]:
                line += w[1:]
            elif w[-1] == line[-1]:
                line += w[-2::-1]
            elif w[-1] == line[0]:
                line = w[:-1] + line
            elif w[0] == line[0]:
                line = w[:0:-1] + line
            else:
                continue
            del rest[k]
            break
        else:
            return None
    return line


def repair_osm(data: bytes) -> CheckedOsm:
    """Check a Lanelet2 OSM document (bytes) and repair or drop what lanelet2 cannot load safely.

    Raises MapFormatError (without a path; the reader adds it) for XML that is not well-formed or
    whose root is not `<osm>`.
    """
    root = parse_xml(data, root_tag="osm")
    repairs: list[MapRepair] = []
    changed = False
    dropped: set[tuple[str, int | None]] = set()  # (tag, id) of what this pass removed
    deleted: set[tuple[str, int | None]] = set()  # ... and of what the file marks deleted

    def drop(el: ET.Element, name: str, reason: str) -> None:
        nonlocal changed
        root.remove(el)
        dropped.add((el.tag, _id(el)))
        repairs.append(MapRepair(name, "dropped", reason))
        changed = True

    names: dict[int, str] = {}  # every id in the file -> "lanelet 22", "way 14", ...
    seen: set[tuple[str, int]] = set()
    for el in list(root):
        if el.tag not in ("node", "way", "relation"):
            continue
        i = _id(el)
        if el.get("action") == "delete":  # not part of the map (lanelet2 skips it as well)
            root.remove(el)
            deleted.add((el.tag, i))
            changed = True
            continue
        name = _relation_name(el) if el.tag == "relation" else el.tag
        if i is None:
            drop(el, f"{name} {el.get('id')!r}", "its id is not an integer")
        elif (el.tag, i) in seen:
            drop(el, f"{name} {i}", f"a second {el.tag} with this id")
        elif el.tag == "node" and not _valid_node(el):
            drop(el, f"node {i}", "no valid lat/lon")
        else:
            seen.add((el.tag, i))
            names.setdefault(i, f"{name} {i}")

    nodes = {_id(el) for el in root.iter("node")}
    ways: dict[int, ET.Element] = {}
    way_nodes: dict[int, list[int]] = {}
    for way in root.findall("way"):
        wid = _id(way)
        refs = way.findall("nd")
        missing = [nd for nd in refs if _id(nd) not in nodes]
        if missing and len(missing) == len(refs):
            drop(way, f"way {wid}", f"none of its {len(refs)} nodes exists")
            continue
        if not refs:
            drop(way, f"way {wid}", "it has no nodes")
            continue
        if missing:
            for nd in missing:
                way.remove(nd)
            ids = ", ".join(str(nd.get("ref")) for nd in missing[:3]) + (" ..." if len(missing) > 3 else "")
            what = "a reference to a missing node" if len(missing) == 1 else f"{len(missing)} references to missing nodes"
            repairs.append(MapRepair(f"way {wid}", "repaired", f"dropped {what} ({ids})"))
            changed = True
        ways[wid] = way
        way_nodes[wid] = [_id(nd) for nd in way.findall("nd")]

    next_id = max((abs(i) for i in names), default=0) + 1
    dropped_any = True
    while dropped_any:  # a dropped lanelet is a missing member of the relations that refer to it
        dropped_any = False
        exists = {"node": nodes, "way": set(ways), "relation": {_id(r) for r in root.findall("relation")}}
        for rel in root.findall("relation"):
            name = names.get(_id(rel), f"relation {rel.get('id')}")
            gone: dict[str, str] = {}
            for m in rel.findall("member"):
                if _id(m) in exists.get(m.get("type", ""), ()):
                    continue
                rel.remove(m)
                changed = True
                role, what, key = m.get("role", ""), f"{m.get('type')} {m.get('ref')}", (m.get("type", ""), _id(m))
                fate = "was dropped" if key in dropped else "is marked deleted" if key in deleted else "is not in the file"
                if name.startswith("lanelet") and role in BORDER_ROLES:
                    gone[role] = f"{what}, which {fate}"  # judged with the other borders below
                else:
                    repairs.append(MapRepair(name, "repaired", f"dropped its {role or 'unnamed'} member {what}, which {fate}"))
            if not name.startswith("lanelet"):
                continue
            reason, joins = _borders(rel, way_nodes, gone)
            if reason is not None:
                drop(rel, name, reason)
                dropped_any = True
                continue
            for role, refs, line in joins:
                members = [m for m in rel.findall("member") if m.get("role") == role]
                for m in members:
                    rel.remove(m)
                changed = True
                if len(refs) == 1:  # one way listed several times
                    rel.append(members[0])
                    repairs.append(MapRepair(name, "repaired", f"its {role} border way {refs[0]} was listed {len(members)} times"))
                    continue
                way = ET.SubElement(root, "way", {"id": str(next_id), "version": "1"})
                for n in line:
                    ET.SubElement(way, "nd", {"ref": str(n)})
                for tag in ways[refs[0]].findall("tag"):  # the joined border is drawn like its first piece
                    ET.SubElement(way, "tag", dict(tag.attrib))
                ET.SubElement(rel, "member", {"type": "way", "ref": str(next_id), "role": role})
                ways[next_id], way_nodes[next_id], names[next_id] = way, line, f"way {next_id}"
                repairs.append(MapRepair(name, "repaired", f"its {role} border of {len(refs)} ways ({', '.join(map(str, refs))}) joined into way {next_id}"))
                next_id += 1
    return CheckedOsm(ET.tostring(root, encoding="utf-8", xml_declaration=True) if changed else None, tuple(repairs), names)


def _borders(rel: ET.Element, way_nodes: dict[int, list[int]], gone: dict[str, str]) -> tuple[str | None, list]:
    """Why the lanelet `rel` cannot be loaded (None if it can), and the borders drawn as several
    ways that join end to end: [(role, way ids, joined node ids)]."""
    joins = []
    lines: dict[str, list[int]] = {}
    for role in BORDER_ROLES:
        members = [m for m in rel.findall("member") if m.get("role") == role]
        if role in gone:
            return f"its {role} border {gone[role]}", []
        if not members:
            return f"no {role} border", []
        if any(m.get("type") != "way" for m in members):
            return f"its {role} border is a {members[0].get('type')}, not a way", []
        refs = list(dict.fromkeys(_id(m) for m in members))  # the same way listed twice counts once
        line = way_nodes[refs[0]] if len(refs) == 1 else _chain([way_nodes[r] for r in refs])
        if line is None:
            return f"{len(refs)} {role} borders (ways {', '.join(map(str, refs))}) that do not join end to end", []
        if len(set(line)) < 2:
            return f"its {role} border (way {', '.join(map(str, refs))}) has fewer than 2 nodes", []
        if len(members) > 1:
            joins.append((role, refs, line))
        lines[role] = line
    if lines["left"] == lines["right"] or lines["left"] == lines["right"][::-1]:
        return "its left and right borders are the same line (a lanelet of no width)", []
    return None, joins


_PRIMITIVE = re.compile(r"primitive (?:with id )?(-?\d+)")
_MISSING_ID = re.compile(r"Failed to get id (-?\d+) from map")


def residual_repairs(errors: list[str], names: dict[int, str]) -> list[MapRepair]:
    """lanelet2's load errors (left after `repair_osm`) as repairs naming the element."""
    out = []
    for e in errors:
        text = " ".join(e.split()).lstrip("- ")
        m = _PRIMITIVE.search(text)
        if m is None:
            if not text.startswith("Errors ocurred"):
                out.append(MapRepair("map", "load error", text))
            continue
        i = int(m.group(1))
        reason = text.split(": ", 1)[1] if ": " in text else text
        lost = _MISSING_ID.search(reason)
        if lost:
            other = int(lost.group(1))
            reason = f"lost its reference to {names.get(other, f'element {other}')}, which lanelet2 could not load"
        out.append(MapRepair(names.get(i, f"element {i}"), "load error", reason.rstrip("!")))
    return out
