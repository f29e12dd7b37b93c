"""Small scenario maps built in code, so the prediction tests do not wait for the map importer.

* `crossing()`: main road west->east (route "main"), side road south->north ("side"), one
  crossing zone at the origin, main has right of way (a yield sign on the side road).
* `merge()`: side road from the south turning right onto the main road's eastbound lane: one
  merging zone, then a shared downstream lane; main has right of way.
* `roundabout()`: a ring of radius 15 m; "circ" enters from the west and leaves east after half a
  turn (circulating past the south entry), "entry" comes from the south and merges onto the ring
  (yields to circulating traffic), sharing the ring and the east exit.
* `two_lane_same_entry()`: two routes from one entry that diverge (same lane at first).
All speed limits 50 km/h unless given.
"""

from __future__ import annotations

import numpy as np

from coopcli.geometry.polyline import arc_length, curvature, headings, resample
from coopcli.map.network import Lane, MapFrame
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

V50 = 50 / 3.6  # [m/s]
LANE_W = 3.5  # [m]


def line(p0, p1, step=0.5):
    n = max(int(np.ceil(np.hypot(p1[0] - p0[0], p1[1] - p0[1]) / step)), 1) + 1
    return np.column_stack([np.linspace(p0[0], p1[0], n), np.linspace(p0[1], p1[1], n)])


def arc(center, radius, a0, a1, step=0.5):
    n = max(int(np.ceil(abs(a1 - a0) * radius / step)), 1) + 1
    a = np.linspace(a0, a1, n)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def _route(rid, entry, exit_, pieces, lanes, v_lim):
    pts, idx, ids = [], [], []
    for k, lane_id in enumerate(pieces):
        c = lanes[lane_id].centerline
        if pts:
            c = c[1:]
        pts.append(c)
        idx.append(np.full(len(c), k))
        ids.append(lane_id)
    p = np.vstack(pts)
    li = np.concatenate(idx)
    s0 = arc_length(p)
    xy, s, (lif,) = resample(p, 0.5, li.astype(float))
    lane_index = np.floor(lif + 1e-9).astype(int)
    # keep lane boundaries at the original points (nearest original index)
    lane_index = li[np.clip(np.searchsorted(s0, s, side="right") - 1, 0, len(li) - 1)]
    return Route(
        id=rid, entry_id=entry, exit_id=exit_, lane_ids=tuple(ids), centerline=xy, s=s,
        heading=headings(xy), curvature=curvature(xy, s), speed_limit=np.full(len(s), v_lim),
        width=np.full(len(s), LANE_W), lane_index=lane_index, s_entry=0.0, s_exit=float(s[-1]),
    )


def _dist_to(route: Route, pts: np.ndarray) -> np.ndarray:
    d = pts[:, None, :] - route.centerline[None, :, :]
    return np.sqrt((d**2).sum(-1)).min(axis=1)


def zone_lines(a: Route, b: Route, half_width: float = LANE_W / 2) -> tuple[float, float]:
    """s_stop, s_target of route a where its corridor (width 2 * half_width) meets b's corridor.

    For routes that merge, the zone ends one lane width after the two centrelines coincide."""
    d = _dist_to(b, a.centerline)
    near = np.nonzero(d < 2 * half_width)[0]
    if not len(near):
        raise ValueError(f"{a.id} and {b.id} do not meet")
    i0 = near[0]
    same = np.nonzero(d[i0:] < 0.3)[0]
    if len(same):
        i1 = min(i0 + same[0] + int(2 * half_width / 0.5), len(a.s) - 1)
    else:
        i1 = near[near < i0 + len(near)][-1]
        # first contiguous run only
        run = np.nonzero(np.diff(near) > 1)[0]
        i1 = near[run[0]] if len(run) else near[-1]
    return float(a.s[i0]), float(a.s[i1])


def build(name, kind, lanes: dict[str, Lane], routes: list[tuple[str, str, str, list[str]]],
          zones: list[tuple[str, ZoneKind, list[str], list[tuple[str, str, PrioritySource]]]],
          v_lim: float = V50, major: tuple[str, ...] = ()) -> ScenarioMap:
    rs = tuple(_route(rid, e, x, pieces, lanes, v_lim) for rid, e, x, pieces in routes)
    by = {r.id: r for r in rs}
    czs = []
    for zid, zk, members, pairs in zones:
        zrs = []
        for r in members:
            others = [by[o] for o in members if o != r and by[o].entry_id != by[r].entry_id]
            lines = [zone_lines(by[r], o) for o in others]
            zrs.append(ZoneRoute(r, min(x[0] for x in lines), max(x[1] for x in lines)))
        poly = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
        czs.append(ConflictZone(zid, zk, poly, tuple(zrs), tuple(PriorityPair(h, lo, src) for h, lo, src in pairs)))
    entries = tuple(sorted({r.entry_id for r in rs}))
    exits = tuple(sorted({r.exit_id for r in rs}))
    return ScenarioMap(
        name=name, kind=kind, center=np.zeros(2), radius=50.0, frame=MapFrame(), lanes=tuple(lanes.values()),
        routes=rs, conflict_zones=tuple(czs),
        entries=tuple(Gate(e, lanes[next(r for r in routes if r[1] == e)[3][0]].id, np.zeros(2), 0.0) for e in entries),
        exits=tuple(Gate(x, "", np.zeros(2), 0.0) for x in exits), major_entries=major, source={"test": name},
    )


def _lanes(**pieces) -> dict[str, Lane]:
    out = {}
    for k, c in pieces.items():
        out[k] = Lane(k, c, np.full(len(c), LANE_W), V50, ())
    return out


def crossing(v_lim: float = V50, rule: bool = True) -> ScenarioMap:
    """main: (-100, 0) -> (100, 0); side: (0, -100) -> (0, 100); zone at the origin."""
    lanes = _lanes(m_in=line((-100, 0), (-10, 0)), m_x=line((-10, 0), (10, 0)), m_out=line((10, 0), (100, 0)),
                   s_in=line((0, -100), (0, -10)), s_x=line((0, -10), (0, 10)), s_out=line((0, 10), (0, 100)))
    pairs = [("main", "side", PrioritySource.SIGN)] if rule else []
    return build("crossing", SceneKind.MAIN_ROAD, lanes,
                 [("main", "W", "E", ["m_in", "m_x", "m_out"]), ("side", "S", "N", ["s_in", "s_x", "s_out"])],
                 [("z0", ZoneKind.CROSSING, ["main", "side"], pairs)], v_lim, major=("W",))


def merge() -> ScenarioMap:
    """side turns right from the south onto main's eastbound lane at (10, 0)."""
    lanes = _lanes(m_in=line((-100, 0), (-10, 0)), m_x=line((-10, 0), (10, 0)), m_out=line((10, 0), (100, 0)),
                   s_in=line((0, -100), (0, -10)), s_turn=arc((10, -10), 10.0, np.pi, np.pi / 2))
    return build("merge", SceneKind.MAIN_ROAD, lanes,
                 [("main", "W", "E", ["m_in", "m_x", "m_out"]), ("side", "S", "E", ["s_in", "s_turn", "m_out"])],
                 [("z0", ZoneKind.MERGING, ["main", "side"], [("main", "side", PrioritySource.SIGN)])], major=("W",))


def roundabout(radius: float = 15.0) -> ScenarioMap:
    """Ring counter-clockwise; circ: west -> ring (180..360 deg) -> east; entry: south -> ring at 300 deg."""
    r = radius
    a_join = np.deg2rad(300.0)
    join = (r * np.cos(a_join), r * np.sin(a_join))
    # entry: straight up x = -5, then a right-hand arc tangent to the ring at the join point
    tangent = np.array([np.sin(a_join), -np.cos(a_join)]) * -1  # CCW direction at the join
    p_start = np.array(join) - 12.0 * tangent  # a straight connector arriving along the tangent
    lanes = _lanes(
        w_in=line((-100, 0), (-r, 0)),
        ring_a=arc((0, 0), r, np.pi, a_join),
        ring_b=arc((0, 0), r, a_join, 2 * np.pi),
        e_out=line((r, 0), (100, 0)),
        s_in=line((p_start[0], -100), tuple(p_start - [0, 0]) if False else (p_start[0], p_start[1] - 8)),
        s_conn=np.vstack([line((p_start[0], p_start[1] - 8), tuple(p_start))[:-1], line(tuple(p_start), join)]),
    )
    return build("roundabout", SceneKind.ROUNDABOUT, lanes,
                 [("circ", "W", "E", ["w_in", "ring_a", "ring_b", "e_out"]),
                  ("entry", "S", "E", ["s_in", "s_conn", "ring_b", "e_out"])],
                 [("z0", ZoneKind.MERGING, ["circ", "entry"], [("circ", "entry", PrioritySource.ROUNDABOUT)])])


def same_entry() -> ScenarioMap:
    """Two routes of one entry: straight on and a right turn after 100 m (no conflict)."""
    lanes = _lanes(m_in=line((-100, 0), (0, 0)), m_out=line((0, 0), (100, 0)),
                   r_turn=arc((0, -10), 10.0, np.pi / 2, 0.0), r_out=line((10, -10), (10, -100)))
    return build("same_entry", SceneKind.MAIN_ROAD, lanes,
                 [("straight", "W", "E", ["m_in", "m_out"]), ("right", "W", "S", ["m_in", "r_turn", "r_out"])], [])


# --- shipped maps and placing vehicles -------------------------------------------------------

from pathlib import Path  # noqa: E402

MAPS = Path(__file__).resolve().parents[2] / "maps"


def shipped(name: str) -> ScenarioMap:
    """A shipped scenario map (maps/<name>.json); a missing one fails (SchemaError: file not found)."""
    from coopcli.map.scenario_io import load_scenario

    return load_scenario(MAPS / f"{name}.json")


def lines(m: ScenarioMap, zone_id: str, route_id: str) -> tuple[float, float]:
    z = next(z for z in m.conflict_zones if z.id == zone_id)
    zr = z.lines(route_id)
    return zr.s_stop, zr.s_target


def s_before(m: ScenarioMap, zone_id: str, route_id: str, d: float, length: float = 4.5) -> float:
    """Centre arc length of a vehicle whose front bumper is d metres before the route's stop line."""
    return lines(m, zone_id, route_id)[0] - d - 0.5 * length


def find_pair(m: ScenarioMap, kind: ZoneKind | None = None, source: PrioritySource | None = None,
              major_high: bool = False) -> tuple[str, str, str]:
    """(zone id, high route, low route) of the first priority pair matching the filters, where the
    low route meets this zone first (its first zone)."""
    by = {r.id: r for r in m.routes}
    for z in m.conflict_zones:
        if kind is not None and z.kind != kind:
            continue
        for p in z.priority:
            if source is not None and p.source != source:
                continue
            if major_high and not (by[p.high].entry_id in m.major_entries and by[p.low].entry_id not in m.major_entries):
                continue
            first_low = min((zz.lines(p.low).s_stop, zz.id) for zz in m.conflict_zones if zz.lines(p.low))[1]
            if first_low == z.id:
                return z.id, p.high, p.low
    raise LookupError("no matching pair")


def run(m: ScenarioMap, vehicles: list[tuple[str, float, float]], sets=None, driver=None, **kw):
    """Predict a scene of (route id, s, v) CAVs; sets: list of pair lists (default: one empty set).
    Returns (prediction, scene index, state)."""
    from coopcli.models.gap_acceptance import RuleGapAcceptance
    from coopcli.models.idm import IDM
    from coopcli.models.protocol import Driver
    from coopcli.prediction.priority_sets import from_pairs
    from coopcli.prediction.rollout import predict
    from coopcli.scene.index import build_scene_index
    from coopcli.scene.state import make_state

    idx = build_scene_index(m)
    rid = m.route_index()
    extra = {k: kw.pop(k) for k in ("is_cav", "t_slow", "candidate_routes", "nc", "length") if k in kw}
    st = make_state([rid[r] for r, _, _ in vehicles], [s for _, s, _ in vehicles], [v for _, _, v in vehicles],
                    len(m.routes), **extra)
    p = from_pairs(sets if sets is not None else [[]], st.n)
    drv = driver or Driver(IDM(), RuleGapAcceptance())
    return predict(idx, st, p, drv, **kw), idx, st
