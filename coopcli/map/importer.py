"""`import_map`: a map file (OpenDRIVE, Lanelet2 OSM, openDD sqlite/shapefile) -> ScenarioMap.

The format is told by content, not by the file ending. Passes: read -> select scene ->
routes -> refuse a signalized scene -> conflict zones -> right of way -> scene kind. Faults the
reader repaired or dropped are kept in `source["repairs"]` (`repair_summary` for the CLI).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
import sqlite3
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopcli.errors import MapContentError, MapFormatError, UsageError
from coopcli.map.network import MapFrame, RoadNetwork
from coopcli.map.right_of_way import PriorityFile, assign_right_of_way, traffic_lights
from coopcli.map.routes import build_routes, lanes_beside
from coopcli.map.scenario import ConflictZone, ScenarioMap, SceneKind, ZoneKind
from coopcli.map.scene_select import TrackSample, select_scene
from coopcli.map.zones import find_zones, zone_routes

FORMATS = ("auto", "opendrive", "lanelet2", "opendd")


@dataclass(frozen=True)
class ImportOptions:
    """Options of `coop import-map` (see its help); all None/defaults mean "decide from the map"."""

    format: str = "auto"
    origin: tuple[float, float] | None = None  # (lat, lon) [deg], Lanelet2
    projection: str = "local"  # Lanelet2: local | utm
    offset: tuple[float, float] = (0.0, 0.0)  # [m] added to every map coordinate
    junction: str | None = None
    center: tuple[float, float] | None = None  # [m]
    radius: float | None = None  # [m]
    priority_file: Path | None = None

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise UsageError(f"unknown map format '{self.format}' (one of {', '.join(FORMATS)})")
        if self.projection not in ("local", "utm"):
            raise UsageError(f"unknown projection '{self.projection}' (local or utm)")
        if self.junction is not None and self.center is not None:
            raise UsageError("give either --junction or --center, not both")
        if self.radius is not None and self.center is None:
            raise UsageError("--radius needs --center")


def detect_format(path: Path) -> str:
    """opendrive | lanelet2 | opendd, by content."""
    if path.is_dir():
        if list(path.glob("*.shp")):
            return "opendd"
        raise MapFormatError("folder holds no map (expected an openDD shapefiles_trafficlanes folder)", path=str(path))
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if head.startswith(b"SQLite format 3\x00") or head[:4] == b"\x00\x00\x27\x0a":  # sqlite or shapefile
        return "opendd"
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    if b"<OpenDRIVE" in head:
        return "opendrive"
    if b"<osm" in head:
        return "lanelet2"
    if text.startswith(b"<"):
        raise MapFormatError("XML file is neither OpenDRIVE (<OpenDRIVE>) nor Lanelet2 OSM (<osm>)", path=str(path))
    raise MapFormatError("not a map: expected OpenDRIVE, Lanelet2 OSM, or an openDD map (sqlite or shapefile)", path=str(path))


def read_network(path: Path, opts: ImportOptions) -> RoadNetwork:
    """The road network of a map file in any supported format."""
    path = Path(path)
    if not path.exists():
        raise MapFormatError("file not found", path=str(path))
    fmt = detect_format(path) if opts.format == "auto" else opts.format
    if fmt == "opendrive":
        from coopcli.map.opendrive import read_opendrive

        return read_opendrive(path, offset=opts.offset)
    if fmt == "lanelet2":
        from coopcli.map.lanelet2_reader import read_lanelet2

        return read_lanelet2(path, origin=opts.origin, projection=opts.projection, offset=opts.offset)
    from coopcli.map.opendd_reader import read_opendd_map

    try:
        return read_opendd_map(path, offset=opts.offset)
    except sqlite3.DatabaseError as e:
        raise MapFormatError(f"not a readable openDD map database: {e}", path=str(path)) from None


def read_priority_file(path: Path) -> PriorityFile:
    try:
        d = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError("priority file not found", path=str(path)) from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"not valid TOML: {e}", path=str(path)) from None
    unknown = set(d) - {"major_entries", "major_roads"}
    if unknown:
        raise UsageError(f"unknown keys {sorted(unknown)} (major_entries, major_roads)", path=str(path))
    for k in ("major_entries", "major_roads"):
        if not isinstance(d.get(k, []), list):
            raise UsageError(f"'{k}' must be a list of strings", path=str(path))
    return PriorityFile(tuple(map(str, d.get("major_entries", []))), tuple(map(str, d.get("major_roads", []))))


def build_scenario(net: RoadNetwork, opts: ImportOptions, name: str, source: dict,
                   tracks: TrackSample | None = None) -> ScenarioMap:  # fmt: skip
    """Select the scene in `net` (by the recorded `tracks` when given and no scene is chosen in
    `opts`) and work out routes, conflict zones, right of way and kind."""
    choice = select_scene(net, junction=opts.junction, center=opts.center, radius=opts.radius, tracks=tracks)
    rs = build_routes(net, choice)
    if not rs.routes:
        raise MapContentError(f"no drivable route crosses the scene ({choice.label})", path=source.get("file"))
    lights = traffic_lights(rs.routes, net)
    if lights:
        shown = "; ".join(f"{k} (entries {', '.join(v)})" for k, v in list(lights.items())[:4])
        more = f" and {len(lights) - 4} more" if len(lights) > 4 else ""
        raise MapContentError(
            f"the scene ({choice.label}) is signalized: traffic lights {shown}{more}; coop plans unsignalized "
            "junctions only (right of way from rules and signs): choose another scene with --junction ID or --center X,Y"
        )
    drafts = find_zones(rs.routes, net, choice.center, choice.radius)
    circulating = set().union(*(r.circulating for r in choice.rings)) if choice.rings else set()
    used = {k for r in rs.routes for k in r.lane_ids}
    circulating &= used
    pfile = read_priority_file(opts.priority_file) if opts.priority_file else None
    if pfile:
        known = {g.id for g in rs.entries}
        bad = set(pfile.major_entries) - known
        if bad:
            raise UsageError(f"unknown entries {sorted(bad)} (the scene has {sorted(known)})", path=str(opts.priority_file))
    pairs, major = assign_right_of_way(drafts, rs.routes, net, circulating, pfile)
    zones = tuple(
        ConflictZone(
            id=f"Z{k + 1}",
            kind=d.kind,
            polygon=np.asarray(d.polygon.exterior.coords)[:-1],
            routes=zone_routes(d),
            priority=tuple(p),
        )
        for k, (d, p) in enumerate(zip(drafts, pairs))
    )
    if circulating:
        kind = SceneKind.ROUNDABOUT
    elif any(z.kind == ZoneKind.OPPOSING for z in zones) and not any(z.kind == ZoneKind.CROSSING for z in zones):
        kind = SceneKind.NARROWING  # the scene's conflicts are two directions sharing a lane
    elif major:
        kind = SceneKind.MAIN_ROAD
    else:
        kind = SceneKind.RIGHT_BEFORE_LEFT
    # and the lanes beside route lanes that no route uses (a ring's inner lane reached by lane changes
    # only): association places vehicles on them in their route's corridor
    lanes = tuple(net.lanes[k] for k in sorted(used | lanes_beside(net, used, choice.center, choice.radius)))
    return ScenarioMap(
        name=name,
        kind=kind,
        center=np.asarray(choice.center, dtype=float),
        radius=float(choice.radius),
        frame=net.frame,
        lanes=lanes,
        routes=rs.routes,
        conflict_zones=zones,
        entries=rs.entries,
        exits=rs.exits,
        major_entries=major,
        source={**source, "scene": choice.label, **({"repairs": [str(r) for r in net.repairs]} if net.repairs else {})},
    )


def import_map(path: Path, opts: ImportOptions = ImportOptions(),
               tracks: Callable[[MapFrame], TrackSample] | None = None) -> ScenarioMap:  # fmt: skip
    """Read a map file and build its scenario map; `tracks(frame)` gives recorded vehicle positions in
    the map's frame to choose the scene by (`coopcli.datasets.scene_tracks.read_track_sample`)."""
    path = Path(path)
    net = read_network(path, opts)
    sample = tracks(net.frame) if tracks is not None else None
    digest = _sha256(path)
    source = {
        "file": path.name,
        "sha256": digest,
        "format": net.source_format,
        "options": {
            "junction": opts.junction,
            "center": list(opts.center) if opts.center else None,
            "radius": opts.radius,
            "origin": list(opts.origin) if opts.origin else None,
            "projection": opts.projection,
            "offset": list(opts.offset),
            "priority_file": str(opts.priority_file) if opts.priority_file else None,
            **({"tracks": sample.source} if sample is not None else {}),
        },
    }
    try:
        return build_scenario(net, opts, net.name or path.stem, source, sample)
    except (MapContentError, UsageError) as e:
        if e.path:
            raise
        raise type(e)(e.message, path=str(path), where=e.where) from None  # name the map file


def repair_summary(scenario: ScenarioMap, shown: int = 3) -> str:
    """One clause naming the map repairs of an import ("" if none): the first `shown` of them."""
    repairs = scenario.source.get("repairs", [])
    if not repairs:
        return ""
    more = f"; and {len(repairs) - shown} more (source.repairs in the JSON)" if len(repairs) > shown else ""
    faults = "1 map fault" if len(repairs) == 1 else f"{len(repairs)} map faults"
    return f"; {faults} worked around: " + "; ".join(repairs[:shown]) + more


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()
