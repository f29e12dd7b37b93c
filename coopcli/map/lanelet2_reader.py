"""Read a Lanelet2 OSM map into a `RoadNetwork` with the official `lanelet2` package.

Steps: check and repair the file (`lanelet2_repair`; lanelet2 crashes on lanelets it loads with
errors) -> in a child process (`isolated`): load (projector from `origin`) -> check the origin fits
-> traffic rules and routing graph (German rules, vehicle participant) -> one `Lane` per drivable
lanelet direction -> right-of-way rules, signs and traffic lights from the regulatory elements ->
plain values only (lanelet2 objects cannot be pickled and never leave the child).

Choices (and why):
- Projection: `LocalCartesianProjector` around `origin` for `projection="local"` (metric, no scale
  error; Lanelet2's default spherical Mercator distorts lengths by 1/cos(lat)), or `UtmProjector`
  without offset for `"utm"` (full easting/northing, zone in the frame).
- An origin is required: Lanelet2 files store lat/lon, and datasets use different origins
  (INTERACTION maps: 0,0; the Lanelet2 example map: 49.0,8.4). Guessing would silently misplace maps.
- Lanes: a lanelet becomes a lane if the vehicle rules let a vehicle pass it in its drawn direction;
  if they also let it pass inverted (`one_way=no`), a reversed twin `f"{id}~"` is added and both carry
  `opposite_of`. Successors come from `RoutingGraph.following` (no lane changes).
- Width at each centerline point: distance to the left bound plus distance to the right bound.
- Speed limit: `speedLimit(...).speedLimit` is in km/h in the Python binding; stored as m/s.
- Signs: `TrafficSign` elements on the lanelets that refer to them; signs referenced by a
  `RightOfWay` element (de205/de206 on its yield lanelets, de301/de306 on its right-of-way lanelets);
  `AllWayStop` gives STOP on all its lanelets. When several apply, the most restrictive wins
  (STOP > YIELD > PRIORITY). Signs found through map-oriented usages (TrafficSign, AllWayStop) are set
  on the drawn direction only.
- Traffic lights: lanelets that refer to a `TrafficLight` element (drawn direction) are listed in
  `RoadNetwork.traffic_lights`, so the importer can refuse a signalized scene.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
import tempfile
from pathlib import Path

import numpy as np

from coopcli.errors import MapContentError, MapFormatError
from coopcli.geometry.polyline import arc_length, drop_duplicates, project
from coopcli.map.isolated import ChildCrashed, call_isolated
from coopcli.map.lanelet2_repair import repair_osm, residual_repairs
from coopcli.map.network import FrameKind, Lane, MapFrame, MapRepair, PriorityRule, RoadNetwork, Sign

log = logging.getLogger(__name__)

MAX_ORIGIN_DISTANCE = 20_000.0  # [m] farthest a projected node may lie from the origin
KMH_TO_MPS = 1.0 / 3.6
REVERSED_SUFFIX = "~"  # id suffix of the reversed twin of a bidirectional lanelet

_SIGN_RANK = {Sign.STOP: 3, Sign.YIELD: 2, Sign.PRIORITY: 1}

# --- content sniffing -------------------------------------------------------------------------

_OSM_ROOT = re.compile(rb"<osm[\s>]")
_LANELET_TAG = re.compile(rb"""k\s*=\s*["']type["']\s+v\s*=\s*["']lanelet["']""")
# way tags only Lanelet2 maps use (plain OSM uses highway=..., building=..., ...)
_LANELET2_WAY_TAG = re.compile(
    rb"""k\s*=\s*["']type["']\s+v\s*=\s*["'](line_thin|line_thick|curbstone|road_border|virtual|"""
    rb"""stop_line|traffic_sign|traffic_light|pedestrian_marking|zebra_marking|bike_marking)["']"""
)
_LANELET2_GENERATOR = re.compile(rb"""generator\s*=\s*["'][^"']*lanelet""", re.IGNORECASE)
_PLAIN_OSM_TAG = re.compile(rb"""k\s*=\s*["'](highway|building|amenity|landuse|name|addr:[a-z]+)["']""")


def looks_like_lanelet2(head: bytes) -> bool:
    """Whether the first bytes of a file look like a Lanelet2 OSM map.

    True for an OSM XML document (`<osm` root) with Lanelet2 evidence: a relation tagged
    `type=lanelet`, Lanelet2 line-string tags (`type=line_thin`, `curbstone`, ...), or a Lanelet2
    generator. False for non-OSM content and for an OSM file whose head shows only plain OSM tags
    (`highway=`, `building=`, ...). An OSM head without tags either way (only nodes seen so far;
    relations come last in OSM files) counts as Lanelet2, so the reader can tell later.
    """
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if not _OSM_ROOT.search(text[:4096]):
        return False
    if _LANELET_TAG.search(text) or _LANELET2_WAY_TAG.search(text) or _LANELET2_GENERATOR.search(text):
        return True
    return not _PLAIN_OSM_TAG.search(text)


# --- reading ----------------------------------------------------------------------------------


def read_lanelet2(
    path: Path,
    *,
    origin: tuple[float, float] | None,
    projection: str = "local",
    offset: tuple[float, float] = (0.0, 0.0),
) -> RoadNetwork:
    """Read a Lanelet2 OSM file into a `RoadNetwork` (metres in the chosen frame, speeds in m/s).

    origin: (lat, lon) [deg] of the projection; required. projection: "local" (local Cartesian
    around origin) or "utm" (UTM easting/northing of origin's zone). offset: (dx, dy) [m] added to
    every coordinate. Faults of the file are repaired or their elements dropped first
    (`lanelet2_repair`) and listed in `RoadNetwork.repairs`; lanelet2 itself runs in a child
    process, so a crash in it is an error, not the end of the caller.
    Raises MapContentError for a missing or unfitting origin or a map without drivable lanelets,
    MapFormatError for a file lanelet2 cannot load (or crashes on).
    """
    path = Path(path)
    where = str(path)
    if origin is None:
        raise MapContentError(
            "a Lanelet2 map needs its projection origin: pass --origin LAT,LON "
            "(INTERACTION maps use 0,0; the Lanelet2 example map 49.0,8.4)",
            path=where,
        )
    lat, lon = (float(v) for v in origin)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise MapContentError(f"origin ({lat}, {lon}) is not a valid LAT,LON in degrees", path=where)
    if projection not in ("local", "utm"):
        raise MapContentError(f"unknown projection {projection!r}: use 'local' or 'utm'", path=where)
    if not path.is_file():
        raise MapFormatError("file not found", path=where)
    try:
        checked = repair_osm(path.read_bytes())
    except MapFormatError as e:
        raise MapFormatError(e.message, path=where, where=e.where) from None
    except OSError as e:
        raise MapFormatError(f"cannot read file: {e.strerror or e}", path=where) from None
    with tempfile.TemporaryDirectory(prefix="coop-lanelet2-") as tmp:
        load_path = path
        if checked.data is not None:
            load_path = Path(tmp) / path.name
            load_path.write_bytes(checked.data)
        try:
            net = call_isolated(_read_checked, load_path, where, (lat, lon), projection, tuple(map(float, offset)), checked.names)
        except ChildCrashed as e:
            done = f" after {len(checked.repairs)} repairs of the file" if checked.repairs else ""
            raise MapFormatError(
                f"lanelet2 crashed with {e} while reading this map{done}: the file has a fault coop does not "
                "repair yet; please report it with the file",
                path=where,
            ) from None
    repairs = checked.repairs + net.repairs
    if repairs:
        log.info("%s: %d repairs, first: %s", where, len(repairs), repairs[0])
    return dataclasses.replace(net, name=path.stem, repairs=repairs)


def _read_checked(
    path: Path, where: str, origin: tuple[float, float], projection: str, offset: tuple[float, float], names: dict[int, str]
) -> RoadNetwork:
    """The lanelet2 part of `read_lanelet2`, on a checked file (run in a child process)."""
    import lanelet2  # local import: heavy C++ extension, only needed here

    lat, lon = origin
    projector = _projector(lanelet2, lat, lon, projection)
    lmap, errors = _load(lanelet2, path, projector, where)
    repairs = residual_repairs(errors, names)
    lmap, broken = _without_broken_lanelets(lanelet2, lmap)
    repairs += [MapRepair(f"lanelet {i}", "dropped", "lanelet2 loaded it with an empty or one-point border") for i in broken]

    origin_xy = projector.forward(lanelet2.core.GPSPoint(lat, lon))
    _check_origin_fits(lmap, (origin_xy.x, origin_xy.y), (lat, lon), where)

    rules = lanelet2.traffic_rules.create(
        lanelet2.traffic_rules.Locations.Germany, lanelet2.traffic_rules.Participants.Vehicle
    )
    graph = lanelet2.routing.RoutingGraph(lmap, rules)
    lanes = _lanes(lmap, rules, graph, np.asarray(offset, dtype=float))
    if not lanes:
        raise MapContentError(
            f"no lanelet drivable by vehicles among {len(lmap.laneletLayer)} lanelets "
            "(a plain OSM file without Lanelet2 relations?)",
            path=where,
        )
    rules_out, signs, lights = _regulatory(lanelet2, lmap, lanes)
    lanes = {
        k: (dataclasses.replace(lane, sign=signs[k]) if k in signs else lane) for k, lane in lanes.items()
    }

    if projection == "utm":
        frame = MapFrame(
            kind=FrameKind.UTM,
            proj=f"+proj=utm +zone={_utm_zone(lat, lon)}{' +south' if lat < 0 else ''} +ellps=WGS84",
            origin_lat=lat,
            origin_lon=lon,
            utm_zone=_utm_zone(lat, lon),
            offset=offset,
        )
    else:
        frame = MapFrame(kind=FrameKind.LOCAL, origin_lat=lat, origin_lon=lon, offset=offset)
    return RoadNetwork(
        lanes=lanes,
        priority_rules=tuple(rules_out),
        frame=frame,
        source_format="lanelet2",
        traffic_lights=lights,
        repairs=tuple(repairs),
    )


def _projector(lanelet2, lat: float, lon: float, projection: str):
    orig = lanelet2.io.Origin(lat, lon)
    if projection == "utm":
        # useOffset=False: full UTM easting/northing; throwInPaddingArea=False
        return lanelet2.projection.UtmProjector(orig, False, False)
    return lanelet2.projection.LocalCartesianProjector(orig)


def _load(lanelet2, path: Path, projector, where: str):
    load_robust = getattr(lanelet2.io, "loadRobust", None)
    try:
        if load_robust is not None:
            lmap, errors = load_robust(str(path), projector)
        else:
            lmap, errors = lanelet2.io.load(str(path), projector), []
    except Exception as err:  # lanelet2 raises plain RuntimeError subclasses
        raise MapFormatError(f"lanelet2 cannot load the file: {' '.join(str(err).split())}", path=where) from err
    errors = [str(e) for e in errors]
    if errors and len(lmap.laneletLayer) == 0:
        first = next((e for e in errors if "primitive" in e), errors[0])
        raise MapFormatError(
            f"lanelet2 cannot load the file ({len(errors)} errors), first: {' '.join(first.split())}", path=where
        )
    return lmap, errors


def _without_broken_lanelets(lanelet2, lmap):
    """The map without lanelets whose borders lanelet2 left with fewer than 2 points (its routing
    graph crashes on them; `repair_osm` should have dropped them already), and their ids."""
    broken = [ll.id for ll in lmap.laneletLayer if len(ll.leftBound) < 2 or len(ll.rightBound) < 2]
    if not broken:
        return lmap, []
    keep = [ll for ll in lmap.laneletLayer if ll.id not in set(broken)]
    return lanelet2.core.createMapFromLanelets(keep), broken


def _check_origin_fits(lmap, origin_xy: tuple[float, float], origin: tuple[float, float], where: str) -> None:
    pts = np.array([(p.x, p.y) for p in lmap.pointLayer], dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        raise MapContentError("the map has no nodes", path=where)
    dist = np.linalg.norm(pts - np.asarray(origin_xy), axis=1)
    far = float(dist.max())
    if far > MAX_ORIGIN_DISTANCE:
        raise MapContentError(
            f"origin {origin[0]},{origin[1]} does not fit this map: projected nodes lie up to "
            f"{far / 1000.0:.1f} km from it (nearest {float(dist.min()) / 1000.0:.1f} km, limit "
            f"{MAX_ORIGIN_DISTANCE / 1000.0:.0f} km); pass the map's own --origin LAT,LON",
            path=where,
        )


def _lane_key(ll) -> str:
    return f"{ll.id}{REVERSED_SUFFIX}" if ll.inverted() else str(ll.id)


def _xy(linestring) -> np.ndarray:
    return np.array([(p.x, p.y) for p in linestring], dtype=float).reshape(-1, 2)


def _widths(center: np.ndarray, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Lane width [m] at each centerline point: distance to the left plus to the right bound."""
    widths = np.zeros(len(center))
    for bound in (left, right):
        bound = drop_duplicates(bound)
        if len(bound) < 2:
            widths += np.linalg.norm(center - bound[0], axis=1)
            continue
        _, lateral = project(bound, arc_length(bound), center)
        widths += np.abs(lateral)
    return widths


def _lanes(lmap, rules, graph, offset: np.ndarray) -> dict[str, Lane]:
    # collect geometry first, then successors, so every successor id refers to a lane we keep
    drafts: dict[str, dict] = {}
    for ll in lmap.laneletLayer:
        fwd = bool(rules.canPass(ll))
        inv = ll.invert()
        bwd = bool(rules.canPass(inv))
        if not (fwd or bwd):
            continue
        center = drop_duplicates(_xy(ll.centerline))
        if len(center) < 2:
            log.warning("lanelet %s: degenerate centerline, skipped", ll.id)
            continue
        width = _widths(center, _xy(ll.leftBound), _xy(ll.rightBound))
        for use, oriented, reverse in ((fwd, ll, False), (bwd, inv, True)):
            if not use:
                continue
            key = _lane_key(oriented)
            c = center[::-1] if reverse else center
            w = width[::-1] if reverse else width
            limit = rules.speedLimit(oriented)
            kmh = float(limit.speedLimit)
            drafts[key] = dict(
                id=key,
                centerline=c + offset,
                width=w.copy(),
                speed_limit=kmh * KMH_TO_MPS if math.isfinite(kmh) and kmh > 0 else None,
                road_id=str(ll.id),
                opposite_of=(_lane_key(inv if not reverse else ll) if (fwd and bwd) else None),
                oriented=oriented,
            )
    lanes: dict[str, Lane] = {}
    for key, d in drafts.items():
        succ = []
        for nxt in graph.following(d.pop("oriented"), False):
            k = _lane_key(nxt)
            if k in drafts and k not in succ:
                succ.append(k)
        lanes[key] = Lane(successors=tuple(succ), **d)
    return lanes


def _sign_of(subtype: str) -> Sign | None:
    s = subtype.lower().replace("-", "").replace("_", "")
    if "206" in s or s in ("stop", "usr11"):
        return Sign.STOP
    if "205" in s or s in ("yield", "giveway", "usr12"):
        return Sign.YIELD
    if "301" in s or "306" in s or s in ("priority", "priorityroad"):
        return Sign.PRIORITY
    return None


def _signs_of(linestrings) -> set[Sign]:
    out = set()
    for ls in linestrings:
        attrs = ls.attributes
        sign = _sign_of(str(attrs["subtype"])) if "subtype" in attrs else None
        if sign is not None:
            out.add(sign)
    return out


def _regulatory(lanelet2, lmap, lanes: dict[str, Lane]) -> tuple[list[PriorityRule], dict[str, Sign], dict[str, str]]:
    """Right-of-way rules, signs per lane, and lane -> the `traffic_light` element that controls it."""
    core = lanelet2.core
    rules: list[PriorityRule] = []
    signs: dict[str, Sign] = {}
    lights: dict[str, str] = {}

    def put(key: str, sign: Sign) -> None:
        if key in lanes and (key not in signs or _SIGN_RANK[sign] > _SIGN_RANK[signs[key]]):
            signs[key] = sign

    for reg in lmap.regulatoryElementLayer:
        if isinstance(reg, core.RightOfWay):
            high = tuple(k for k in map(_lane_key, reg.rightOfWayLanelets()) if k in lanes)
            low = tuple(k for k in map(_lane_key, reg.yieldLanelets()) if k in lanes)
            if high and low:
                rules.append(PriorityRule(high=high, low=low, source="lanelet2_right_of_way"))
            params = reg.parameters
            refers = _signs_of(params["refers"]) if "refers" in params else set()
            for sign in refers:
                for key in high if sign is Sign.PRIORITY else low:
                    put(key, sign)
        elif isinstance(reg, core.AllWayStop):
            for ll in reg.lanelets():
                put(_lane_key(ll), Sign.STOP)
        elif isinstance(reg, core.TrafficSign):
            found = _signs_of(reg.trafficSigns())
            sign_type = _sign_of(str(reg.type()))
            if sign_type is not None:
                found.add(sign_type)
            for ll in lmap.laneletLayer.findUsages(reg):
                for sign in found:
                    put(str(ll.id), sign)
        elif isinstance(reg, core.TrafficLight):
            for ll in lmap.laneletLayer.findUsages(reg):
                if str(ll.id) in lanes:  # the drawn direction, as for signs
                    lights[str(ll.id)] = f"traffic_light {reg.id}"
    return rules, signs, lights


def _utm_zone(lat: float, lon: float) -> int:
    """Standard UTM zone of (lat, lon) [deg], with the Norway and Svalbard exceptions."""
    zone = int((lon + 180.0) // 6.0) % 60 + 1
    if 56.0 <= lat < 64.0 and 3.0 <= lon < 12.0:
        return 32
    if 72.0 <= lat < 84.0 and 0.0 <= lon < 42.0:
        return 31 if lon < 9.0 else 33 if lon < 21.0 else 35 if lon < 33.0 else 37
    return zone
