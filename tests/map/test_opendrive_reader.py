"""read_opendrive: real shared maps and small hand-written files as a specification."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from coopcli.map.network import Sign
from coopcli.map.opendrive import looks_like_opendrive, read_opendrive
from coopcli.map.opendrive.lanes import SAMPLE_STEP

SHARED = Path(__file__).parents[2].parent / "shared/maps"
XODR = sorted((SHARED / "opendrive").glob("*/*.xodr"))
needs_shared = pytest.mark.skipif(not XODR, reason="../shared/maps not present")


# ---------------------------------------------------------------- hand-written files


def lane(lid: int, width: str = '<width sOffset="0" a="3" b="0" c="0" d="0"/>', type_: str = "driving", link: str = "", extra: str = "", attrs: str = "") -> str:
    return f'<lane id="{lid}" type="{type_}" level="false" {attrs}><link>{link}</link>{width}{extra}</lane>'


def section(s: float, right: str = "", left: str = "") -> str:
    out = f'<laneSection s="{s}">'
    if left:
        out += f"<left>{left}</left>"
    out += '<center><lane id="0" type="none" level="false"/></center>'
    if right:
        out += f"<right>{right}</right>"
    return out + "</laneSection>"


def road(rid: str, length: float, sections: str, *, geometry: str = "<line/>", x: float = 0.0, y: float = 0.0, hdg: float = 0.0,
         junction: str = "-1", link: str = "", extra: str = "", lanes_extra: str = "", attrs: str = "") -> str:
    return (
        f'<road name="r{rid}" length="{length}" id="{rid}" junction="{junction}" {attrs}><link>{link}</link>{extra}'
        f'<planView><geometry s="0" x="{x}" y="{y}" hdg="{hdg}" length="{length}">{geometry}</geometry></planView>'
        f"<lanes>{lanes_extra}{sections}</lanes></road>"
    )


def xodr(tmp_path: Path, body: str, header: str = "", name: str = "t.xodr") -> Path:
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?>\n<OpenDRIVE><header revMajor="1" revMinor="6">{header}</header>{body}</OpenDRIVE>')
    return p


def two_way(rid: str = "1", length: float = 20.0, **kw) -> str:
    return road(rid, length, section(0.0, right=lane(-1), left=lane(1)), **kw)


def test_lane_width_polynomial_and_sample_spacing(tmp_path):
    w1 = '<width sOffset="0" a="3" b="0.05" c="0" d="0"/>'
    w2 = '<width sOffset="0" a="2" b="0" c="0.001" d="0"/>'
    p = xodr(tmp_path, road("1", 20.3, section(0.0, right=lane(-1, w1) + lane(-2, w2))))
    net = read_opendrive(p)
    l1, l2 = net.lanes["1/0/-1"], net.lanes["1/0/-2"]
    s = l1.centerline[:, 0]  # straight reference line along x: x == s
    np.testing.assert_allclose(l1.centerline[:, 1], -(3 + 0.05 * s) / 2, atol=1e-9)
    np.testing.assert_allclose(l2.centerline[:, 1], -(3 + 0.05 * s) - (2 + 0.001 * s**2) / 2, atol=1e-9)
    np.testing.assert_allclose(l2.width, 2 + 0.001 * s**2, atol=1e-9)
    assert s[0] == 0.0 and s[-1] == pytest.approx(20.3)  # section ends included
    assert np.max(np.diff(s)) <= SAMPLE_STEP + 1e-9


def test_width_soffset_is_relative_to_its_section(tmp_path):
    sec2 = section(10.0, right=lane(-1, '<width sOffset="0" a="3" b="0" c="0" d="0"/><width sOffset="5" a="3" b="0.1" c="0" d="0"/>'))
    p = xodr(tmp_path, road("1", 20.0, section(0.0, right=lane(-1, link='<successor id="-1"/>')) + sec2))
    l = read_opendrive(p).lanes["1/1/-1"]
    x, y = l.centerline.T
    expected = np.where(x < 15.0, 3.0, 3.0 + 0.1 * (x - 15.0))
    np.testing.assert_allclose(-2 * y, expected, atol=1e-9)


def test_lane_offset_shifts_lanes_along_the_normal(tmp_path):
    offset = '<laneOffset s="0" a="1" b="0.05" c="0" d="0"/><laneOffset s="10" a="1.5" b="0" c="0" d="0"/>'
    p = xodr(tmp_path, road("1", 20.0, section(0.0, right=lane(-1), left=lane(1)), lanes_extra=offset, hdg=np.pi / 2))
    net = read_opendrive(p)
    right = net.lanes["1/0/-1"].centerline
    s = right[:, 1]  # heading north: y == s, the left normal points to -x
    t_ref = np.where(s < 10.0, 1 + 0.05 * s, 1.5)
    np.testing.assert_allclose(-right[:, 0], t_ref - 1.5, atol=1e-9)
    left = net.lanes["1/0/1"].centerline[::-1]  # left lane runs against s
    np.testing.assert_allclose(-left[:, 0], np.where(left[:, 1] < 10.0, 1 + 0.05 * left[:, 1], 1.5) + 1.5, atol=1e-9)


def test_border_records_give_outer_border_t_directly(tmp_path):
    b1 = '<border sOffset="0" a="-3.5" b="0" c="0" d="0"/>'
    b2 = '<border sOffset="0" a="-6" b="-0.1" c="0" d="0"/>'
    p = xodr(tmp_path, road("1", 10.0, section(0.0, right=lane(-1, b1) + lane(-2, b2))))
    net = read_opendrive(p)
    l1, l2 = net.lanes["1/0/-1"], net.lanes["1/0/-2"]
    x = l2.centerline[:, 0]
    np.testing.assert_allclose(l1.centerline[:, 1], -1.75)
    np.testing.assert_allclose(l1.width, 3.5)
    np.testing.assert_allclose(l2.centerline[:, 1], (-3.5 + (-6 - 0.1 * x)) / 2, atol=1e-9)
    np.testing.assert_allclose(l2.width, 2.5 + 0.1 * x, atol=1e-9)


def test_direction_of_travel_rht_and_lht(tmp_path):
    p = xodr(tmp_path, two_way("1") + two_way("2", y=50.0, attrs='rule="LHT"'))
    net = read_opendrive(p)
    assert np.diff(net.lanes["1/0/-1"].centerline[:, 0]).min() > 0  # right lane along s
    assert np.diff(net.lanes["1/0/1"].centerline[:, 0]).max() < 0  # left lane against s
    assert np.diff(net.lanes["2/0/-1"].centerline[:, 0]).max() < 0  # LHT flips
    assert np.diff(net.lanes["2/0/1"].centerline[:, 0]).min() > 0
    assert net.lanes["1/0/-1"].road_id == "1" and net.lanes["1/0/-1"].junction_id is None


@pytest.mark.parametrize("spec", [{"type_": "bidirectional"}, {"attrs": 'direction="both"'}], ids=["type", "direction_both"])
def test_bidirectional_lane_gives_two_opposite_lanes(tmp_path, spec):
    lane_xml = lane(-1, **spec)  # the two spellings (OpenDRIVE <=1.6 type, 1.7 attribute) of a shared lane
    net = read_opendrive(xodr(tmp_path, road("1", 15.0, section(0.0, right=lane_xml))))
    a, b = net.lanes["1/0/-1"], net.lanes["1/0/-1~"]
    assert a.opposite_of == b.id and b.opposite_of == a.id
    np.testing.assert_allclose(a.centerline, b.centerline[::-1])
    assert a.centerline[-1, 0] > a.centerline[0, 0]  # the plain id keeps its side's direction


def test_short_sections_are_skipped_but_connect_through(tmp_path):
    secs = (
        section(0.0, right=lane(-1, link='<successor id="-1"/>'))
        + section(10.0, right=lane(-1, link='<predecessor id="-1"/><successor id="-2"/>'))
        + section(10.1, right=lane(-1, type_="sidewalk") + lane(-2, link='<predecessor id="-1"/>'))
    )
    net = read_opendrive(xodr(tmp_path, road("1", 20.0, secs)))
    assert set(net.lanes) == {"1/0/-1", "1/2/-2"}
    assert net.lanes["1/0/-1"].successors == ("1/2/-2",)


def _junction_net(contact_point_end: bool) -> str:
    """Road A (east-bound, ends at the junction) -> connecting road C -> road B.

    With contact_point_end, C is drawn from B back to A and traversed against s (its lane 1).
    """
    a = road("A", 10.0, section(0.0, right=lane(-1), left=lane(1)), link='<successor elementType="junction" elementId="J"/>')
    b = road("B", 10.0, section(0.0, right=lane(-1), left=lane(1)), x=14.0, link='<predecessor elementType="junction" elementId="J"/>')
    if contact_point_end:
        c = road("C", 4.0, section(0.0, left=lane(1, link='<predecessor id="-1"/><successor id="-1"/>')), x=14.0, hdg=np.pi, junction="J",
                 link='<predecessor elementType="road" elementId="B" contactPoint="start"/><successor elementType="road" elementId="A" contactPoint="end"/>')
        con = '<connection id="0" incomingRoad="A" connectingRoad="C" contactPoint="end"><laneLink from="-1" to="1"/></connection>'
    else:
        c = road("C", 4.0, section(0.0, right=lane(-1, link='<predecessor id="-1"/><successor id="-1"/>')), x=10.0, junction="J",
                 link='<predecessor elementType="road" elementId="A" contactPoint="end"/><successor elementType="road" elementId="B" contactPoint="start"/>')
        con = '<connection id="0" incomingRoad="A" connectingRoad="C" contactPoint="start"><laneLink from="-1" to="-1"/></connection>'
    con += '<connection id="1" incomingRoad="A" connectingRoad="Z" contactPoint="start"><laneLink from="-1" to="-1"/></connection>'
    return a + b + c + f'<junction id="J" name="cross">{con}<priority high="A" low="B"/><priority high="A" low="nope"/></junction>'


@pytest.mark.parametrize("cp_end", [False, True])
def test_junction_connections_incl_reversed_connecting_road(tmp_path, cp_end):
    net = read_opendrive(xodr(tmp_path, _junction_net(cp_end)))
    c_lane = "C/0/1" if cp_end else "C/0/-1"
    assert net.lanes["A/0/-1"].successors == (c_lane,)
    assert net.lanes[c_lane].successors == ("B/0/-1",)
    assert net.lanes[c_lane].junction_id == "J"
    assert net.junctions["J"].lane_ids == (c_lane,) and net.junctions["J"].name == "cross"
    # the lane of C ends where B begins
    np.testing.assert_allclose(net.lanes[c_lane].centerline[-1], net.lanes["B/0/-1"].centerline[0], atol=1e-9)
    # the link to unknown road Z and the priority with an unknown road are dropped, not fatal
    (rule,) = net.priority_rules
    assert set(rule.high) == {"A/0/-1", "A/0/1"} and set(rule.low) == {"B/0/-1", "B/0/1"}
    assert rule.source == "opendrive_priority"


def test_road_to_road_links_with_contact_points(tmp_path):
    a = road("A", 10.0, section(0.0, right=lane(-1, link='<successor id="1"/>'), left=lane(1, link='<successor id="-1"/>')),
             link='<successor elementType="road" elementId="B" contactPoint="end"/>')
    # B is drawn from x=20 back to x=10: its end touches A's end
    b = road("B", 10.0, section(0.0, right=lane(-1, link='<successor id="1"/>'), left=lane(1, link='<successor id="-1"/>')), x=20.0, hdg=np.pi,
             link='<successor elementType="road" elementId="A" contactPoint="end"/><predecessor elementType="road" elementId="missing"/>')
    net = read_opendrive(xodr(tmp_path, a + b))
    assert net.lanes["A/0/-1"].successors == ("B/0/1",)
    assert net.lanes["B/0/-1"].successors == ("A/0/1",)


@pytest.mark.parametrize(
    "speed,expected",
    [('max="50" unit="km/h"', 50 / 3.6), ('max="50" unit="kmh"', 50 / 3.6), ('max="40" unit="mph"', 17.88), ('max="13" unit="m/s"', 13.0),
     ('max="13"', 13.0), ('max="no limit" unit="km/h"', None), ('max="undefined"', None)],
)
def test_road_type_speed_units(tmp_path, speed, expected):
    net = read_opendrive(xodr(tmp_path, two_way(extra=f'<type s="0" type="town"><speed {speed}/></type>')))
    got = net.lanes["1/0/-1"].speed_limit
    assert got is None if expected is None else got == pytest.approx(expected, abs=0.005)


def test_lane_speed_record_overrides_road_type(tmp_path):
    r = road("1", 20.0, section(0.0, right=lane(-1, extra='<speed sOffset="0" max="30" unit="km/h"/>'), left=lane(1)),
             extra='<type s="0" type="town"><speed max="50" unit="km/h"/></type>')
    net = read_opendrive(xodr(tmp_path, r))
    assert net.lanes["1/0/-1"].speed_limit == pytest.approx(30 / 3.6)
    assert net.lanes["1/0/1"].speed_limit == pytest.approx(50 / 3.6)


def test_signals_and_signal_references_by_orientation(tmp_path):
    sig = (
        '<signals><signal id="s1" s="18" t="-3" type="206" orientation="+" dynamic="no"/>'
        '<signal id="s2" s="2" t="3" type="205" orientation="-" dynamic="no"/>'
        '<signal id="s3" s="5" t="3" type="274" orientation="-" dynamic="no"/></signals>'
    )
    ref = '<signals><signalReference id="s1" s="1" t="0" orientation="none"/></signals>'
    r1 = road("1", 20.0, section(0.0, right=lane(-1), left=lane(1)), extra=sig)
    r2 = road("2", 20.0, section(0.0, right=lane(-1), left=lane(1)), y=30.0, extra=ref)
    r3 = road("3", 20.0, section(0.0, right=lane(-1), left=lane(1)), y=60.0, extra='<signals><signal id="p" s="1" t="0" type="306" orientation="+"/></signals>')
    net = read_opendrive(xodr(tmp_path, r1 + r2 + r3))
    assert net.lanes["1/0/-1"].sign is Sign.STOP
    assert net.lanes["1/0/1"].sign is Sign.YIELD
    assert net.lanes["2/0/-1"].sign is Sign.STOP and net.lanes["2/0/1"].sign is Sign.STOP
    assert net.lanes["3/0/-1"].sign is Sign.PRIORITY and net.lanes["3/0/1"].sign is None


def test_only_drivable_lanes_become_lanes(tmp_path):
    lanes = lane(-1) + lane(-2, type_="sidewalk") + lane(-3, type_="onRamp") + lane(-4, type_="parking")
    net = read_opendrive(xodr(tmp_path, road("1", 10.0, section(0.0, right=lanes))))
    assert set(net.lanes) == {"1/0/-1", "1/0/-3"}
    np.testing.assert_allclose(net.lanes["1/0/-3"].centerline[:, 1], -7.5)  # non-drivable widths still count


def test_offset_and_geo_reference(tmp_path):
    header = "<geoReference><![CDATA[+proj=tmerc +lat_0=50.5 +lon_0=6.25 +geoidgrids=not_installed.gtx +no_defs]]></geoReference>"
    net = read_opendrive(xodr(tmp_path, two_way(), header=header), offset=(100.0, -5.0))
    assert net.frame.origin_lat == 50.5 and net.frame.origin_lon == 6.25
    assert net.frame.offset == (100.0, -5.0) and "+proj=tmerc" in net.frame.proj
    np.testing.assert_allclose(net.lanes["1/0/-1"].centerline[0], [100.0, -6.5])
    bad = read_opendrive(xodr(tmp_path, two_way(), header="<geoReference>not a proj string</geoReference>", name="b.xodr"))
    assert bad.frame.proj == "not a proj string" and bad.frame.origin_lat is None


def test_network_metadata(tmp_path):
    net = read_opendrive(xodr(tmp_path, two_way(), name="my_map.xodr"))
    assert net.source_format == "opendrive" and net.name == "my_map"


def test_looks_like_opendrive():
    assert looks_like_opendrive(b'<?xml version="1.0"?>\n<OpenDRIVE>\n<header/>')
    assert looks_like_opendrive(b'<?xml version="1.0"?><!-- c --><OpenDRIVE xmlns="x">')
    assert not looks_like_opendrive(b'<?xml version="1.0"?><osm version="0.6">')
    assert not looks_like_opendrive(b"\x89PNG\r\n")


# ---------------------------------------------------------------- the shared real maps


@needs_shared
@pytest.mark.parametrize("path", XODR, ids=[p.stem for p in XODR])
def test_every_shared_map_parses_without_dangling_successors(path):
    net = read_opendrive(path)
    assert net.lanes and net.source_format == "opendrive" and net.name == path.stem
    for l in net.lanes.values():
        assert all(s in net.lanes for s in l.successors)
        assert l.centerline.shape[0] >= 2 and np.all(np.isfinite(l.centerline))
        assert np.max(np.linalg.norm(np.diff(l.centerline, axis=0), axis=1)) <= SAMPLE_STEP + 1e-6
    # most joins are tight: lane ends meet their successors' starts
    gaps = [np.linalg.norm(l.centerline[-1] - net.lanes[s].centerline[0]) for l in net.lanes.values() for s in l.successors]
    assert gaps and np.median(gaps) < 0.2
    for j in net.junctions.values():
        assert all(net.lanes[i].junction_id == j.id for i in j.lane_ids)


@needs_shared
def test_bendplatz_junction_lanes_are_connected_and_prioritised():
    net = read_opendrive(SHARED / "opendrive/ind/bendplatz.xodr")
    pred = net.predecessors()
    junction_lanes = [l for l in net.lanes.values() if l.junction_id is not None]
    assert junction_lanes
    for l in junction_lanes:
        assert l.successors and pred[l.id], l.id
    assert net.priority_rules and all(r.high and r.low for r in net.priority_rules)


@needs_shared
def test_heckstrasse_has_its_five_priority_records():
    net = read_opendrive(SHARED / "opendrive/ind/heckstrasse.xodr")
    assert len(net.priority_rules) == 5
    assert all(r.source == "opendrive_priority" for r in net.priority_rules)


@needs_shared
def test_rdb1_speeds_are_40_mph():
    net = read_opendrive(SHARED / "opendrive/opendd/rdb1.xodr")
    limits = {round(l.speed_limit, 2) for l in net.lanes.values() if l.speed_limit is not None}
    assert limits == {17.88}


@needs_shared
def test_town03_geo_reference_origin():
    net = read_opendrive(SHARED / "opendrive/carla/Town03.xodr")
    assert net.frame.origin_lat == 49.0 and net.frame.origin_lon == 8.0
    assert sum(1 for l in net.lanes.values() if l.opposite_of) > 0  # its bidirectional lanes
