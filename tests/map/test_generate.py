"""Generated OpenDRIVE scenes: determinism, well-formed 1.7 XML, counts, continuity, rules.

The XML is checked by its own small evaluator here (line/arc closed forms, lane offsets from
width polynomials), independent of the generator's internal values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import defusedxml.ElementTree as DET
import pytest

from coopcli.errors import OutputExistsError
from coopcli.map.generate import GeneratedKind, GenerateParams, generate_map, write_map
from coopcli.map.network import Sign

POS_TOL = 1e-3  # [m]
HDG_TOL = 1e-6  # [rad]

# kind -> (roads, junctions, connecting roads)
COUNTS = {
    GeneratedKind.MAIN_ROAD: (16, 1, 12),
    GeneratedKind.T_JUNCTION: (9, 1, 6),
    GeneratedKind.RIGHT_BEFORE_LEFT: (16, 1, 12),
    GeneratedKind.ROUNDABOUT_3: (15, 3, 9),
    GeneratedKind.ROUNDABOUT_4: (20, 4, 12),
    GeneratedKind.ROUNDABOUT_5: (25, 5, 15),
    GeneratedKind.ROUNDABOUT_TWO_LANE: (32, 4, 24),
    GeneratedKind.ROUNDABOUT_JUNCTION: (29, 5, 18),
    GeneratedKind.NARROWING: (3, 0, 0),
}
ROUNDABOUTS = {GeneratedKind.ROUNDABOUT_3: 3, GeneratedKind.ROUNDABOUT_4: 4, GeneratedKind.ROUNDABOUT_5: 5}
ALL_KINDS = list(GeneratedKind)


def _wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


@dataclass
class Pose:
    x: float
    y: float
    h: float


def _f(el, name: str) -> float:
    return float(el.get(name))


def _evaluate(geom) -> Pose:
    """End pose of one <geometry> record (line or arc)."""
    x, y, h, length = _f(geom, "x"), _f(geom, "y"), _f(geom, "hdg"), _f(geom, "length")
    kind = geom[0]
    if kind.tag == "line":
        return Pose(x + length * math.cos(h), y + length * math.sin(h), h)
    assert kind.tag == "arc", f"unexpected geometry {kind.tag}"
    k = _f(kind, "curvature")
    h1 = h + k * length
    return Pose(x + (math.sin(h1) - math.sin(h)) / k, y - (math.cos(h1) - math.cos(h)) / k, h1)


def _poly_at(records, s: float, s_name: str) -> float:
    active = [r for r in records if _f(r, s_name) <= s + 1e-9]
    r = max(active, key=lambda r: _f(r, s_name))
    ds = s - _f(r, s_name)
    return _f(r, "a") + _f(r, "b") * ds + _f(r, "c") * ds**2 + _f(r, "d") * ds**3


class RoadView:
    """What the tests need of one <road>: end poses, links, lane-centre points at its ends."""

    def __init__(self, el) -> None:
        self.el = el
        self.id = el.get("id")
        self.junction = el.get("junction")
        geoms = el.findall("planView/geometry")
        self.geoms = geoms
        self.length = _f(el, "length")
        self.start = Pose(_f(geoms[0], "x"), _f(geoms[0], "y"), _f(geoms[0], "hdg"))
        self.end = _evaluate(geoms[-1])
        self.sections = el.findall("lanes/laneSection")
        self.offsets = el.findall("lanes/laneOffset")

    def pose(self, contact: str) -> Pose:
        return self.start if contact == "start" else self.end

    def link(self, tag: str):
        return self.el.find(f"link/{tag}")

    def lanes(self, contact: str) -> dict[int, object]:
        sec = self.sections[0] if contact == "start" else self.sections[-1]
        return {int(ln.get("id")): ln for ln in sec.iter("lane")}

    def lane_centre(self, lane_id: int, contact: str) -> tuple[float, float]:
        """Point [m] on the centre of `lane_id` at the road's start or end."""
        sec = self.sections[0] if contact == "start" else self.sections[-1]
        s = 0.0 if contact == "start" else self.length
        ds = s - _f(sec, "s")
        lanes = self.lanes(contact)
        assert lane_id in lanes, f"road {self.id} has no lane {lane_id} at its {contact}"
        sign = 1 if lane_id > 0 else -1
        widths = [_poly_at(lanes[sign * i].findall("width"), ds, "sOffset") for i in range(1, abs(lane_id) + 1)]
        t = sum(widths[:-1]) + widths[-1] / 2.0
        t = sign * t + (_poly_at(self.offsets, s, "s") if self.offsets else 0.0)
        p = self.pose(contact)
        return p.x - t * math.sin(p.h), p.y + t * math.cos(p.h)


def _offset_lane(road: RoadView) -> bool:
    """A two-lane ring's connecting road for the outer lane: its reference line runs on the lane
    boundary (lane centres meet, checked by the lane links; reference lines are a lane apart)."""
    return "_lane2" in road.el.get("name")


def _parse(text: str):
    root = DET.fromstring(text.encode("utf-8"))
    roads = {r.get("id"): RoadView(r) for r in root.findall("road")}
    return root, roads


@pytest.fixture(scope="module")
def maps() -> dict[GeneratedKind, str]:
    return {kind: generate_map(kind) for kind in ALL_KINDS}


def _assert_meet(a: Pose, b: Pose, same_direction: bool, what: str) -> None:
    assert math.hypot(a.x - b.x, a.y - b.y) < POS_TOL, f"{what}: ends {a} and {b} do not meet"
    dh = _wrap(a.h - b.h + (0.0 if same_direction else math.pi))
    assert abs(dh) < HDG_TOL, f"{what}: headings {a.h} and {b.h} differ by {dh}"


def _assert_points(p: tuple[float, float], q: tuple[float, float], what: str) -> None:
    assert math.dist(p, q) < POS_TOL, f"{what}: lane centres {p} and {q} do not meet"


@pytest.mark.parametrize("kind", ALL_KINDS, ids=lambda k: k.value)
def test_deterministic(kind: GeneratedKind, maps) -> None:
    assert generate_map(kind) == maps[kind]
    assert generate_map(kind, GenerateParams()) == maps[kind]


@pytest.mark.parametrize("kind", ALL_KINDS, ids=lambda k: k.value)
def test_wellformed_opendrive_17(kind: GeneratedKind, maps) -> None:
    root, roads = _parse(maps[kind])
    assert root.tag == "OpenDRIVE"
    header = root.find("header")
    assert (header.get("revMajor"), header.get("revMinor"), header.get("name")) == ("1", "7", kind.value)
    geo = header.find("geoReference").text
    assert "+proj=tmerc" in geo and "+lat_0=50.78" in geo and "+lon_0=6.06" in geo
    for road in roads.values():
        speed = road.el.find("type/speed")
        assert (speed.get("max"), speed.get("unit")) == ("50", "km/h"), road.id
        for sec in road.sections:
            centre = sec.findall("center/lane")
            assert [c.get("id") for c in centre] == ["0"]
            for lane in sec.iter("lane"):
                if lane.get("id") != "0":
                    assert lane.findall("width"), f"road {road.id} lane {lane.get('id')} has no width"
        # geometry records chain: s consecutive, each starting at the previous end, length adds up
        s = 0.0
        for prev, geom in zip([None, *road.geoms[:-1]], road.geoms):
            assert abs(_f(geom, "s") - s) < 1e-6
            if prev is not None:
                _assert_meet(_evaluate(prev), Pose(_f(geom, "x"), _f(geom, "y"), _f(geom, "hdg")), True,
                             f"road {road.id} geometry at s={s}")  # fmt: skip
            s += _f(geom, "length")
        assert abs(s - road.length) < 1e-6


@pytest.mark.parametrize("kind", ALL_KINDS, ids=lambda k: k.value)
def test_counts(kind: GeneratedKind, maps) -> None:
    root, roads = _parse(maps[kind])
    n_roads, n_junctions, n_connecting = COUNTS[kind]
    assert len(roads) == n_roads
    assert len(root.findall("junction")) == n_junctions
    assert sum(r.junction != "-1" for r in roads.values()) == n_connecting
    assert len(root.findall("junction/connection")) == n_connecting


@pytest.mark.parametrize("kind", ALL_KINDS, ids=lambda k: k.value)
def test_road_links_are_continuous(kind: GeneratedKind, maps) -> None:
    _, roads = _parse(maps[kind])
    n_checked = 0
    for road in roads.values():
        for tag, own in (("predecessor", "start"), ("successor", "end")):
            link = road.link(tag)
            if link is None or link.get("elementType") != "road":
                continue
            other, contact = roads[link.get("elementId")], link.get("contactPoint")
            # start touches end (or end touches start): same heading; start-start / end-end: opposite
            if not (_offset_lane(road) or _offset_lane(other)):
                _assert_meet(road.pose(own), other.pose(contact), own != contact, f"road {road.id} {tag}")
            n_checked += 1
            # lane links into that road meet lane centre to lane centre (where the lane widths allow)
            for lane_id, lane in road.lanes(own).items():
                for ref in lane.findall(f"link/{tag}"):
                    if kind is GeneratedKind.NARROWING:
                        continue  # approach lanes step sideways onto the shared lane (documented)
                    _assert_points(road.lane_centre(lane_id, own), other.lane_centre(int(ref.get("id")), contact),
                                   f"road {road.id} lane {lane_id} {tag} {ref.get('id')}")  # fmt: skip
    assert n_checked > 0


@pytest.mark.parametrize("kind", [k for k in ALL_KINDS if COUNTS[k][1]], ids=lambda k: k.value)
def test_junction_connections_are_continuous(kind: GeneratedKind, maps) -> None:
    root, roads = _parse(maps[kind])
    for junction in root.findall("junction"):
        jid = junction.get("id")
        for conn in junction.findall("connection"):
            incoming, connecting = roads[conn.get("incomingRoad")], roads[conn.get("connectingRoad")]
            contact = conn.get("contactPoint")
            assert connecting.junction == jid
            link = connecting.link("predecessor" if contact == "start" else "successor")
            assert (link.get("elementType"), link.get("elementId")) == ("road", incoming.id)
            incoming_end = link.get("contactPoint")
            back = incoming.link("successor" if incoming_end == "end" else "predecessor")
            assert (back.get("elementType"), back.get("elementId")) == ("junction", jid)
            if not _offset_lane(connecting):
                _assert_meet(connecting.pose(contact), incoming.pose(incoming_end), contact != incoming_end,
                             f"connection {jid}/{conn.get('id')}")  # fmt: skip
            for ll in conn.findall("laneLink"):
                _assert_points(incoming.lane_centre(int(ll.get("from")), incoming_end),
                               connecting.lane_centre(int(ll.get("to")), contact),
                               f"laneLink {jid}/{conn.get('id')}")  # fmt: skip


def _connecting_by_arm(root, roads) -> dict[str, str]:
    """connecting road id -> name of the arm road it starts on."""
    out = {}
    for conn in root.findall("junction/connection"):
        out[conn.get("connectingRoad")] = roads[conn.get("incomingRoad")].el.get("name")
    return out


@pytest.mark.parametrize("kind", [GeneratedKind.MAIN_ROAD, GeneratedKind.T_JUNCTION], ids=lambda k: k.value)
def test_main_road_priorities_and_signs(kind: GeneratedKind, maps) -> None:
    root, roads = _parse(maps[kind])
    records = root.findall("junction/priority")
    assert records
    arm_of = _connecting_by_arm(root, roads)
    main = {"arm_east", "arm_west"}
    for p in records:
        assert arm_of[p.get("high")] in main and arm_of[p.get("low")] not in main
    pairs = {(roads[p.get("high")].el.get("name"), roads[p.get("low")].el.get("name")) for p in records}
    # every side-road movement yields to at least one main-road movement
    assert {p.get("low") for p in records} == {c for c, a in arm_of.items() if a not in main}
    assert ("west_straight_east", "south_right_east") in pairs  # merging into the same exit
    assert ("west_straight_east", "south_left_west") in pairs  # crossing
    assert ("east_left_south", "south_right_east") not in pairs  # they pass each other
    if kind is GeneratedKind.MAIN_ROAD:
        assert ("east_straight_west", "north_straight_south") in pairs
    for road in roads.values():
        if road.junction != "-1":
            assert road.el.find("signals") is None
            continue
        (sig,) = road.el.findall("signals/signal")
        assert sig.get("type") == ("306" if road.el.get("name") in main else "205")
        # arms run toward the junction: lane -1 approaches it, so the sign faces traffic along s
        assert sig.get("orientation") == "+" and road.link("successor").get("elementType") == "junction"
        assert road.length - _f(sig, "s") < 10.0
        assert sig.find("validity").get("fromLane") == "-1"


@pytest.mark.parametrize("kind", [GeneratedKind.RIGHT_BEFORE_LEFT, *ROUNDABOUTS], ids=lambda k: k.value)
def test_no_priority_records_or_signs(kind: GeneratedKind, maps) -> None:
    root, _ = _parse(maps[kind])
    assert not root.findall("junction/priority")
    assert not root.findall("road/signals/signal")


@pytest.mark.parametrize("kind", list(ROUNDABOUTS), ids=lambda k: k.value)
def test_roundabout_arms_evenly_spaced(kind: GeneratedKind, maps) -> None:
    n = ROUNDABOUTS[kind]
    _, roads = _parse(maps[kind])
    arms = [r for r in roads.values() if r.el.get("name").startswith("arm_")]
    assert len(arms) == n
    angles = sorted(math.atan2(r.end.y, r.end.x) % (2 * math.pi) for r in arms)
    gaps = [(b - a) for a, b in zip(angles, [*angles[1:], angles[0] + 2 * math.pi])]
    assert all(abs(g - 2 * math.pi / n) < 1e-9 for g in gaps)
    for r in arms:  # the arm ray passes through the centre
        assert abs(_wrap(r.end.h - math.atan2(r.end.y, r.end.x) - math.pi)) < 1e-9
    params = GenerateParams()
    rings = [r for r in roads.values() if r.el.get("name").startswith("ring_") and r.junction == "-1"]
    assert len(rings) == n
    for r in rings:  # ring lane centre on the ring radius, counter-clockwise
        for contact in ("start", "end"):
            assert abs(math.hypot(*r.lane_centre(-1, contact)) - params.roundabout_radius) < 1e-6
        assert _f(r.geoms[0][0], "curvature") > 0


def test_narrowing_has_one_bidirectional_lane(maps) -> None:
    root, roads = _parse(maps[GeneratedKind.NARROWING])
    lanes = [(r, ln) for r in roads.values() for ln in r.el.iter("lane") if ln.get("type") == "bidirectional"]
    assert len(lanes) == 1
    road, lane = lanes[0]
    # the only non-centre lane of its road, centred on the reference line
    assert [ln.get("id") for ln in road.el.iter("lane")] == ["0", "-1"]
    assert abs(math.hypot(*road.lane_centre(-1, "start")) - math.hypot(road.start.x, road.start.y)) < 1e-9
    assert abs(road.lane_centre(-1, "start")[1] - road.start.y) < 1e-9
    assert abs(road.length - GenerateParams().narrowing_length) < 1e-9
    assert sorted(p.get("id") for p in lane.findall("link/predecessor")) == ["-1", "1"]
    assert sorted(s.get("id") for s in lane.findall("link/successor")) == ["-1", "1"]
    signs = {s.get("type"): (r, s) for r in roads.values() for s in r.el.findall("signals/signal")}
    assert set(signs) == {"308", "208"}
    west, s308 = signs["308"]
    east, s208 = signs["208"]
    assert west.start.x < road.start.x and s308.get("orientation") == "+"  # eastbound drives along s
    assert east.start.x >= road.end.x - 1e-9 and s208.get("orientation") == "-"  # westbound against s
    total = sum(r.length for r in roads.values())
    assert abs(total - GenerateParams().narrowing_road_length) < 1e-9


def test_params_validation() -> None:
    with pytest.raises(ValueError, match="lane_width"):
        GenerateParams(lane_width=-1.0)
    with pytest.raises(ValueError, match="junction_half_size"):
        GenerateParams(junction_half_size=3.0)
    with pytest.raises(ValueError, match="pi/5"):
        GenerateParams(roundabout_junction_half_angle=math.radians(40.0))
    with pytest.raises(ValueError, match="roundabout entry/exit"):
        GenerateParams(roundabout_entry_distance=13.0)
    with pytest.raises(ValueError, match="narrowing_road_length"):
        GenerateParams(narrowing_road_length=40.0)


def test_params_change_the_scene() -> None:
    params = GenerateParams(lane_width=3.0, arm_length=120.0, speed_limit_kmh=30.0)
    text = generate_map(GeneratedKind.MAIN_ROAD, params)
    _, roads = _parse(text)
    assert {r.el.find("type/speed").get("max") for r in roads.values()} == {"30"}
    assert max(math.hypot(r.start.x, r.start.y) for r in roads.values()) == pytest.approx(120.0)


def test_write_map_atomic_and_refuses_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "rbl.xodr"
    assert write_map(GeneratedKind.RIGHT_BEFORE_LEFT, path) == path
    assert path.read_text(encoding="utf-8") == generate_map(GeneratedKind.RIGHT_BEFORE_LEFT)
    with pytest.raises(OutputExistsError):
        write_map(GeneratedKind.NARROWING, path)
    assert path.read_text(encoding="utf-8") == generate_map(GeneratedKind.RIGHT_BEFORE_LEFT)
    write_map(GeneratedKind.NARROWING, path, force=True)
    assert path.read_text(encoding="utf-8") == generate_map(GeneratedKind.NARROWING)
    assert sorted(p.name for p in path.parent.iterdir()) == ["rbl.xodr"]  # no temp file left


@pytest.mark.parametrize("kind", ALL_KINDS, ids=lambda k: k.value)
def test_reads_into_road_network(kind: GeneratedKind, tmp_path: Path) -> None:
    from coopcli.map.opendrive import read_opendrive

    path = write_map(kind, tmp_path / f"{kind.value}.xodr")
    net = read_opendrive(path)
    assert net.lanes
    assert net.frame.origin_lat == pytest.approx(50.78) and net.frame.origin_lon == pytest.approx(6.06)
    approach = [ln for ln in net.lanes.values() if ln.junction_id is None and _toward_centre(ln)]
    assert approach
    for lane in approach:
        assert _reaches(net, lane.id, kind), f"{kind.value}: lane {lane.id} (road {lane.road_id}) has no path on"
    if kind in (GeneratedKind.MAIN_ROAD, GeneratedKind.T_JUNCTION):
        main_roads = {"1", "2"} if kind is GeneratedKind.T_JUNCTION else {"1", "3"}  # east, west arms
        for lane in approach:
            assert lane.sign is (Sign.PRIORITY if lane.road_id in main_roads else Sign.YIELD), lane.id
    if kind is GeneratedKind.NARROWING:
        signs = {ln.road_id: ln.sign for ln in approach if ln.sign is not None}
        assert signs == {"1": Sign.PRIORITY, "3": Sign.YIELD}


def _toward_centre(lane) -> bool:
    return math.hypot(*lane.centerline[-1]) < math.hypot(*lane.centerline[0])


def _reaches(net, start: str, kind: GeneratedKind) -> bool:
    """A successor path from `start` into a junction lane (or, at the narrowing, onto the shared lane)."""
    seen, todo = {start}, [start]
    while todo:
        lane = net.lanes[todo.pop()]
        for s in lane.successors:
            nxt = net.lanes[s]
            if nxt.junction_id is not None or (kind is GeneratedKind.NARROWING and nxt.road_id == "2"):
                return True
            if s not in seen:
                seen.add(s)
                todo.append(s)
    return False


def test_two_lane_roundabout_has_two_ring_lanes_with_entries_and_exits(maps) -> None:
    _, roads = _parse(maps[GeneratedKind.ROUNDABOUT_TWO_LANE])
    params = GenerateParams()
    rings = [r for r in roads.values() if r.el.get("name").startswith("ring_") and r.junction == "-1"]
    assert len(rings) == 4
    for r in rings:  # lane -1 inner, -2 outer, one lane width apart
        inner, outer = (math.hypot(*r.lane_centre(k, "start")) for k in (-1, -2))
        assert abs(inner - (params.two_lane_inner_radius + params.ring_lane_width / 2)) < 1e-6
        assert abs(outer - inner - params.ring_lane_width) < 1e-6
    names = [r.el.get("name") for r in roads.values()]
    for what in ("entry", "exit", "ring_continue"):
        assert sum(n.startswith(what) for n in names) == 8  # 4 arms x 2 ring lanes


def test_roundabout_junction_links_the_roundabout_to_a_t_junction(maps) -> None:
    root, roads = _parse(maps[GeneratedKind.ROUNDABOUT_JUNCTION])
    params = GenerateParams()
    tee = [j for j in root.findall("junction") if j.get("name") == "intersection"]
    assert len(tee) == 1 and len(tee[0].findall("priority")) > 0
    link = roads["1"]  # the roundabout's east arm, linked start to start with the T-junction's west arm
    other = roads[link.link("predecessor").get("elementId")]
    assert other.link("predecessor").get("elementId") == "1"
    assert abs(link.start.x - (params.nearby_junction_distance - params.arm_length)) < 1e-9


@pytest.mark.parametrize("kind", ALL_KINDS, ids=lambda k: k.value)
def test_lanelet2_text_is_deterministic_and_loads(kind: GeneratedKind, tmp_path: Path) -> None:
    import lanelet2

    text = generate_map(kind, fmt="lanelet2")
    assert generate_map(kind, fmt="lanelet2") == text
    path = write_map(kind, tmp_path / f"{kind.value}.osm", fmt="lanelet2")
    assert path.read_text(encoding="utf-8") == text
    root = DET.fromstring(text.encode("utf-8"))
    lanelets = [r for r in root.findall("relation") if any(t.get("v") == "lanelet" for t in r.findall("tag"))]
    tags = [{t.get("k"): t.get("v") for t in r.findall("tag")} for r in lanelets]
    assert {t["one_way"] for t in tags} == ({"yes", "no"} if kind is GeneratedKind.NARROWING else {"yes"})
    ways = {w.get("id"): w for w in root.findall("way")}
    for r in lanelets:  # short, hand-drawn lanelets: two-node bounds
        for m in r.findall("member[@type='way']"):
            assert len(ways[m.get("ref")].findall("nd")) == 2
    regs = [{t.get("k"): t.get("v") for t in r.findall("tag")} for r in root.findall("relation")]
    rows = sum(t.get("subtype") == "right_of_way" for t in regs)
    if kind in (GeneratedKind.MAIN_ROAD, GeneratedKind.T_JUNCTION) or kind.value.startswith("roundabout"):
        assert rows > 0
    origin = lanelet2.io.Origin(GenerateParams().origin_lat, GenerateParams().origin_lon)
    lmap, errors = lanelet2.io.loadRobust(str(path), lanelet2.projection.LocalCartesianProjector(origin))
    assert not errors and len(lmap.laneletLayer) == len(lanelets)
