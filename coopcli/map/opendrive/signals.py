"""Pass 5: right-of-way signs and traffic lights from road `<signals>` (`<signal>` and
`<signalReference>`) and `<controller>` records.

German sign types map to `Sign`: 205 and 208 (give way, also to oncoming) -> YIELD,
206 -> STOP, 301, 306 and 308 (priority, also over oncoming) -> PRIORITY; others are ignored.
A sign applies to the drivable lanes of the lane section its s lies on (the nearest kept
section if that one is too short), in the direction its `orientation` says ("+" along s,
"-" against s, "none" both), restricted to a `<validity fromLane toLane>` range if given. A traffic light is a signal marked
`dynamic="yes"` or switched by a `<controller>` (a type code alone is not enough: 1000003 with
`dynamic="no"` is a crosswalk marking); a junction that names a `<controller>` is signalized.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from coopcli.map.network import Sign

from .connectivity import DirLane, directions
from .lanes import RoadRecord
from .xml import attr_float

SIGN_TYPES = {"205": Sign.YIELD, "206": Sign.STOP, "208": Sign.YIELD, "301": Sign.PRIORITY, "306": Sign.PRIORITY, "308": Sign.PRIORITY}
_STRENGTH = {Sign.PRIORITY: 0, Sign.YIELD: 1, Sign.STOP: 2}  # the stronger duty wins on one lane


def _sign_of_type(t: str | None) -> Sign | None:
    if t is None:
        return None
    t = t.strip()
    if t.endswith(".0"):
        t = t[:-2]
    return SIGN_TYPES.get(t)


def _section_index(road: RoadRecord, s: float) -> int | None:
    secs = road.sections
    if not secs:
        return None
    k = max((sec.index for sec in secs if sec.s0 <= s + 1e-9), default=0)
    if secs[k].kept:
        return k
    kept = [sec.index for sec in secs if sec.kept]
    return min(kept, key=lambda i: abs(i - k)) if kept else None


def _validity(el: ET.Element, where: str) -> tuple[int, int] | None:
    vals = el.findall("validity")
    if not vals:
        return None
    lo = min(min(int(attr_float(v, "fromLane", where)), int(attr_float(v, "toLane", where))) for v in vals)
    hi = max(max(int(attr_float(v, "fromLane", where)), int(attr_float(v, "toLane", where))) for v in vals)
    return lo, hi


def _signals(roads: dict[str, RoadRecord]):
    """Every `<signal>` and `<signalReference>` of every road: (road, element, the `<signal>` it is
    or refers to (None if unknown), where)."""
    by_id: dict[str, ET.Element] = {}
    for road in roads.values():
        sig_el = road.element.find("signals")
        for sig in [] if sig_el is None else sig_el.findall("signal"):
            if sig.get("id") is not None:
                by_id[sig.get("id").strip()] = sig
    for road in roads.values():
        sig_el = road.element.find("signals")
        for i, el in enumerate([] if sig_el is None else list(sig_el)):
            if el.tag == "signal":
                yield road, el, el, f"road {road.id}, signal {el.get('id', i)}"
            elif el.tag == "signalReference":
                yield road, el, by_id.get((el.get("id") or "").strip()), f"road {road.id}, signalReference {el.get('id', i)}"


def _lanes_of(road: RoadRecord, el: ET.Element, where: str) -> list[DirLane]:
    """The directed drivable lanes a signal (or signal reference) `el` on `road` applies to."""
    k = _section_index(road, attr_float(el, "s", where))
    if k is None:
        return []
    orient = (el.get("orientation") or "none").strip()
    dirs = {"+": (1,), "-": (-1,)}.get(orient, (1, -1))
    valid = _validity(el, where)
    return [
        (road.id, k, lane.id, d)
        for lane in road.sections[k].lanes.values()
        if lane.drivable and not (valid and not valid[0] <= lane.id <= valid[1])
        for d in directions(lane)
        if d in dirs
    ]


def lane_signs(roads: dict[str, RoadRecord]) -> dict[DirLane, Sign]:
    """Sign per directed lane piece (road id, section, lane id, direction) that has one."""
    out: dict[DirLane, Sign] = {}
    for road, el, sig, where in _signals(roads):
        sign = None if sig is None else _sign_of_type(sig.get("type"))
        if sign is None:
            continue
        for key in _lanes_of(road, el, where):
            if key not in out or _STRENGTH[sign] > _STRENGTH[out[key]]:
                out[key] = sign
    return out


def lane_traffic_lights(roads: dict[str, RoadRecord], root: ET.Element) -> dict[DirLane, str]:
    """Traffic light per directed lane piece it controls: "signal ID" of a dynamic signal
    (`dynamic="yes"`, or one a `<controller>` switches), or "controller ID of junction J" for the
    lanes of a junction that names a controller."""
    controlled = {
        (c.get("signalId") or "").strip() for ctrl in root.findall("controller") for c in ctrl.findall("control")
    }
    out: dict[DirLane, str] = {}
    for road, el, sig, where in _signals(roads):
        if sig is None:
            continue
        sid = (sig.get("id") or "").strip()
        if (sig.get("dynamic") or "").strip().lower() == "yes" or sid in controlled:
            for key in _lanes_of(road, el, where):
                out.setdefault(key, f"signal {sid}")
    for jel in root.findall("junction"):
        ctrl = jel.find("controller")
        if ctrl is None:
            continue
        jid = (jel.get("id") or "").strip()
        for road in roads.values():
            if road.junction == jid:
                for sec in road.sections:
                    for lane in sec.lanes.values():
                        if lane.drivable:
                            for d in directions(lane):
                                out.setdefault((road.id, sec.index, lane.id, d), f"controller {ctrl.get('id')} of junction {jid}")
    return out
