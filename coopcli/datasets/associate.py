"""Which route each vehicle track took, and where along it (s, lateral) at every sample.

Rules (thresholds are module constants, reasons in docs/datasets.md):
- Only vehicles (car, truck, bus, motorcycle) are associated. Bicycles and pedestrians are kept
  aside (kept in the table without a route, counted); `other` (trailers, unknown) likewise.
- The scene part of a track is its samples within the scene circle (`scenario.center`, `radius`).
  A vehicle that never enters the scene is counted as outside and gets no route.
- Candidates: if the first in-scene sample lies within `ENTRY_DISTANCE` of an entry gate, heading
  within `ENTRY_HEADING` of the gate's (the track entered the scene there), the routes of the
  nearest such entry; else (the track starts inside the scene) every route.
- Score per candidate over up to `CHOICE_SAMPLES` evenly spaced scene samples, projected onto the
  route: mean |lateral| + HEADING_WEIGHT * mean |heading error|. The best candidate (first in map
  order on a tie) is taken if mean |lateral| <= LATERAL_TOLERANCE and mean |heading error|
  <= HEADING_TOLERANCE; else the vehicle is unassociated.
- Lane changes (second pass, for the in-scene vehicles the first pass left without a route): every
  route is a candidate, scored as a lane-change-tolerant corridor: a choice sample's offset is
  its distance to the route or, when nearer and heading the same way (BESIDE_HEADING), to a lane
  of the map running beside the route (`RouteCorridor`: other lanes of a multi-lane road or ring,
  up to two lanes over, also lanes no route uses). Accepted with the same tolerances on the mean
  corridor offset and heading error; among acceptable routes the lowest corridor score plus
  OWN_WEIGHT * mean |lateral| to the route itself (the lane driven most) wins. This also places
  vehicles that appear or vanish inside the scene on another lane than their entry's.
- Unassociated vehicles in the scene get a reason: `standing` (moved less than STANDING_DISTANCE
  within the scene: parked or waiting all the time; not counted as passing through), `u_turn`
  (turned by more than U_TURN within the scene, which no route of the map does, and its approach up
  to TURN_BACK fits no route either; when it does, the vehicle keeps that route up to the turn and
  its rows after the turn get none), `wrong_way` (the best route's mean heading error above 90 deg),
  else `off_route`.
- s and lateral come from projecting every sample of an associated track onto its route.

Speed: nothing loops over tracks. Projection uses `RouteGrid` (exact, same answer as
`coopcli.geometry.polyline.project`, but only on the few segments near each point; grids are built
once per route and cached). Scoring projects the choice samples of all tracks that have a route as
candidate at once, per route; a candidate whose choice samples lie far enough from it that a lower bound of its score (exact in the
grid band, nearest-vertex distance outside) exceeds any acceptable score is ruled out without projecting them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from coopcli.datasets.canonical import VEHICLE_CLASSES, VRU_CLASSES, string_column, wrap
from coopcli.datasets.route_index import BAND, BESIDE_HEADING, RouteCorridor, RouteGrid
from coopcli.map.scenario import Route, ScenarioMap

LATERAL_TOLERANCE = 2.0  # [m] mean |lateral offset| of an associated track (about half a lane)
HEADING_TOLERANCE = 0.5  # [rad] mean |heading error| of an associated track (~29 deg)
HEADING_WEIGHT = 2.0  # [m/rad] weight of the heading error against the lateral offset in the score
ENTRY_DISTANCE = 10.0  # [m] a first scene sample this close to an entry gate entered through it
ENTRY_HEADING = np.pi / 2  # [rad] and heading at most this far from the gate's
CHOICE_SAMPLES = 100  # scene samples per track used to choose the route
OWN_WEIGHT = 0.25  # [-] second pass: weight of the mean |lateral| to the route itself (tie-break between parallel routes)
STANDING_DISTANCE = 5.0  # [m] a vehicle whose scene samples all lie this close to its first one stood (parked)
U_TURN = np.deg2rad(150.0)  # [rad] net heading change within the scene that makes a U-turn
TURN_BACK = np.deg2rad(90.0)  # [rad] a U-turn keeps its route up to where it has turned this far
REASONS = ("standing", "u_turn", "wrong_way", "off_route")  # why an in-scene vehicle has no route


@dataclass(frozen=True)
class AssociationSummary:
    """Counts of one association: tracks; vehicles (car/truck/bus/motorcycle) and how many of
    them entered the scene and got a route; VRUs (bicycle/pedestrian) and others kept aside;
    unassociated: (reason, count) for the in-scene vehicles without a route (REASONS order, only
    reasons that occur)."""

    tracks: int
    vehicles: int
    vehicles_in_scene: int
    associated: int
    vrus: int
    others: int
    unassociated: tuple[tuple[str, int], ...] = ()

    @property
    def standing(self) -> int:
        """In-scene vehicles without a route that stood all the time (parked): not passing through."""
        return dict(self.unassociated).get("standing", 0)

    @property
    def passing(self) -> int:
        """Vehicles that passed through the scene: in the scene and not standing without a route."""
        return self.vehicles_in_scene - self.standing

    @property
    def associated_share(self) -> float:
        """Share of the vehicles passing through the scene that got a route (NaN without such vehicles)."""
        return self.associated / self.passing if self.passing else float("nan")


ACCEPTABLE_SCORE = LATERAL_TOLERANCE + HEADING_WEIGHT * HEADING_TOLERANCE  # [m] worst score of an accepted route
_GRID_CACHE: dict[int, tuple[Route, RouteGrid]] = {}
_GRID_CACHE_SIZE = 256
_CORRIDOR_CACHE: dict[tuple[int, int], tuple[Route, ScenarioMap, RouteCorridor]] = {}


def route_grid(route: Route) -> RouteGrid:
    """The (cached) projection grid of a route."""
    hit = _GRID_CACHE.get(id(route))
    if hit is not None and hit[0] is route:
        return hit[1]
    grid = RouteGrid.of_route(route)
    if len(_GRID_CACHE) >= _GRID_CACHE_SIZE:
        _GRID_CACHE.pop(next(iter(_GRID_CACHE)))
    _GRID_CACHE[id(route)] = (route, grid)
    return grid


def route_corridor(route: Route, scenario: ScenarioMap) -> RouteCorridor:
    """The (cached) lanes of `scenario` beside `route`."""
    key = (id(route), id(scenario))
    hit = _CORRIDOR_CACHE.get(key)
    if hit is not None and hit[0] is route and hit[1] is scenario:
        return hit[2]
    corridor = RouteCorridor.build(route, scenario.lanes, route_grid(route))
    if len(_CORRIDOR_CACHE) >= _GRID_CACHE_SIZE:
        _CORRIDOR_CACHE.pop(next(iter(_CORRIDOR_CACHE)))
    _CORRIDOR_CACHE[key] = (route, scenario, corridor)
    return corridor


@dataclass(frozen=True)
class RouteChoice:
    """Per track (t,): route index into scenario.routes (-1: none), and the best candidate's mean
    |lateral| [m] and mean |heading error| [rad] (NaN when the track never enters the scene, or
    when every candidate was ruled out without projecting all its samples); reason (object): ""
    with a route, "outside" when never in the scene, else one of REASONS; last_row (int): the last
    row (index into xy) on the route, -1 for the whole track (a U-turn keeps its route up to the turn)."""

    route: np.ndarray
    lateral: np.ndarray
    heading_error: np.ndarray
    reason: np.ndarray
    last_row: np.ndarray


def _track_bounds(tracks: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(start, stop) row indices of each track in a table sorted by (recording_id, track_id, t)."""
    n = len(tracks)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    rec, _ = pd.factorize(tracks["recording_id"], sort=False)
    tid = tracks["track_id"].to_numpy()
    change = np.r_[True, (rec[1:] != rec[:-1]) | (tid[1:] != tid[:-1])]
    start = np.flatnonzero(change)
    return start, np.r_[start[1:], n].astype(np.int64)


def _choice_rows(first: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(owner, position among the track's in-scene samples) of the up to CHOICE_SAMPLES evenly spaced
    picks per track: np.unique(np.linspace(0, m - 1, min(CHOICE_SAMPLES, m)).round()) vectorized."""
    k = np.minimum(count, CHOICE_SAMPLES)
    owner = np.repeat(np.arange(len(count)), k)
    j = np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
    kk, mm = k[owner], count[owner]
    step = np.where(kk > 1, (mm - 1) / np.maximum(kk - 1, 1), 0.0)
    pos = np.where(j == kk - 1, mm - 1, j * step)  # linspace: arange * step, last one exactly stop
    pos = np.round(pos).astype(np.int64)
    keep = np.r_[True, (owner[1:] != owner[:-1]) | (pos[1:] != pos[:-1])] if len(pos) else np.zeros(0, bool)
    return owner[keep], pos[keep]


def choose_routes(scenario: ScenarioMap, xy: np.ndarray, heading: np.ndarray, start: np.ndarray, stop: np.ndarray,
                  *, exact: bool = False) -> RouteChoice:
    """The route of each vehicle track (rows start[i]:stop[i] of xy (n, 2) [m], heading (n,) [rad]).

    `exact` projects every choice sample (also of candidates that cannot be accepted) so the best
    candidate's lateral and heading error are always given (slower; `match_route` uses it)."""
    routes = scenario.routes
    n_t = len(start)
    out = RouteChoice(np.full(n_t, -1, dtype=np.int64), np.full(n_t, np.nan), np.full(n_t, np.nan),
                      np.full(n_t, "outside", dtype=object), np.full(n_t, -1, dtype=np.int64))
    if n_t == 0 or not routes:
        return out
    cx, cy = float(scenario.center[0]), float(scenario.center[1])
    inside = np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) <= scenario.radius
    # in-scene rows of the tracks, in track order: owner and rank within the track
    lengths = stop - start
    owner_all = np.repeat(np.arange(n_t), lengths)
    rows_all = np.arange(len(owner_all)) - np.repeat(np.cumsum(lengths) - lengths, lengths) + np.repeat(start, lengths)
    ins = inside[rows_all]
    in_rows, in_owner = rows_all[ins], owner_all[ins]
    count = np.bincount(in_owner, minlength=n_t)
    entered = count > 0
    first_pos = np.r_[0, np.cumsum(count)[:-1]]
    # candidates: the nearest entry gate within ENTRY_DISTANCE and ENTRY_HEADING of the first scene sample
    cand = np.zeros((n_t, len(routes)), dtype=bool)
    tr = np.flatnonzero(entered)
    p0 = xy[in_rows[first_pos[tr]]]
    h0 = heading[in_rows[first_pos[tr]]]
    gate_of = np.full(len(tr), -1)
    if scenario.entries:
        gpos = np.array([g.position for g in scenario.entries], dtype=float)
        ghead = np.array([g.heading for g in scenario.entries], dtype=float)
        # d[i, g]: distance of track i's first scene sample to gate g
        d = np.hypot(gpos[None, :, 0] - p0[:, 0:1], gpos[None, :, 1] - p0[:, 1:2])
        ok = (d <= ENTRY_DISTANCE) & (np.abs(wrap(h0[:, None] - ghead[None, :])) <= ENTRY_HEADING)
        dd = np.where(ok, d, np.inf)
        last_min = len(gpos) - 1 - np.argmin(dd[:, ::-1], axis=1)  # ties: the later gate, as a sequential <= scan
        gate_of = np.where(np.isfinite(dd.min(axis=1)), last_min, -1)
    entry_ids = [g.id for g in scenario.entries]
    route_entry = np.array([r.entry_id for r in routes], dtype=object)
    for g in np.unique(gate_of):
        sel = tr[gate_of == g]
        mask = route_entry == entry_ids[g] if g >= 0 else np.zeros(len(routes), bool)
        cand[sel] = mask if mask.any() else True
    # choice samples
    p_owner, p_pos = _choice_rows(first_pos[tr], count[tr])
    p_track = tr[p_owner]
    p_rows = in_rows[first_pos[tr][p_owner] + p_pos]
    n_pick = np.bincount(p_track, minlength=n_t).astype(float)
    lat_mean = np.full((n_t, len(routes)), np.inf)
    dh_mean = np.full((n_t, len(routes)), np.inf)
    for r_i, route in enumerate(routes):
        use = cand[p_track, r_i]
        if not use.any():
            continue
        grid = route_grid(route)
        pt, q, hq = p_track[use], xy[p_rows[use]], heading[p_rows[use]]
        s, lat, ok = grid.project(q, exact_outside=False)
        dh = np.abs(wrap(hq - np.interp(s, route.s, np.unwrap(route.heading))))
        # lower bound of each track's score on this route: exact terms in the band, outside it
        # |lateral| >= the KD-tree bound (> BAND) and heading error >= 0
        bound = np.where(ok, np.abs(lat) + HEADING_WEIGHT * np.where(ok, dh, 0.0), 0.0)
        far_idx = np.flatnonzero(~ok)
        if len(far_idx):
            bound[far_idx] = np.maximum(grid.lower_bound(q[far_idx]), BAND)
        ruled_out = np.bincount(pt, weights=bound, minlength=n_t) / np.maximum(n_pick, 1) > ACCEPTABLE_SCORE
        need = ~ok & (exact | ~ruled_out[pt])
        if need.any():
            idx = np.flatnonzero(need)
            s[idx], lat[idx] = grid.project_far(q[idx])
            dh[idx] = np.abs(wrap(hq[idx] - np.interp(s[idx], route.s, np.unwrap(route.heading))))
        done = ok | need
        tracks_r = np.unique(pt)
        complete = tracks_r[np.bincount(pt[done], minlength=n_t)[tracks_r] == n_pick[tracks_r]]
        if len(complete) == 0:
            continue
        keep = done & np.isin(pt, complete)
        lat_mean[complete, r_i] = _group_mean(pt[keep], np.abs(lat[keep]), complete)
        dh_mean[complete, r_i] = _group_mean(pt[keep], dh[keep], complete)
    score = np.where(cand, lat_mean + HEADING_WEIGHT * dh_mean, np.inf)
    best = np.argmin(score, axis=1)  # first in map order on a tie
    k = np.arange(n_t)
    b_lat, b_dh = lat_mean[k, best], dh_mean[k, best]
    has = entered & np.isfinite(score[k, best])
    out.lateral[has], out.heading_error[has] = b_lat[has], b_dh[has]
    accept = has & (b_lat <= LATERAL_TOLERANCE) & (b_dh <= HEADING_TOLERANCE)
    out.route[accept] = best[accept]
    redo = entered & ~accept
    if redo.any():
        c_route, c_lat, c_dh = _corridor_choice(scenario, xy, heading, p_track, p_rows, redo)
        placed = c_route >= 0
        out.route[placed] = c_route[placed]
        out.lateral[placed], out.heading_error[placed] = c_lat[placed], c_dh[placed]
    out.reason[entered] = ""
    left = np.flatnonzero(entered & (out.route < 0))
    if len(left):
        out.reason[left] = _reasons(xy, heading, in_rows, first_pos, count, p_track, p_rows, left, out.heading_error)
        u_turn = left[out.reason[left] == "u_turn"]
        if len(u_turn):
            _until_the_turn(scenario, xy, heading, p_track, p_rows, u_turn, out)
    return out


def _until_the_turn(scenario: ScenarioMap, xy: np.ndarray, heading: np.ndarray, p_track: np.ndarray,
                    p_rows: np.ndarray, u_turn: np.ndarray, out: RouteChoice) -> None:
    """A U-turn's approach, up to where it has turned by TURN_BACK, on its route (second pass): the
    vehicle came through an entry and met the scene's traffic; the rows after the turn get no route."""
    same = np.r_[False, p_track[1:] == p_track[:-1]]
    step = np.where(same, wrap(np.diff(heading[p_rows], prepend=0.0)), 0.0)
    cum = np.cumsum(step)
    turned = np.abs(cum - cum[np.searchsorted(p_track, p_track)])  # p_track is sorted: first sample of each track
    mine = np.isin(p_track, u_turn)
    keep = mine & (turned < TURN_BACK)
    # only the samples before the first one past TURN_BACK (the way back may turn the total down again)
    past = np.where(mine & (turned >= TURN_BACK), p_track, -1)
    first_past = np.full(len(out.route), np.iinfo(np.int64).max)
    idx = np.flatnonzero(past >= 0)
    np.minimum.at(first_past, past[idx], idx)
    keep &= np.arange(len(p_track)) < first_past[p_track]
    redo = np.zeros(len(out.route), dtype=bool)
    redo[u_turn] = True
    c_route, c_lat, c_dh = _corridor_choice(scenario, xy, heading, p_track[keep], p_rows[keep], redo)
    placed = np.flatnonzero(redo & (c_route >= 0))
    last = np.zeros(len(out.route), dtype=np.int64)
    np.maximum.at(last, p_track[keep], p_rows[keep])
    out.route[placed], out.lateral[placed], out.heading_error[placed] = c_route[placed], c_lat[placed], c_dh[placed]
    out.reason[placed] = ""
    out.last_row[placed] = last[placed]


def _corridor_choice(scenario: ScenarioMap, xy: np.ndarray, heading: np.ndarray, p_track: np.ndarray,
                     p_rows: np.ndarray, redo: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Second pass (module docstring) for the tracks `redo` (t,) bool: (route (t,) or -1, mean
    corridor offset [m], mean heading error [rad]) per track."""
    routes = scenario.routes
    n_t = len(redo)
    use = redo[p_track]
    pt, q, hq = p_track[use], xy[p_rows[use]], heading[p_rows[use]]
    tracks = np.flatnonzero(redo)
    # corr/dh/own[i, r]: track i's mean corridor offset, heading error, |lateral| on route r
    corr = np.full((n_t, len(routes)), np.inf)
    dhm, own = corr.copy(), corr.copy()
    for r_i, route in enumerate(routes):
        s, lat = route_grid(route).project(q)[:2]
        dh = np.abs(wrap(hq - np.interp(s, route.s, np.unwrap(route.heading))))
        d_b, h_b = route_corridor(route, scenario).nearest(q)
        dh_b = np.abs(wrap(hq - np.nan_to_num(h_b)))
        beside = (d_b < np.abs(lat)) & (dh_b <= BESIDE_HEADING)
        corr[tracks, r_i] = _group_mean(pt, np.where(beside, d_b, np.abs(lat)), tracks)
        dhm[tracks, r_i] = _group_mean(pt, np.where(beside, dh_b, dh), tracks)
        own[tracks, r_i] = _group_mean(pt, np.abs(lat), tracks)
    ok = (corr <= LATERAL_TOLERANCE) & (dhm <= HEADING_TOLERANCE)
    score = np.where(ok, corr + HEADING_WEIGHT * dhm + OWN_WEIGHT * own, np.inf)
    best = np.argmin(score, axis=1)
    k = np.arange(n_t)
    found = np.isfinite(score[k, best])
    return np.where(found, best, -1), np.where(found, corr[k, best], np.nan), np.where(found, dhm[k, best], np.nan)


def _reasons(xy: np.ndarray, heading: np.ndarray, in_rows: np.ndarray, first_pos: np.ndarray, count: np.ndarray,
             p_track: np.ndarray, p_rows: np.ndarray, tracks: np.ndarray, heading_error: np.ndarray) -> np.ndarray:
    """Why each of `tracks` (in the scene, without a route) has none: one of REASONS."""
    n_t = len(count)
    # standing: every scene sample within STANDING_DISTANCE of the first (max over the in-scene rows)
    owner = np.repeat(np.arange(n_t), count)
    d = np.linalg.norm(xy[in_rows] - xy[in_rows[np.repeat(first_pos, count)]], axis=1)
    reach = np.zeros(n_t)
    np.maximum.at(reach, owner, d)
    # net heading change over the choice samples (time order, dense enough for wrapped steps)
    same = np.r_[False, p_track[1:] == p_track[:-1]]
    step = np.where(same, wrap(np.diff(heading[p_rows], prepend=0.0)), 0.0)
    turn = np.abs(np.bincount(p_track, weights=step, minlength=n_t))
    out = np.full(len(tracks), "off_route", dtype=object)
    he = heading_error[tracks]
    out[np.nan_to_num(he) > np.pi / 2] = "wrong_way"
    out[turn[tracks] > U_TURN] = "u_turn"
    out[reach[tracks] < STANDING_DISTANCE] = "standing"
    return out


def _group_mean(owner: np.ndarray, values: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Mean of `values` per owner for each of `groups` (sorted, each owning at least one value)."""
    order = np.argsort(owner, kind="stable")
    o, v = owner[order], values[order]
    lo, hi = np.searchsorted(o, groups), np.searchsorted(o, groups, side="right")
    return np.add.reduceat(v, lo) / (hi - lo)


def merged_reasons(summaries: list[AssociationSummary]) -> tuple[tuple[str, int], ...]:
    """The (reason, count) pairs of several summaries added up, in REASONS order."""
    total = {r: sum(dict(s.unassociated).get(r, 0) for s in summaries) for r in REASONS}
    return tuple((r, n) for r, n in total.items() if n)


def unassociated_text(reasons: tuple[tuple[str, int], ...]) -> str:
    """E.g. "2 standing (not passing the scene), 1 off the routes"."""
    words = {"standing": "standing (not passing the scene)", "u_turn": "U-turn", "wrong_way": "wrong way",
             "off_route": "off the routes"}  # fmt: skip
    return ", ".join(f"{n} {words[r]}" for r, n in reasons)


def match_route(scenario: ScenarioMap, xy: np.ndarray, heading: np.ndarray) -> tuple[Route | None, float, float]:
    """The route a vehicle track (xy (n, 2) [m], heading (n,) [rad], in time order) took:
    (route or None, mean |lateral| [m], mean |heading error| [rad]) of the best candidate."""
    xy = np.asarray(xy, dtype=float)
    c = choose_routes(scenario, xy, np.asarray(heading, dtype=float), np.array([0]), np.array([len(xy)]), exact=True)
    r = int(c.route[0])
    return (scenario.routes[r] if r >= 0 else None), float(c.lateral[0]), float(c.heading_error[0])


def associate(tracks: pd.DataFrame, scenario: ScenarioMap) -> tuple[pd.DataFrame, AssociationSummary]:
    """Add `route_id` (string, NA without a route), `s` and `lateral` [m] (NaN without a route) to
    canonical tracks in the map's frame (sorted by recording_id, track_id, t)."""
    n = len(tracks)
    xy = tracks[["x", "y"]].to_numpy(float)
    heading = tracks["heading"].to_numpy(float)
    start, stop = _track_bounds(tracks)
    cls = tracks["agent_class"].iloc[start].astype(str).to_numpy() if n else np.zeros(0, dtype=object)
    is_vehicle = np.isin(cls, [c.value for c in VEHICLE_CLASSES])
    is_vru = np.isin(cls, [c.value for c in VRU_CLASSES])
    veh = np.flatnonzero(is_vehicle)
    cx, cy = float(scenario.center[0]), float(scenario.center[1])
    inside = np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) <= scenario.radius if n else np.zeros(0, bool)
    in_scene = np.add.reduceat(inside, start) > 0 if n else np.zeros(0, bool)
    choice = choose_routes(scenario, xy, heading, start[veh], stop[veh])
    s_all = np.full(n, np.nan)
    lat_all = np.full(n, np.nan)
    route_code = np.full(n, -1, dtype=np.int64)
    lengths = stop - start
    last = choice.last_row
    lengths[veh] = np.where(last >= 0, last - start[veh] + 1, lengths[veh])  # a U-turn: up to the turn
    for r_i, route in enumerate(scenario.routes):
        tr = veh[choice.route == r_i]
        if len(tr) == 0:
            continue
        rows = np.repeat(start[tr], lengths[tr]) + (np.arange(int(lengths[tr].sum())) - np.repeat(np.cumsum(lengths[tr]) - lengths[tr], lengths[tr]))
        s_all[rows], lat_all[rows], _ = route_grid(route).project(xy[rows])
        route_code[rows] = r_i
    out = tracks.copy()
    out["route_id"] = string_column(route_code, [r.id for r in scenario.routes])
    out["s"] = s_all
    out["lateral"] = lat_all
    reasons = [str(r) for r in choice.reason if r in REASONS]
    summary = AssociationSummary(
        tracks=len(start),
        vehicles=int(is_vehicle.sum()),
        vehicles_in_scene=int((is_vehicle & in_scene).sum()),
        associated=int((choice.route >= 0).sum()),
        vrus=int(is_vru.sum()),
        others=int((~is_vehicle & ~is_vru).sum()),
        unassociated=tuple((r, reasons.count(r)) for r in REASONS if r in reasons),
    )
    return out, summary
