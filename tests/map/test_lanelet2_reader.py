"""Lanelet2 reader: the Lanelet2 example map and a small hand-written map as the specification."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pyproj
import pytest

from coopcli.errors import MapContentError, MapFormatError
from coopcli.map.lanelet2_reader import looks_like_lanelet2, read_lanelet2
from coopcli.map.network import FrameKind, Sign

EXAMPLE = Path(__file__).resolve().parents[2].parent / "shared/maps/lanelet2/mapping_example.osm"
EXAMPLE_ORIGIN = (49.0, 8.4)


@pytest.fixture(scope="module")
def example():
    if not EXAMPLE.is_file():
        pytest.skip(f"{EXAMPLE} not present")
    return read_lanelet2(EXAMPLE, origin=EXAMPLE_ORIGIN)


# --- the Lanelet2 example map (Karlsruhe) -------------------------------------------------------


def test_example_is_in_a_local_metric_frame_near_the_origin(example):
    xy = np.concatenate([lane.centerline for lane in example.lanes.values()])
    assert np.abs(xy).max() < 6000.0  # a few km around (49.0, 8.4), not Mercator-scaled
    assert example.frame.kind is FrameKind.LOCAL
    assert (example.frame.origin_lat, example.frame.origin_lon) == EXAMPLE_ORIGIN
    assert example.source_format == "lanelet2"
    assert example.name == "mapping_example"


def test_example_lanes_are_drivable_lanelets_with_sane_widths(example):
    assert 300 <= len(example.lanes) <= 2 * 371
    widths = np.concatenate([lane.width for lane in example.lanes.values()])
    assert np.all(widths >= 0.0)  # 0 only where a lanelet's bounds meet (tapering lanes)
    assert np.mean(widths < 0.5) < 0.01
    assert np.mean((widths > 2.0) & (widths < 6.0)) > 0.75
    assert 3.0 < np.median(widths) < 5.0


def test_example_successors_are_consistent(example):
    n_links = 0
    for lane in example.lanes.values():
        for succ in lane.successors:
            assert succ in example.lanes
            gap = np.linalg.norm(lane.centerline[-1] - example.lanes[succ].centerline[0])
            assert gap < 0.5, (lane.id, succ, gap)
            n_links += 1
    assert n_links > len(example.lanes) // 2


def test_example_bidirectional_lanelets_have_reversed_twins(example):
    twins = [lane for lane in example.lanes.values() if lane.id.endswith("~")]
    assert twins
    for twin in twins:
        fwd = example.lanes[twin.id[:-1]]
        assert twin.opposite_of == fwd.id and fwd.opposite_of == twin.id
        np.testing.assert_allclose(twin.centerline, fwd.centerline[::-1])
        assert twin.road_id == fwd.road_id


def test_example_speed_limits_in_mps(example):
    limits = {lane.speed_limit for lane in example.lanes.values()}
    assert None not in limits
    assert all(5.0 < v < 40.0 for v in limits)
    assert any(abs(v - 50 / 3.6) < 1e-6 for v in limits)  # urban default 50 km/h


def test_example_right_of_way_rules_and_signs(example):
    rules = example.priority_rules
    assert len(rules) == 2
    for rule in rules:
        assert rule.source == "lanelet2_right_of_way"
        assert rule.high and rule.low and not set(rule.high) & set(rule.low)
        assert all(k in example.lanes for k in rule.high + rule.low)
    signs = {k: lane.sign for k, lane in example.lanes.items() if lane.sign is not None}
    assert Sign.YIELD in signs.values() and Sign.PRIORITY in signs.values()
    low = {k for r in rules for k in r.low}
    assert all(signs.get(k) in (Sign.YIELD, None) for k in low)


def test_example_is_plain_values_and_pickles(example):
    clone = pickle.loads(pickle.dumps(example))
    assert clone.lanes.keys() == example.lanes.keys()


def test_example_utm_projection_records_zone():
    net = read_lanelet2(EXAMPLE, origin=EXAMPLE_ORIGIN, projection="utm", offset=(-450_000.0, -5_420_000.0))
    assert net.frame.kind is FrameKind.UTM and net.frame.utm_zone == 32
    assert net.frame.offset == (-450_000.0, -5_420_000.0)
    xy = np.concatenate([lane.centerline for lane in net.lanes.values()])
    # Karlsruhe is near E 456 km, N 5428 km in zone 32
    assert np.all(np.abs(xy - [6_000.0, 8_000.0]) < 6_000.0)


def test_wrong_origin_fails_naming_the_distance():
    with pytest.raises(MapContentError, match=r"km"):
        read_lanelet2(EXAMPLE, origin=(0.0, 0.0))


def test_missing_origin_fails_with_the_option_to_pass():
    with pytest.raises(MapContentError, match=r"--origin LAT,LON"):
        read_lanelet2(EXAMPLE, origin=None)


def test_sniffing_tells_lanelet2_from_plain_osm_and_other_files():
    assert looks_like_lanelet2(EXAMPLE.read_bytes()[:65536])
    assert looks_like_lanelet2(_small_map_osm().encode())
    plain = (
        b"<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='osmium'>\n"
        b"<node id='1' lat='49.0' lon='8.4' changeset='5' uid='7'/>\n"
        b"<way id='2'><nd ref='1'/><tag k='highway' v='residential'/><tag k='name' v='X'/></way>\n</osm>\n"
    )
    assert not looks_like_lanelet2(plain)
    assert not looks_like_lanelet2(b"<?xml version='1.0'?><OpenDRIVE><header/></OpenDRIVE>")
    assert not looks_like_lanelet2(b"SQLite format 3\x00")


# --- a small hand-written map ---------------------------------------------------------------------

ORIGIN = (49.0, 8.4)
# azimuthal equidistant around ORIGIN: within 150 m it matches a local Cartesian frame to < 1 mm
_TO_LATLON = pyproj.Transformer.from_crs(
    pyproj.CRS.from_proj4(f"+proj=aeqd +lat_0={ORIGIN[0]} +lon_0={ORIGIN[1]} +ellps=WGS84 +units=m"),
    "EPSG:4326",
    always_xy=True,
)


def _ll(x: float, y: float) -> tuple[float, float]:
    """(lat, lon) [deg] of local (x east, y north) [m] around ORIGIN."""
    lon, lat = _TO_LATLON.transform(x, y)
    return lat, lon


def _small_map_osm() -> str:
    """Two one-way lanelets A (x 0..50) -> B (x 50..100) going east, 3.5 m wide; a bidirectional
    lanelet C (x 100..150) after B; and a footpath lanelet that vehicles may not use."""
    nodes = {}
    nid = 0

    def node(x, y):
        nonlocal nid
        nid -= 1
        nodes[nid] = _ll(x, y)
        return nid

    left = [node(x, 1.75) for x in (0, 50, 100, 150)]
    right = [node(x, -1.75) for x in (0, 50, 100, 150)]
    walk_l = [node(x, 6.0) for x in (0, 50)]
    walk_r = [node(x, 4.0) for x in (0, 50)]
    ways = {
        -101: ([left[0], left[1]], "line_thin", "solid"),
        -102: ([right[0], right[1]], "curbstone", None),
        -103: ([left[1], left[2]], "line_thin", "solid"),
        -104: ([right[1], right[2]], "curbstone", None),
        -105: ([left[2], left[3]], "line_thin", "dashed"),
        -106: ([right[2], right[3]], "line_thin", "dashed"),
        -107: (walk_l, "curbstone", None),
        -108: (walk_r, "curbstone", None),
    }
    lanelets = {
        -201: (-101, -102, "road", "yes"),
        -202: (-103, -104, "road", "yes"),
        -203: (-105, -106, "road", "no"),
        -204: (-107, -108, "walkway", "yes"),
    }
    out = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='coop-test'>"]
    for i, (lat, lon) in nodes.items():
        out.append(f"  <node id='{i}' visible='true' version='1' lat='{lat:.11f}' lon='{lon:.11f}' />")
    for i, (refs, typ, sub) in ways.items():
        out.append(f"  <way id='{i}' visible='true' version='1'>")
        out += [f"    <nd ref='{r}' />" for r in refs]
        out.append(f"    <tag k='type' v='{typ}' />")
        if sub:
            out.append(f"    <tag k='subtype' v='{sub}' />")
        out.append("  </way>")
    for i, (lw, rw, sub, one_way) in lanelets.items():
        out += [
            f"  <relation id='{i}' visible='true' version='1'>",
            f"    <member type='way' ref='{lw}' role='left' />",
            f"    <member type='way' ref='{rw}' role='right' />",
            "    <tag k='location' v='urban' />",
            f"    <tag k='one_way' v='{one_way}' />",
            f"    <tag k='subtype' v='{sub}' />",
            "    <tag k='type' v='lanelet' />",
            "  </relation>",
        ]
    out.append("</osm>")
    return "\n".join(out) + "\n"


@pytest.fixture()
def small_map(tmp_path):
    path = tmp_path / "small.osm"
    path.write_text(_small_map_osm())
    return path


def test_small_map_lanes_and_successors(small_map):
    net = read_lanelet2(small_map, origin=ORIGIN)
    # the walkway is not a vehicle lane; the bidirectional lanelet gives two lanes
    assert set(net.lanes) == {"-201", "-202", "-203", "-203~"}
    assert net.lanes["-201"].successors == ("-202",)
    assert net.lanes["-202"].successors == ("-203",)
    assert net.lanes["-203"].successors == ()
    assert net.lanes["-203~"].successors == ()  # nothing drivable westward beyond B's one-way start
    assert net.lanes["-203"].opposite_of == "-203~" and net.lanes["-203~"].opposite_of == "-203"
    assert net.lanes["-201"].opposite_of is None


def test_small_map_geometry_width_and_speed(small_map):
    net = read_lanelet2(small_map, origin=ORIGIN, offset=(10.0, -5.0))
    a = net.lanes["-201"]
    np.testing.assert_allclose(a.centerline[0], [10.0, -5.0], atol=0.01)
    np.testing.assert_allclose(a.centerline[-1], [60.0, -5.0], atol=0.01)
    np.testing.assert_allclose(a.width, 3.5, atol=0.02)
    assert a.road_id == "-201"
    assert abs(a.speed_limit - 50 / 3.6) < 1e-9  # German urban default
    rev = net.lanes["-203~"]
    assert rev.centerline[0, 0] > rev.centerline[-1, 0]  # driven westward
    assert net.frame.offset == (10.0, -5.0)


def test_map_without_lanelets_fails(tmp_path):
    path = tmp_path / "plain.osm"
    path.write_text(
        "<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6'>\n"
        "  <node id='-1' lat='49.0' lon='8.4' />\n  <node id='-2' lat='49.001' lon='8.4' />\n"
        "  <way id='-3'><nd ref='-1' /><nd ref='-2' /><tag k='highway' v='residential' /></way>\n</osm>\n"
    )
    with pytest.raises(MapContentError, match="no lanelet"):
        read_lanelet2(path, origin=ORIGIN)


def test_unloadable_file_fails_with_format_error(tmp_path):
    path = tmp_path / "broken.osm"
    path.write_text("<osm version='0.6'><node id='1' lat='49.0'")
    with pytest.raises(MapFormatError, match="not well-formed XML"):
        read_lanelet2(path, origin=ORIGIN)
    with pytest.raises(MapFormatError, match="not found"):
        read_lanelet2(tmp_path / "missing.osm", origin=ORIGIN)
