"""Routes: every drivable lane path from an entry to an exit of the scene.

An entry is a lane that crosses the scene border inward (or starts inside it at the map's edge),
an exit one that crosses it outward (or ends inside). Paths follow lane successors (no lane
changes). Each route is extended upstream by UPSTREAM_LENGTH and downstream by DOWNSTREAM_LENGTH
beyond the border where the map has the road (for spawning 45-80 m before the first conflict zone
and for reinsertion 20 m past the scene), then resampled at ROUTE_STEP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.geometry.polyline import curvature, drop_duplicates, headings, resample, wrap_angle
from coopcli.map.network import Lane, RoadNetwork
from coopcli.map.scenario import Gate, Route
from coopcli.map.scene_select import SceneChoice

ROUTE_STEP = 0.5  # [m] maximum spacing of route samples
UPSTREAM_LENGTH = 100.0  # [m] route start before the border: >= 80 m before any zone inside it
DOWNSTREAM_LENGTH = 40.0  # [m] route end after the border: reinsertion happens 20 m past the scene
DEFAULT_SPEED_LIMIT = 50 / 3.6  # [m/s] urban limit where the map has no speed record
MAX_PATH_LANES = 400  # a guard against pathological graphs
# Paths nobody drives, dropped: a second lap (the path comes back onto its own earlier part, as
# where a roundabout entry joins the ring just after the next exit has left it: openDD rdb1, rdb6,
# rdb7) and a cusp (lanes drawn in opposite directions joined end to end: openDD rdb2). Such a route
# meets other routes where the map has no conflict zone for it, so the simulation let cars collide.
# (rdb2's cusps are tiny loops: 240-260 deg of heading within 5 m where a connector meets a 0.3 m road.)
LAP_DISTANCE = 2.0  # [m] centreline points closer than this ...
LAP_ARC = 30.0  # [m] ... and more than this apart along the route: a second lap
CUSP_TURN = np.deg2rad(180.0)  # [rad] heading change within CUSP_ARC: a cusp (tight real turns stay < 150 deg)
CUSP_ARC = 5.0  # [m]


@dataclass(frozen=True)
class RouteSet:
    routes: tuple[Route, ...]
    entries: tuple[Gate, ...]
    exits: tuple[Gate, ...]


def _inside(points: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    return np.linalg.norm(points - c, axis=1) < r


def _paths(net: RoadNetwork, scene: SceneChoice) -> list[list[str]]:
    """Lane sequences from an inward crossing to an outward crossing (or map edge)."""
    c, r = scene.center, scene.radius
    preds = net.predecessors()
    inside = {k: _inside(l.centerline, c, r) for k, l in net.lanes.items()}
    starts = []
    for k in sorted(net.lanes):
        ins = inside[k]
        crosses_in = bool(np.any(~ins[:-1] & ins[1:]))
        edge_start = bool(ins[0]) and not preds[k]
        # a lane that starts exactly on the border: its predecessor is fully outside
        from_outside = bool(ins[0]) and bool(preds[k]) and all(not inside[p][-1] for p in preds[k])
        if crosses_in or edge_start or from_outside:
            starts.append(k)
    paths: list[list[str]] = []
    for start in starts:
        ins = inside[start]
        first_in = int(np.argmax(ins))
        stack: list[list[str]] = [[start]]
        while stack:
            path = stack.pop()
            lane_id = path[-1]
            ins = inside[lane_id]
            begin = first_in if len(path) == 1 else 0
            if len(path) > 1 and not ins[0]:
                paths.append(path[:-1])  # previous lane ended exactly on the border
                continue
            if np.any(~ins[begin + 1 :]) or not net.lanes[lane_id].successors:
                paths.append(path)
                continue
            if len(path) >= MAX_PATH_LANES:
                continue
            for s in sorted(net.lanes[lane_id].successors, reverse=True):
                if s not in path:
                    stack.append(path + [s])
    if scene.through_lanes is not None:
        paths = [p for p in paths if scene.through_lanes & set(p)]
    return [p for p in paths if p]


def _straightest(net: RoadNetwork, options: tuple[str, ...], heading: float, at_end: bool) -> str:
    def turn(k: str) -> float:
        h = headings(net.lanes[k].centerline)
        return abs(float(wrap_angle((h[-1] if at_end else h[0]) - heading)))

    return min(sorted(options), key=turn)


def _extend(net: RoadNetwork, path: list[str], scene: SceneChoice) -> tuple[list[str], list[str]]:
    """Lanes to prepend (upstream, in driving order) and append (downstream) to a path."""
    preds = net.predecessors()
    c, r = scene.center, scene.radius
    used = set(path)
    up: list[str] = []
    length = 0.0
    lane = net.lanes[path[0]]
    while length < UPSTREAM_LENGTH:
        options = tuple(p for p in preds[lane.id] if p not in used and not np.any(_inside(net.lanes[p].centerline, c, r)))
        if not options:
            break
        lane = net.lanes[_straightest(net, options, float(headings(lane.centerline)[0]), at_end=True)]
        up.insert(0, lane.id)
        used.add(lane.id)
        length += lane.length
    down: list[str] = []
    length = 0.0
    lane = net.lanes[path[-1]]
    while length < DOWNSTREAM_LENGTH:
        options = tuple(s for s in lane.successors if s not in used and not np.any(_inside(net.lanes[s].centerline, c, r)))
        if not options:
            break
        lane = net.lanes[_straightest(net, options, float(headings(lane.centerline)[-1]), at_end=False)]
        down.append(lane.id)
        used.add(lane.id)
        length += lane.length
    return up, down


def _route_arrays(lanes: list[Lane]) -> dict[str, np.ndarray]:
    pts, width, speed, index = [], [], [], []
    for i, lane in enumerate(lanes):
        c = lane.centerline
        w = lane.width
        if pts and np.linalg.norm(pts[-1][-1] - c[0]) < 1e-3:
            c, w = c[1:], w[1:]
        pts.append(c)
        width.append(w)
        limit = DEFAULT_SPEED_LIMIT if lane.speed_limit is None or lane.speed_limit <= 0 else lane.speed_limit
        speed.append(np.full(len(c), limit))
        index.append(np.full(len(c), i, dtype=float))
    p = np.vstack(pts)
    w, sp, idx = np.concatenate(width), np.concatenate(speed), np.concatenate(index)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6])
    p, w, sp, idx = p[keep], w[keep], sp[keep], idx[keep]
    xy, s, (w_r, idx_r) = resample(drop_duplicates(p), ROUTE_STEP, w, idx)
    # speed limit and lane index are piecewise constant: take the value of the segment's start lane
    seg_s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    at = np.clip(np.searchsorted(seg_s, s, side="right") - 1, 0, len(p) - 1)
    return {
        "centerline": xy,
        "s": s,
        "heading": headings(xy),
        "curvature": curvature(xy, s),
        "speed_limit": sp[at],
        "width": w_r,
        "lane_index": idx[at].astype(int),
    }


def _crossings(xy: np.ndarray, s: np.ndarray, c: np.ndarray, r: float) -> tuple[float, float]:
    ins = _inside(xy, c, r)
    if not np.any(ins):
        return 0.0, float(s[-1])
    first = int(np.argmax(ins))
    last = len(ins) - 1 - int(np.argmax(ins[::-1]))
    return float(s[first]), float(s[last])


def _gate_ids(gates: list[tuple[str, np.ndarray, float]], c: np.ndarray, prefix: str) -> dict[str, str]:
    """Gate id per lane, numbered counterclockwise from east by bearing around the centre."""
    bearing = {lane: float(np.arctan2(p[1] - c[1], p[0] - c[0]) % (2 * np.pi)) for lane, p, _ in gates}
    order = sorted(bearing, key=lambda k: (round(bearing[k], 6), k))
    return {lane: f"{prefix}{i + 1}" for i, lane in enumerate(order)}


def drivable(xy: np.ndarray, s: np.ndarray) -> bool:
    """False for a second lap or a cusp (see LAP_* and CUSP_*); xy (n, 2) [m], s (n,) [m]."""
    h = np.unwrap(headings(xy))
    k = np.searchsorted(s, s + CUSP_ARC).clip(max=len(s) - 1)
    if np.any(np.abs(h[k] - h) > CUSP_TURN):
        return False
    step = max(int(round(1.0 / max(float(s[-1]) / max(len(s) - 1, 1), 1e-6))), 1)  # ~1 m samples suffice
    p, q = xy[::step], s[::step]
    for i in range(len(p)):  # one row at a time: long routes have thousands of samples
        far = q - q[i] > LAP_ARC
        if np.any(far) and np.min(np.sum((p[far] - p[i]) ** 2, axis=1)) < LAP_DISTANCE ** 2:
            return False
    return True


BESIDE_STEP = 1.0  # [m] lanes are compared at points this far apart
BESIDE_WIDTHS = (0.4, 2.6)  # [lane widths] a lane this far to the side of a route lane lies beside it (up to two lanes over)
BESIDE_HEADING = np.deg2rad(30.0)  # [rad] ... when both head this close


def lanes_beside(net: RoadNetwork, used: set[str], center: np.ndarray, radius: float) -> set[str]:
    """Lanes not in `used` that run, somewhere inside the scene circle, beside a lane of `used` in its
    direction (other lanes of a multi-lane road or ring that only lane changes reach)."""
    from scipy.spatial import cKDTree

    def sampled(lane: Lane) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xy, _, (w,) = resample(lane.centerline, BESIDE_STEP, lane.width)
        return xy, headings(xy), w

    ref = [sampled(net.lanes[k]) for k in sorted(used) if k in net.lanes]
    if not ref:
        return set()
    pts = np.vstack([r[0] for r in ref])
    hs = np.concatenate([r[1] for r in ref])
    ws = np.concatenate([r[2] for r in ref])
    tree = cKDTree(pts)
    reach = BESIDE_WIDTHS[1] * float(ws.max())
    out = set()
    for k, lane in net.lanes.items():
        if k in used or not np.any(_inside(lane.centerline, center, radius)):
            continue
        xy, h, _ = sampled(lane)
        ins = _inside(xy, center, radius)
        for i, near in zip(np.flatnonzero(ins), tree.query_ball_point(xy[ins], reach)):
            if not near:
                continue
            near = np.asarray(near)
            d = np.linalg.norm(pts[near] - xy[i], axis=1)
            ok = (d >= BESIDE_WIDTHS[0] * ws[near]) & (d <= BESIDE_WIDTHS[1] * ws[near]) \
                & (np.abs(wrap_angle(hs[near] - h[i])) <= BESIDE_HEADING)
            if ok.any():
                out.add(k)
                break
    return out


def build_routes(net: RoadNetwork, scene: SceneChoice) -> RouteSet:
    """Every drivable route of the scene, extended up- and downstream, with its entry and exit gates."""
    c, r = scene.center, scene.radius
    drafts = []
    for path in _paths(net, scene):
        up, down = _extend(net, path, scene)
        lane_ids = up + path + down
        arrays = _route_arrays([net.lanes[k] for k in lane_ids])
        if not drivable(arrays["centerline"], arrays["s"]):
            continue
        s_entry, s_exit = _crossings(arrays["centerline"], arrays["s"], c, r)
        drafts.append((path[0], path[-1], lane_ids, arrays, s_entry, s_exit))
    entry_gates, exit_gates = {}, {}
    for first, last, lane_ids, a, s_in, s_out in drafts:
        i_in = int(np.searchsorted(a["s"], s_in))
        i_out = min(int(np.searchsorted(a["s"], s_out)), len(a["s"]) - 1)
        entry_gates.setdefault(first, (first, a["centerline"][i_in], float(a["heading"][i_in])))
        exit_gates.setdefault(last, (last, a["centerline"][i_out], float(a["heading"][i_out])))
    entry_id = _gate_ids(list(entry_gates.values()), c, "E")
    exit_id = _gate_ids(list(exit_gates.values()), c, "X")
    routes, seen = [], {}
    for first, last, lane_ids, a, s_in, s_out in sorted(drafts, key=lambda d: (entry_id[d[0]], exit_id[d[1]], d[2])):
        base = f"{entry_id[first]}-{exit_id[last]}"
        n = seen.get(base, 0)
        seen[base] = n + 1
        rid = base if n == 0 else f"{base}.{n + 1}"
        routes.append(Route(rid, entry_id[first], exit_id[last], tuple(lane_ids), s_entry=s_in, s_exit=s_out, **a))
    entries = tuple(
        sorted((Gate(entry_id[k], k, p, h) for k, p, h in entry_gates.values()), key=lambda g: int(g.id[1:]))
    )
    exits = tuple(sorted((Gate(exit_id[k], k, p, h) for k, p, h in exit_gates.values()), key=lambda g: int(g.id[1:])))
    return RouteSet(tuple(routes), entries, exits)
