"""The scene as a SUMO net, and each coop route as a SUMO edge sequence.

Two sources (`scene_net` takes the first that passes the check): "plain", the net written from
coop's own lanes (plain.py: a route's edges are its lanes, so it is known, not matched), and
"opendrive", `netconvert --opendrive-files` of the scene's OpenDRIVE file. SUMO shifts every
coordinate by the net offset (`location netOffset`), so a map point p lies at
`p - frame.offset + net_offset` in SUMO. On an OpenDRIVE net each route's centreline is sampled
every `SAMPLE_DS` metres and every sample is matched to the nearest SUMO lane whose direction
agrees within 45 degrees; the normal edges hit, in order and joined by shortest paths where a
junction was skipped, are the SUMO route. The check (both sources): every route maps to a
connected edge sequence, and every sample inside the SUMO net lies within `TOLERANCE` of the
route's lanes (normal and internal junction lanes of its connections).
"""

from __future__ import annotations

import functools
import hashlib
import math
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coopcli.errors import CoopError
from coopcli.map.scenario import ScenarioMap
from coopcli.shipped import maps_dir
from coopcli.simulation.sumo.env import binary, sumo_home

SAMPLE_DS = 1.0  # [m] spacing of the route samples matched to SUMO lanes
SEARCH_RADIUS = 4.0  # [m] lanes farther from a sample are not candidates
MAX_HEADING_DIFF = math.radians(45.0)  # [rad]
VERSION = 4  # of the route mapping (enters the cache key)
TOLERANCE = 1.5  # [m] max distance of a route sample to its SUMO lanes (the documented check)
SOURCES = ("plain", "opendrive")
SPLIT_ROUNDS = 4  # plain nets: rebuilds with badly drawn junctions written as edges


class SumoMapError(CoopError):
    """The scene cannot be turned into a SUMO net or a route has no SUMO counterpart."""


@dataclass(frozen=True)
class RouteMapping:
    """One coop route in SUMO. edges: normal edge ids in driving order; lanes: all lane ids of the
    route in order (normal and internal); lane_s0 (L,) [m]: coop arc length where each lane
    starts (approximately, from the samples); max_dev, mean_dev [m]: distance of the samples
    inside the net to the route's lanes; covered: coop arc-length interval [lo, hi] inside the net."""

    route: int
    edges: tuple[str, ...]
    lanes: tuple[str, ...]
    max_dev: float
    mean_dev: float
    covered: tuple[float, float]
    off_s: tuple[float, ...] = ()  # [m] arc lengths of the samples farther than TOLERANCE from the lanes


@dataclass(frozen=True)
class SumoNet:
    """The converted net: its file, the offset to add to map coordinates, one mapping per route."""

    net_file: Path
    offset: np.ndarray  # (2,) [m] sumo = map + offset
    routes: tuple[RouteMapping, ...]
    # normal lanes of the routes' edges: lane id -> (edge id, lane index, length [m], shape (K, 2) in SUMO coordinates)
    lanes: dict = field(default_factory=dict)
    source: str = "opendrive"  # "plain" (from coop's lanes) or "opendrive" (netconvert of the .xodr)

    def to_sumo(self, xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy, dtype=float) + self.offset

    def to_map(self, xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy, dtype=float) - self.offset


def opendrive_file(m: ScenarioMap, map_path: Path | None = None) -> Path:
    """The OpenDRIVE file the scene was imported from (next to its JSON, or its recorded path)."""
    src = m.source or {}
    if src.get("format") != "opendrive":
        raise SumoMapError(f"scene '{m.name}' comes from {src.get('format', 'an unknown format')}: it has no "
                           "OpenDRIVE file for netconvert (the plain net from its own lanes needs none)")
    name = Path(str(src.get("file", "")))
    candidates = [name] if name.is_absolute() else []
    if map_path is not None:
        candidates.append(Path(map_path).parent / name.name)
    shipped = maps_dir()
    candidates += [d / name.name for d in (shipped, shipped / "real" / "ind", shipped / "real" / "opendd")]
    for c in candidates:
        if c.is_file() and (not src.get("sha256") or _sha256(c) == src["sha256"]):
            return c
    raise SumoMapError(f"OpenDRIVE file {name.name} of scene '{m.name}' not found (looked in "
                       f"{', '.join(str(c.parent) for c in candidates)})")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def netconvert(xodr: Path, out_dir: Path | None = None) -> Path:
    """Convert an OpenDRIVE file to a SUMO net (cached by the file's hash)."""
    digest = _sha256(xodr)[:16]
    out_dir = Path(out_dir or Path(tempfile.gettempdir()) / "coop-sumo-nets")
    out_dir.mkdir(parents=True, exist_ok=True)
    net = out_dir / f"{xodr.stem}-{digest}.net.xml"
    if net.is_file():
        return net
    tmp = net.with_suffix(f".tmp{id(net)}.xml")
    proc = subprocess.run([str(binary("netconvert")), "--opendrive-files", str(xodr), "-o", str(tmp),
                           "--no-warnings", "true", "--opendrive.internal-shapes", "true"],
                          capture_output=True, text=True, env=_env())
    if proc.returncode != 0 or not tmp.is_file():
        raise SumoMapError(f"netconvert failed on {xodr}: {proc.stderr.strip()[-500:]}")
    tmp.replace(net)
    return net


def _env() -> dict:
    import os

    return {**os.environ, "SUMO_HOME": str(sumo_home())}


@functools.lru_cache(maxsize=16)
def _read_net(path: str):
    import sumolib

    return sumolib.net.readNet(path, withInternal=True)


def build_net(m: ScenarioMap, map_path: Path | None = None, out_dir: Path | None = None,
              source: str = "plain") -> SumoNet:
    """The scene's SUMO net (`source`: "plain" = written from coop's own lanes, plain.py; "opendrive" =
    netconvert of its OpenDRIVE file) with every route mapped onto SUMO edges (raises when one fails)."""
    from coopcli.simulation.sumo.plain import netconvert_plain, split_candidates

    if source not in SOURCES:
        raise SumoMapError(f"unknown SUMO net source '{source}' (one of {', '.join(SOURCES)})")
    if source == "opendrive":
        return _build(m, netconvert(opendrive_file(m, map_path), out_dir), source)
    # plain: a junction whose connections netconvert does not draw along coop's paths (it cuts the
    # edges back to one node: a whole roundabout as one OpenDRIVE junction) is written as edges instead
    split: frozenset[str] = frozenset()
    for _ in range(SPLIT_ROUNDS):
        out = _build(m, netconvert_plain(m, out_dir, split), source, split)
        more = split | split_candidates(m, out, split)
        if more == split:
            break
        split = more
    return out


def _build(m: ScenarioMap, net_file: Path, source: str, split: frozenset[str] = frozenset()) -> SumoNet:
    """Map every route of `m` onto the converted net (cached beside the net file)."""
    import pickle

    from coopcli.simulation.sumo.plain import route_edges

    key = hashlib.sha256(repr((VERSION, [(r.id, r.centerline.tobytes()) for r in m.routes], m.frame.offset)).encode()).hexdigest()[:16]
    cache = net_file.with_name(net_file.name.replace(".net.xml", f".routes-{key}.pkl"))
    if cache.is_file():
        try:
            return pickle.loads(cache.read_bytes())
        except Exception:  # noqa: BLE001 - a stale or torn cache: rebuild
            pass
    net = _read_net(str(net_file))
    offset = np.asarray(net.getLocationOffset(), dtype=float) - np.asarray(m.frame.offset, dtype=float)
    seg = _segments(net)
    # the plain net's edges are coop's lanes: its routes are known, only their deviation is measured
    routes = tuple(_map_route(net, m, r, offset, seg, route_edges(m, r, split) if source == "plain" else None)
                   for r in range(len(m.routes)))
    lanes = {ln.getID(): (e, ln.getIndex(), float(ln.getLength()), np.asarray(ln.getShape(), dtype=float))
             for rm in routes for e in rm.edges for ln in net.getEdge(e).getLanes()}
    out = SumoNet(net_file=net_file, offset=offset, routes=routes, lanes=lanes, source=source)
    tmp = cache.with_suffix(f".tmp{id(out)}")
    tmp.write_bytes(pickle.dumps(out))
    tmp.replace(cache)
    return out


@dataclass(frozen=True)
class _Segments:
    """Every lane of the net as straight pieces: a, b (K, 2) [m] ends, heading (K,) [rad], lane (K,) int
    into ids (lane ids)."""

    a: np.ndarray
    b: np.ndarray
    heading: np.ndarray
    lane: np.ndarray
    ids: tuple[str, ...]


def _segments(net) -> _Segments:
    a, b, lane, ids = [], [], [], []
    for e in net.getEdges(withInternal=True):
        for ln in e.getLanes():
            sh = np.asarray(ln.getShape(), dtype=float)[:, :2]
            if len(sh) < 2:
                continue
            a.append(sh[:-1])
            b.append(sh[1:])
            lane.append(np.full(len(sh) - 1, len(ids)))
            ids.append(ln.getID())
    a, b = np.concatenate(a), np.concatenate(b)
    d = b - a
    return _Segments(a=a, b=b, heading=np.arctan2(d[:, 1], d[:, 0]), lane=np.concatenate(lane), ids=tuple(ids))


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """dist[i, k]: distance of point p[i] (P, 2) to segment k (a, b: (K, 2))."""
    d = b - a
    L2 = np.maximum((d * d).sum(axis=1), 1e-12)
    u = np.clip(((p[:, None, :] - a[None]) * d[None]).sum(axis=-1) / L2[None], 0.0, 1.0)
    q = a[None] + u[..., None] * d[None]
    return np.sqrt(((p[:, None, :] - q) ** 2).sum(axis=-1))


def _map_route(net, m: ScenarioMap, r: int, offset: np.ndarray, seg: _Segments | None = None,
               known: tuple[str, ...] | None = None) -> RouteMapping:
    """Route r on the net: its edges matched from the samples (or `known`, checked to be connected),
    its lanes, and the distance of its samples to them."""
    route = m.routes[r]
    seg = seg or _segments(net)
    s_samp = np.arange(0.0, route.length, SAMPLE_DS)
    xy = np.stack([np.interp(s_samp, route.s, route.centerline[:, k]) for k in (0, 1)], axis=1) + offset
    hd = np.interp(s_samp, route.s, np.unwrap(route.heading))
    # only segments near the route's bounding box
    lo, hi = xy.min(axis=0) - SEARCH_RADIUS, xy.max(axis=0) + SEARCH_RADIUS
    near = np.all((np.minimum(seg.a, seg.b) <= hi) & (np.maximum(seg.a, seg.b) >= lo), axis=1)
    ks = np.nonzero(near)[0]
    # dist[i, k]: sample i to segment k; masked where too far or heading off by more than 45 degrees
    dist = _point_segment(xy, seg.a[ks], seg.b[ks])
    dh = np.abs((seg.heading[ks][None] - hd[:, None] + np.pi) % (2 * np.pi) - np.pi)
    dist = np.where((dh <= MAX_HEADING_DIFF) & (dist < SEARCH_RADIUS), dist, np.inf)
    best = np.argmin(dist, axis=1)
    found = np.isfinite(dist[np.arange(len(xy)), best])
    hit_lane = [net.getLane(seg.ids[seg.lane[ks[k]]]) if f else None for k, f in zip(best, found)]
    edges: list = [] if known is None else [net.getEdge(e) for e in known]
    for lane in hit_lane if known is None else ():
        if lane is None:
            continue
        e = lane.getEdge()
        if e.getFunction() == "internal":
            continue
        if not edges or edges[-1] is not e:
            if e in edges:  # matched back onto an edge already passed (overlapping shapes): skip
                continue
            edges.append(e)
    if not edges:
        raise SumoMapError(f"route {route.id} of '{m.name}': no SUMO lane within {SEARCH_RADIUS} m")
    joined = [edges[0]]
    for e in edges[1:]:
        if e in joined[-1].getOutgoing():
            joined.append(e)
            continue
        path, _ = net.getShortestPath(joined[-1], e) if known is None else (None, None)
        if path is None:
            raise SumoMapError(f"route {route.id} of '{m.name}': SUMO edges {joined[-1].getID()} -> {e.getID()} "
                               "are not connected")
        joined += list(path[1:])
    lanes = _route_lanes(net, joined)
    inside = np.nonzero(found)[0]
    own = np.isin(np.asarray(seg.ids, dtype=object)[seg.lane[ks]], np.asarray(lanes, dtype=object))
    dev = _point_segment(xy[inside], seg.a[ks[own]], seg.b[ks[own]]).min(axis=1) if own.any() else np.full(len(inside), np.inf)
    return RouteMapping(route=r, edges=tuple(e.getID() for e in joined), lanes=tuple(lanes),
                        max_dev=float(dev.max()), mean_dev=float(dev.mean()),
                        covered=(float(s_samp[inside[0]]), float(s_samp[inside[-1]])),
                        off_s=tuple(float(x) for x in s_samp[inside][dev > TOLERANCE]))


def _route_lanes(net, edges: list) -> list[str]:
    """Every lane of the edges (all lanes: vehicles may change lanes) and the internal lanes of the
    connections between consecutive edges (internal lanes can be split in a chain: followed)."""
    out: list[str] = []
    for k, e in enumerate(edges):
        out += [ln.getID() for ln in e.getLanes()]
        if k + 1 < len(edges):
            for c in e.getOutgoing()[edges[k + 1]]:
                via = c.getViaLaneID()
                while via and via not in out:
                    out.append(via)
                    nxt = [o.getViaLaneID() or "" for o in net.getLane(via).getOutgoing()]
                    via = next((x for x in nxt if x), "")
    return out


def check_mapping(net: SumoNet, m: ScenarioMap, tolerance: float = TOLERANCE) -> SumoNet:
    """The net, when every route's samples inside it lie within `tolerance` [m] of its SUMO lanes and
    the SUMO route covers all of the route's conflict zones; else SumoMapError naming the route."""
    for rm in net.routes:
        route = m.routes[rm.route]
        lines = [(zr.s_stop, zr.s_target) for z in m.conflict_zones for zr in z.routes if zr.route_id == route.id]
        if rm.max_dev > tolerance:
            raise SumoMapError(f"route {route.id} of '{m.name}' is {rm.max_dev:.1f} m from its SUMO lanes "
                               f"(tolerance {tolerance} m): netconvert's net differs from the coop routes here")
        if lines and not (rm.covered[0] <= min(a for a, _ in lines) and max(b for _, b in lines) <= rm.covered[1]):
            raise SumoMapError(f"route {route.id} of '{m.name}': its conflict zones lie outside the SUMO net")
    return net


def scene_net(m: ScenarioMap, map_path: Path | None = None, out_dir: Path | None = None) -> SumoNet:
    """The checked SUMO net of the scene: written from coop's own lanes ("plain"), or netconvert's
    OpenDRIVE import where only that one passes `check_mapping`; SumoMapError (the plain net's
    reason) when neither does."""
    try:
        return check_mapping(build_net(m, map_path, out_dir, "plain"), m)
    except SumoMapError as plain_error:
        if (m.source or {}).get("format") != "opendrive":
            raise
        try:
            return check_mapping(build_net(m, map_path, out_dir, "opendrive"), m)
        except SumoMapError:
            raise plain_error from None
