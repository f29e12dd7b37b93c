"""Scenario map <-> versioned JSON (schema in docs/scenario-map.md).

Floats are written rounded to 0.1 mm (1e-4 rad for headings) so that re-importing a map on one machine gives
byte-identical JSON, and the written text does not depend on the machine's math library: a value that comes out
as -1e-17 on one machine and +1e-17 on another is written as 0.0 on both (never -0.0), and a heading of -pi + 1e-16
or pi - 1e-16 (which one is a matter of the sign of a zero inside atan2) is written as the same angle in
(-3.1416, 3.1416]. Other machines still differ in the last digit of the rare value within one ulp of a rounding
boundary: compare maps from different machines by value (`map_difference`), never byte for byte.
Loading validates every field and raises `SchemaError` naming the file and the field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from coopcli.errors import SchemaError
from coopcli.fileio import atomic_write_text
from coopcli.geometry.polyline import wrap_angle
from coopcli.map.network import FrameKind, Lane, MapFrame, Sign
from coopcli.map.scenario import (
    ConflictZone,
    Gate,
    PriorityPair,
    PrioritySource,
    Route,
    ScenarioMap,
    SceneKind,
    ZoneKind,
    ZoneRoute,
)

SCHEMA_VERSION = 1
_DECIMALS = 4
_PI = round(math.pi, _DECIMALS)  # [rad] the largest written heading; a rounded heading of -_PI is written as +_PI
MAP_ATOL = 2 * 10.0 ** -_DECIMALS  # [m, rad, ...] two rounding steps: a value on a rounding boundary may round either way
# [m] zone outlines are simplified with 0.05 m (map/zones.py): a last-bit change may keep another vertex
POLYGON_ATOL = 0.1


# In both: + 0.0 turns -0.0 (a tiny negative rounded to zero) into 0.0.
def _rounded(a: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(a, dtype=float), _DECIMALS) + 0.0


def _num(x: float) -> float:
    return round(float(x), _DECIMALS) + 0.0


def _arr(a: np.ndarray) -> list:
    return _rounded(a).tolist()


def _angles(a: np.ndarray) -> list:
    """Headings [rad] rounded and put in (-_PI, _PI] (both ends are one direction)."""
    r = _rounded(a)
    return np.where(r <= -_PI, _PI, r).tolist()


def _angle(x: float) -> float:
    r = _num(x)
    return _PI if r <= -_PI else r


def to_dict(m: ScenarioMap) -> dict[str, Any]:
    """The JSON-ready dict of a scenario map."""
    f = m.frame
    return {
        "schema_version": SCHEMA_VERSION,
        "name": m.name,
        "kind": m.kind.value,
        "center": _arr(m.center),
        "radius": _num(m.radius),
        "frame": {
            "kind": f.kind.value,
            "proj": f.proj,
            "origin_lat": f.origin_lat,
            "origin_lon": f.origin_lon,
            "utm_zone": f.utm_zone,
            "offset": [_num(f.offset[0]), _num(f.offset[1])],
        },
        "major_entries": list(m.major_entries),
        "entries": [_gate(g) for g in m.entries],
        "exits": [_gate(g) for g in m.exits],
        "lanes": [
            {
                "id": ln.id,
                "centerline": _arr(ln.centerline),
                "width": _arr(ln.width),
                "speed_limit": None if ln.speed_limit is None else _num(ln.speed_limit),
                "successors": list(ln.successors),
                "road_id": ln.road_id,
                "junction_id": ln.junction_id,
                "opposite_of": ln.opposite_of,
                "sign": None if ln.sign is None else ln.sign.value,
            }
            for ln in m.lanes
        ],
        "routes": [
            {
                "id": r.id,
                "entry_id": r.entry_id,
                "exit_id": r.exit_id,
                "lane_ids": list(r.lane_ids),
                "s_entry": _num(r.s_entry),
                "s_exit": _num(r.s_exit),
                "centerline": _arr(r.centerline),
                "s": _arr(r.s),
                "heading": _angles(r.heading),
                "curvature": _arr(r.curvature),
                "speed_limit": _arr(r.speed_limit),
                "width": _arr(r.width),
                "lane_index": np.asarray(r.lane_index, dtype=int).tolist(),
            }
            for r in m.routes
        ],
        "conflict_zones": [
            {
                "id": z.id,
                "kind": z.kind.value,
                "polygon": _arr(z.polygon),
                "routes": {zr.route_id: {"s_stop": _num(zr.s_stop), "s_target": _num(zr.s_target)} for zr in z.routes},
                "priority": [[p.high, p.low] for p in z.priority],
                "priority_source": [p.source.value for p in z.priority],
            }
            for z in m.conflict_zones
        ],
        "source": m.source,
    }


def _gate(g: Gate) -> dict[str, Any]:
    return {"id": g.id, "lane_id": g.lane_id, "position": _arr(g.position), "heading": _angle(g.heading)}


def map_difference(a: Any, b: Any, atol: float = MAP_ATOL, polygon_atol: float = POLYGON_ATOL, where: str = "$") -> str | None:
    """The first difference of two scenario maps' JSON dicts (`to_dict` or parsed files) as "JSON path: what",
    None when they agree: numbers within `atol` (headings modulo 2 pi), zone polygons within a Hausdorff
    distance of `polygon_atol` [m] (their vertices may differ), everything else exactly."""
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return f"{where}: keys {list(a)} vs {list(b)}"
        for k in a:
            d = map_difference(a[k], b[k], atol, polygon_atol, f"{where}.{k}")
            if d is not None:
                return d
        return None
    if where.endswith(".polygon") and isinstance(a, list) and isinstance(b, list) and len(a) > 2 and len(b) > 2:
        import shapely

        gap = shapely.Polygon(a).hausdorff_distance(shapely.Polygon(b))
        return None if gap <= polygon_atol else f"{where}: outlines {gap:.3f} m apart"
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{where}: length {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = map_difference(x, y, atol, polygon_atol, f"{where}[{i}]")
            if d is not None:
                return d
        return None
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        gap = abs(a - b)
        if where.rsplit(".", 1)[-1].startswith("heading"):
            gap = abs(float(wrap_angle(a - b)))
        return None if gap <= atol else f"{where}: {a} vs {b}"
    return None if a == b and type(a) is type(b) else f"{where}: {a!r} vs {b!r}"


def dumps(m: ScenarioMap) -> str:
    return json.dumps(to_dict(m), separators=(",", ":"), sort_keys=False) + "\n"


def save_scenario(m: ScenarioMap, path: Path) -> None:
    atomic_write_text(Path(path), dumps(m))


def load_scenario(path: Path) -> ScenarioMap:
    """Read and validate a scenario map JSON file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SchemaError("file not found", path=str(path)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SchemaError(f"cannot read: {e}", path=str(path)) from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise SchemaError(f"not JSON ({e.msg} at line {e.lineno}, column {e.colno})", path=str(path)) from None
    return from_dict(d, path=str(path))


class _Reader:
    """Field access that raises SchemaError with the JSON path of the bad field."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fail(self, where: str, msg: str) -> SchemaError:
        return SchemaError(msg, path=self.path, where=where)

    def get(self, d: Any, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
        if not isinstance(d, dict) or key not in d:
            raise self.fail(where, f"missing field '{key}'")
        v = d[key]
        if not isinstance(v, kind) or isinstance(v, bool) and kind in (int, float, (int, float)):
            raise self.fail(f"{where}.{key}", f"expected {_kind_name(kind)}, got {type(v).__name__}")
        return v

    def array(self, d: Any, key: str, where: str, shape_tail: tuple[int, ...] = (), dtype: type = float) -> np.ndarray:
        v = self.get(d, key, where, list)
        try:
            a = np.asarray(v, dtype=dtype)
        except (ValueError, TypeError):
            raise self.fail(f"{where}.{key}", "not a numeric array") from None
        if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
            raise self.fail(f"{where}.{key}", f"expected shape (n, {', '.join(map(str, shape_tail))}), got {a.shape}".replace(", )", ")"))
        if not np.all(np.isfinite(a)):
            raise self.fail(f"{where}.{key}", "contains non-finite values")
        return a

    def enum(self, cls: type[enum_t], d: Any, key: str, where: str) -> Any:
        v = self.get(d, key, where, str)
        try:
            return cls(v)
        except ValueError:
            allowed = ", ".join(e.value for e in cls)
            raise self.fail(f"{where}.{key}", f"unknown value '{v}' (one of {allowed})") from None


enum_t = Any


def _kind_name(kind: type | tuple[type, ...]) -> str:
    if isinstance(kind, tuple):
        return " or ".join(k.__name__ for k in kind)
    return kind.__name__


def from_dict(d: Any, path: str = "<dict>") -> ScenarioMap:
    """Validate a parsed JSON dict and build the ScenarioMap."""
    rd = _Reader(path)
    if not isinstance(d, dict):
        raise rd.fail("$", "top level must be an object")
    version = rd.get(d, "schema_version", "$", int)
    if version != SCHEMA_VERSION:
        raise rd.fail("$.schema_version", f"unsupported version {version} (this coop reads {SCHEMA_VERSION})")
    fd = rd.get(d, "frame", "$", dict)
    off = rd.array(fd, "offset", "$.frame")
    frame = MapFrame(
        kind=rd.enum(FrameKind, fd, "kind", "$.frame"),
        proj=fd.get("proj"),
        origin_lat=fd.get("origin_lat"),
        origin_lon=fd.get("origin_lon"),
        utm_zone=fd.get("utm_zone"),
        offset=(float(off[0]), float(off[1])) if len(off) == 2 else (0.0, 0.0),
    )
    lanes = []
    for i, ld in enumerate(rd.get(d, "lanes", "$", list)):
        w = f"$.lanes[{i}]"
        sign = ld.get("sign")
        try:
            lanes.append(
                Lane(
                    id=rd.get(ld, "id", w, str),
                    centerline=rd.array(ld, "centerline", w, (2,)),
                    width=rd.array(ld, "width", w),
                    speed_limit=ld.get("speed_limit"),
                    successors=tuple(rd.get(ld, "successors", w, list)),
                    road_id=ld.get("road_id", ""),
                    junction_id=ld.get("junction_id"),
                    opposite_of=ld.get("opposite_of"),
                    sign=None if sign is None else rd.enum(Sign, ld, "sign", w),
                )
            )
        except ValueError as e:
            raise rd.fail(w, str(e)) from None
    gates = {}
    for key in ("entries", "exits"):
        out = []
        for i, gd in enumerate(rd.get(d, key, "$", list)):
            w = f"$.{key}[{i}]"
            out.append(
                Gate(
                    id=rd.get(gd, "id", w, str),
                    lane_id=rd.get(gd, "lane_id", w, str),
                    position=rd.array(gd, "position", w),
                    heading=float(rd.get(gd, "heading", w, (int, float))),
                )
            )
        gates[key] = tuple(out)
    routes = []
    for i, r in enumerate(rd.get(d, "routes", "$", list)):
        w = f"$.routes[{i}]"
        centerline = rd.array(r, "centerline", w, (2,))
        n = len(centerline)
        arrays = {k: rd.array(r, k, w) for k in ("s", "heading", "curvature", "speed_limit", "width")}
        lane_index = rd.array(r, "lane_index", w, dtype=int)
        for k, a in [*arrays.items(), ("lane_index", lane_index)]:
            if len(a) != n:
                raise rd.fail(f"{w}.{k}", f"length {len(a)} differs from centerline length {n}")
        if n < 2 or np.any(np.diff(arrays["s"]) <= 0):
            raise rd.fail(f"{w}.s", "must be strictly increasing with at least 2 points")
        lane_ids = tuple(rd.get(r, "lane_ids", w, list))
        if lane_index.min() < 0 or lane_index.max() >= len(lane_ids):
            raise rd.fail(f"{w}.lane_index", "index outside lane_ids")
        routes.append(
            Route(
                id=rd.get(r, "id", w, str),
                entry_id=rd.get(r, "entry_id", w, str),
                exit_id=rd.get(r, "exit_id", w, str),
                lane_ids=lane_ids,
                centerline=centerline,
                lane_index=lane_index,
                s_entry=float(rd.get(r, "s_entry", w, (int, float))),
                s_exit=float(rd.get(r, "s_exit", w, (int, float))),
                **arrays,
            )
        )
    route_ids = {r.id for r in routes}
    if len(route_ids) != len(routes):
        raise rd.fail("$.routes", "route ids are not unique")
    zones = []
    for i, z in enumerate(rd.get(d, "conflict_zones", "$", list)):
        w = f"$.conflict_zones[{i}]"
        zroutes = []
        for rid, lines in rd.get(z, "routes", w, dict).items():
            if rid not in route_ids:
                raise rd.fail(f"{w}.routes", f"unknown route '{rid}'")
            s_stop = float(rd.get(lines, "s_stop", f"{w}.routes.{rid}", (int, float)))
            s_target = float(rd.get(lines, "s_target", f"{w}.routes.{rid}", (int, float)))
            if not s_stop < s_target:
                raise rd.fail(f"{w}.routes.{rid}", f"s_stop {s_stop} must be below s_target {s_target}")
            zroutes.append(ZoneRoute(rid, s_stop, s_target))
        pairs = rd.get(z, "priority", w, list)
        sources = z.get("priority_source", [PrioritySource.MAP_RULE.value] * len(pairs))
        zone_route_ids = {zr.route_id for zr in zroutes}
        prio = []
        for j, (p, src) in enumerate(zip(pairs, sources)):
            if not (isinstance(p, list) and len(p) == 2 and set(p) <= zone_route_ids):
                raise rd.fail(f"{w}.priority[{j}]", "must be [high route id, low route id] of routes in the zone")
            try:
                prio.append(PriorityPair(p[0], p[1], PrioritySource(src)))
            except ValueError:
                raise rd.fail(f"{w}.priority_source[{j}]", f"unknown source '{src}'") from None
        zones.append(
            ConflictZone(
                id=rd.get(z, "id", w, str),
                kind=rd.enum(ZoneKind, z, "kind", w),
                polygon=rd.array(z, "polygon", w, (2,)),
                routes=tuple(zroutes),
                priority=tuple(prio),
            )
        )
    return ScenarioMap(
        name=rd.get(d, "name", "$", str),
        kind=rd.enum(SceneKind, d, "kind", "$"),
        center=rd.array(d, "center", "$"),
        radius=float(rd.get(d, "radius", "$", (int, float))),
        frame=frame,
        lanes=tuple(lanes),
        routes=tuple(routes),
        conflict_zones=tuple(zones),
        entries=gates["entries"],
        exits=gates["exits"],
        major_entries=tuple(rd.get(d, "major_entries", "$", list)),
        source=rd.get(d, "source", "$", dict),
    )
