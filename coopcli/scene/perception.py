"""What every driver perceives of the others, as dense pair tables (N vehicles, Z zones).

Routes of others are unknown to everyone (HDVs and CAVs alike, DESIGN.md): a vehicle j may still
take every route of its entry that runs through its position. An observer i is treated as
conflicting with j in zone z when i's own route conflicts there with *any* of j's possible
routes (at least as conservative as the single most conflicting route), j's stop line there is
the earliest and its target line the latest over those routes (in j's own arc-length frame), and
j has right of way when it has it on any of them. CAVs drop the CAVs on their NC list.
The tables change only when routes or positions along diverges change: rebuilt every planner
cycle and at reinsertions, never per step. Car following uses the true routes (physics).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from coopcli.scene.index import HOLD_CLEARANCE, SceneIndex

FAR = 1e6  # [m] line position of "not on this route": behind every vehicle (masks are the truth)


@dataclass(frozen=True)
class MapTables:
    """Per-map arrays, once per run. own_stop / own_target / own_hold (R, Z) [m] each route's lines
    (-FAR where the zone is not on it), on_zone (R, Z); same_entry (R, R); v_cap (R,) [m/s] the
    highest speed limit of each route; conflict, prio (Z, R, R) as in SceneIndex."""

    own_stop: np.ndarray
    own_target: np.ndarray
    own_hold: np.ndarray
    on_zone: np.ndarray
    same_entry: np.ndarray
    v_cap: np.ndarray
    conflict: np.ndarray
    prio: np.ndarray


def map_tables(idx: SceneIndex) -> MapTables:
    """The MapTables of a map, cached on the SceneIndex (frozen: built once per map; read-only use)."""
    return idx.derived("_map_tables", lambda: _build_map_tables(idx))


def _build_map_tables(idx: SceneIndex) -> MapTables:
    n_r, n_z = idx.n_routes, max(idx.n_zones, 1)
    stop = np.full((n_r, n_z), -FAR)
    target = np.full((n_r, n_z), -FAR)
    hold = np.full((n_r, n_z), -FAR)
    on = np.zeros((n_r, n_z), dtype=bool)
    for r in range(n_r):
        ks = np.nonzero(idx.rz_valid[r])[0]
        for n_k, k in enumerate(ks):  # rz is sorted by stop line
            z = idx.rz_zone[r, k]
            stop[r, z], target[r, z], on[r, z] = idx.rz_stop[r, k], idx.rz_target[r, k], True
            prev = idx.rz_zone[r, ks[n_k - 1]] if n_k else -1
            # don't block the box: halt at the previous zone's halt line when too close behind it
            if n_k and idx.rz_stop[r, k] - HOLD_CLEARANCE < idx.rz_target[r, ks[n_k - 1]]:
                hold[r, z] = hold[r, prev]
            else:
                hold[r, z] = idx.rz_stop[r, k]
    conflict = idx.conflict if idx.n_zones else np.zeros((1, n_r, n_r), dtype=bool)
    prio = idx.prio if idx.n_zones else np.zeros((1, n_r, n_r), dtype=bool)
    return MapTables(own_stop=stop, own_target=target, own_hold=hold, on_zone=on,
                     same_entry=idx.entry[:, None] == idx.entry[None, :], v_cap=idx.grid_vmax.max(axis=1),
                     conflict=conflict.astype(bool), prio=prio.astype(bool))


@dataclass(frozen=True)
class Perception:
    """conflict[i, j, z], j_prio[i, j, z] (N, N, Z) bool; j_stop, j_target (N, Z) [m] in j's frame;
    i_stop, i_target, i_hold (N, Z) [m] own lines; leader tables (N, N, S) per stretch: l_valid, l_lo, l_hi, l_off [m]."""

    conflict: np.ndarray
    j_prio: np.ndarray
    j_stop: np.ndarray
    j_target: np.ndarray
    i_stop: np.ndarray
    i_target: np.ndarray
    i_hold: np.ndarray
    l_valid: np.ndarray
    l_lo: np.ndarray
    l_hi: np.ndarray
    l_off: np.ndarray


def perceive(idx: SceneIndex, mt: MapTables, route: np.ndarray, s: np.ndarray, valid: np.ndarray) -> Perception:
    """The tables for vehicles on `route` (N,) at centre arc lengths s (N,), valid (N,)."""
    n = len(route)
    # cand[j, c]: j may still take route c (same entry, c runs through j's position; routes of one
    # entry share one stretch, their common start: slot 0)
    on, _ = idx.on_path(np.arange(idx.n_routes)[None, :], route[:, None], s[:, None])  # (N, R, S)
    cand = mt.same_entry[route] & on[..., 0]
    off = idx.sh_off[:, route, 0].T  # (N, R)
    cand[np.arange(n), route] = True
    cand &= valid[:, None]
    cf = cand.astype(np.float64)
    # conflict[i, j, z]: i's route conflicts in z with one of j's possible routes
    conflict = (mt.conflict[:, route, :].astype(np.float64) @ cf.T).transpose(1, 2, 0) > 0
    j_prio = (mt.prio.transpose(0, 2, 1)[:, route, :].astype(np.float64) @ cf.T).transpose(1, 2, 0) > 0
    pair = valid[:, None] & valid[None, :] & ~np.eye(n, dtype=bool)
    conflict &= pair[..., None]
    j_prio &= conflict
    # j's lines in its own frame: s_c = s_j + off[j, c]
    through = cand[:, :, None] & mt.on_zone[None]  # (N, R, Z)
    st = mt.own_stop[None] - off[:, :, None]
    tg = mt.own_target[None] - off[:, :, None]
    j_stop = np.where(through, st, np.inf).min(axis=1)
    j_target = np.where(through, tg, -np.inf).max(axis=1)
    j_stop = np.where(np.isfinite(j_stop), j_stop, FAR)
    j_target = np.where(np.isfinite(j_target), j_target, -FAR)
    ri, rj = route[:, None], route[None, :]
    return Perception(
        conflict=conflict, j_prio=j_prio, j_stop=j_stop, j_target=j_target,
        i_stop=mt.own_stop[route], i_target=mt.own_target[route], i_hold=mt.own_hold[route],
        l_valid=idx.sh_valid[ri, rj] & pair[..., None], l_lo=idx.sh_lo[ri, rj], l_hi=idx.sh_hi[ri, rj],
        l_off=idx.sh_off[ri, rj],
    )


class StepTables(NamedTuple):
    """The map as the step reads it (a NamedTuple of arrays: numba takes it as one argument).

    Own lines: own_stop, own_target, own_hold (R, Z) [m] (-FAR: zone not on the route), on_zone (R, Z),
    v_cap (R,) [m/s]. Shared paths (car following), indexed [route of i, route of j, stretch]: sh_valid
    (R, R, S), sh_lo, sh_hi, sh_off (R, R, S) [m] (`SceneIndex.sh_*`). Speed limits: grid_vmax (R, M)
    [m/s] on the grid of step ds [m].
    Perception (`perceive` as lookups): a vehicle on route r at s lies in region k of r (its position
    among the sorted breakpoints bp[r, :n_bp[r]] of the shared stretches: 2 m for the open interval
    before breakpoint m, 2 m + 1 at it), region_set[r, k] is the set u of routes it may still take;
    conflict_u[r_i, u, z] (R, U, Z): route r_i conflicts in z with a route of u; prio_u[r_i, u, z]:
    a route of u has right of way over r_i there (and conflicts); stop_u / target_u (U, Z) [m]: the
    earliest stop / latest target line over u in the frame of u's route (FAR / -FAR: none).
    route_zones (R, Zr) int: the zones on each route (the first n_route_zones[r]); conflict_any
    (R, R, Z): route r_i conflicts in z with a route a vehicle on r_j may take somewhere."""

    own_stop: np.ndarray
    own_target: np.ndarray
    own_hold: np.ndarray
    on_zone: np.ndarray
    v_cap: np.ndarray
    sh_valid: np.ndarray
    sh_lo: np.ndarray
    sh_hi: np.ndarray
    sh_off: np.ndarray
    grid_vmax: np.ndarray
    ds: float
    bp: np.ndarray
    n_bp: np.ndarray
    region_set: np.ndarray
    conflict_u: np.ndarray
    prio_u: np.ndarray
    stop_u: np.ndarray
    target_u: np.ndarray
    route_zones: np.ndarray
    n_route_zones: np.ndarray
    conflict_any: np.ndarray


def step_tables(idx: SceneIndex) -> StepTables:
    """The StepTables of a map, cached on the SceneIndex (built once per map)."""
    return idx.derived("_step_tables", lambda: _build_step_tables(idx, map_tables(idx)))


def _build_step_tables(idx: SceneIndex, mt: MapTables) -> StepTables:
    n_r = idx.n_routes
    n_z = mt.own_stop.shape[1]
    # routes c another vehicle on r may take where c's shared stretch [lo, hi] (r's frame) holds it
    # (routes of one entry share one stretch, their common start: slot 0)
    may = mt.same_entry & idx.sh_valid[..., 0].T  # may[r, c]
    may[np.arange(n_r), np.arange(n_r)] = False  # its own route is always in the set
    lo, hi = idx.sh_lo[..., 0].T, idx.sh_hi[..., 0].T  # [r, c]
    bps = [np.unique(np.concatenate([lo[r, may[r]], hi[r, may[r]]])) for r in range(n_r)]
    m_bp = max([len(b) for b in bps] + [1])
    bp = np.full((n_r, m_bp), np.inf)
    n_bp = np.zeros(n_r, dtype=np.intp)
    region_set = np.zeros((n_r, 2 * m_bp + 1), dtype=np.intp)
    sets: dict[tuple[int, bytes], int] = {}
    rows: list[tuple[int, np.ndarray]] = []
    for r, b in enumerate(bps):
        bp[r, :len(b)], n_bp[r] = b, len(b)
        # a representative position of every region: before, at and between the breakpoints
        reps = []
        for k in range(2 * len(b) + 1):
            if k % 2:
                reps.append(b[k // 2])
            elif not len(b):
                reps.append(0.0)
            elif k == 0:
                reps.append(b[0] - 1.0)
            elif k == 2 * len(b):
                reps.append(b[-1] + 1.0)
            else:
                reps.append(0.5 * (b[k // 2 - 1] + b[k // 2]))
        for k, x in enumerate(reps):
            cand = may[r] & (lo[r] <= x) & (x <= hi[r])
            cand[r] = True
            key = (r, np.packbits(cand).tobytes())
            if key not in sets:
                sets[key] = len(rows)
                rows.append((r, cand))
            region_set[r, k] = sets[key]
        region_set[r, 2 * len(b) + 1:] = region_set[r, 2 * len(b)]
    n_u = len(rows)
    route_zones = np.zeros((n_r, max(int(mt.on_zone.sum(axis=1).max()), 1)), dtype=np.intp)
    for r in range(n_r):
        zs = np.nonzero(mt.on_zone[r])[0]
        route_zones[r, :len(zs)] = zs
    cand_u = np.array([c for _, c in rows]).reshape(n_u, n_r)  # (U, R)
    r_u = np.array([r for r, _ in rows], dtype=np.intp)
    cf = cand_u.astype(np.float64)
    conflict_u = (mt.conflict.astype(np.float64) @ cf.T).transpose(1, 2, 0) > 0  # [r_i, u, z]
    prio_u = (mt.prio.transpose(0, 2, 1).astype(np.float64) @ cf.T).transpose(1, 2, 0) > 0
    prio_u &= conflict_u
    conflict_any = np.zeros((n_r, n_r, n_z), dtype=bool)
    for r in range(n_r):
        conflict_any[:, r] = conflict_u[:, np.unique(region_set[r]), :].any(axis=1)
    off = idx.sh_off[..., 0].T[r_u]  # (U, R): s_c = s + off[u, c]
    through = cand_u[:, :, None] & mt.on_zone[None]  # (U, R, Z)
    st = np.where(through, mt.own_stop[None] - off[:, :, None], np.inf).min(axis=1)
    tg = np.where(through, mt.own_target[None] - off[:, :, None], -np.inf).max(axis=1)
    return StepTables(
        own_stop=mt.own_stop, own_target=mt.own_target, own_hold=mt.own_hold, on_zone=mt.on_zone,
        v_cap=mt.v_cap.astype(np.float64), sh_valid=idx.sh_valid.astype(bool), sh_lo=idx.sh_lo.astype(np.float64),
        sh_hi=idx.sh_hi.astype(np.float64), sh_off=idx.sh_off.astype(np.float64),
        grid_vmax=np.ascontiguousarray(idx.grid_vmax, dtype=np.float64), ds=float(idx.ds),
        bp=bp, n_bp=n_bp, region_set=region_set, conflict_u=np.ascontiguousarray(conflict_u),
        prio_u=np.ascontiguousarray(prio_u),
        stop_u=np.where(np.isfinite(st), st, FAR), target_u=np.where(np.isfinite(tg), tg, -FAR),
        route_zones=route_zones, n_route_zones=mt.on_zone.sum(axis=1).astype(np.intp), conflict_any=conflict_any)


def regions(tb: StepTables, route: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(...) int: the perception region of vehicles on `route` at centre s [m] (see StepTables)."""
    bp = tb.bp[route]  # (..., M)
    k = np.sum(bp < s[..., None], axis=-1)
    at = np.take_along_axis(np.concatenate([bp, np.full(bp.shape[:-1] + (1,), np.inf)], axis=-1),
                            k[..., None], axis=-1)[..., 0] == s
    return 2 * k + at
