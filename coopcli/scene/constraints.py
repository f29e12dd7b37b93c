"""Which CAV pairs a priority set constrains where: the rows of space-time constraints, one place
for the planners' derivation (`planning.constraints.constraints_of`) and the predictor that applies
them (`prediction.exact`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.compiled import njit
from coopcli.scene.cav import _lost_jit, rejected_candidates
from coopcli.scene.index import SceneIndex
from coopcli.scene.perception import map_tables
from coopcli.scene.state import SceneState


@dataclass(frozen=True)
class ScenePairs:
    """The CAV pair tables of one scene (N vehicles, Kp zones per route pair, Z zones), read-only.

    live (N, N, Kp) bool: CAVs i and j conflict in their k-th shared zone (idx.rp_*) and neither has
    left it (rear past the target line); conflicting (N, N) bool: live anywhere. zone (N, N, Kp) int
    the zone of that k-th conflict (idx.rp_zone of the routes); target_i / stop_j (N, N, Kp) [m] i's
    target line and j's stop line there (idx.rp_target_a / rp_stop_b). cz (N, N, Z) bool: the true
    routes of CAVs i and j conflict in zone z (the map's conflict, wherever the vehicles are).
    nc (N, N) bool: CAVs i != j that conflict nowhere ahead (the NC lists)."""

    live: np.ndarray
    conflicting: np.ndarray
    zone: np.ndarray
    target_i: np.ndarray
    stop_j: np.ndarray
    cz: np.ndarray
    nc: np.ndarray


def scene_pairs(idx: SceneIndex, st: SceneState) -> ScenePairs:
    """The `ScenePairs` of a scene. A planner cycle asks for them many times on one scene (NC lists,
    committed pairs, every prediction and its constraints): remembered for the last few scenes,
    keyed on the map's identity and the values of the state's arrays they read (so a state changed
    in place is a new key)."""
    key = (st.route.dtype.char, st.s.dtype.char, st.length.dtype.char, st.valid.dtype.char, st.is_cav.dtype.char,
           st.route.tobytes(), st.s.tobytes(), st.length.tobytes(), st.valid.tobytes(), st.is_cav.tobytes())
    hit = _PAIRS.get(key)
    if hit is None or hit[0] is not idx:
        if len(_PAIRS) >= PAIRS_CACHE:
            _PAIRS.pop(next(iter(_PAIRS)))
        hit = (idx, _scene_pairs(idx, st))
        _PAIRS[key] = hit
    return hit[1]


def live_pair_zones(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """live[i, j, k] (N, N, Kp) bool, read-only: `ScenePairs.live` of the scene."""
    return scene_pairs(idx, st).live


PAIRS_CACHE = 64  # scenes remembered (oldest dropped first): a batch of runs (experiments.spec.BATCH = 16)
# plans its cycles side by side, each scene asked for again after the others' predictions
_PAIRS: dict[tuple, tuple[SceneIndex, ScenePairs]] = {}


def _scene_pairs(idx: SceneIndex, st: SceneState) -> ScenePairs:
    """`ScenePairs` compiled (`_scene_pairs_numpy`: the reference; a planner cycle's NC lists are
    mostly this, and a cycle of a scene of 10 pays ~15 small array calls for it in numpy)."""
    tables = idx.derived("_pair_rows_by_route_pair", lambda: _by_route_pair(idx))
    rear = st.s - 0.5 * st.length
    out = ScenePairs(*_scene_pairs_jit(np.ascontiguousarray(st.route, dtype=np.intp), rear, st.valid & st.is_cav,
                                       idx.n_routes, *tables))
    for a in vars(out).values():
        a.flags.writeable = False
    return out


@njit(cache=True)
def _scene_pairs_jit(route, rear, cav, n_r, valid, target_a, target_b, zone, stop_b, conflict):
    n, kp, n_z = len(route), valid.shape[1], conflict.shape[1]
    live = np.zeros((n, n, kp), dtype=np.bool_)
    conflicting = np.zeros((n, n), dtype=np.bool_)
    zone_o = np.empty((n, n, kp), dtype=zone.dtype)
    target_i = np.empty((n, n, kp), dtype=target_a.dtype)
    stop_j = np.empty((n, n, kp), dtype=stop_b.dtype)
    cz = np.zeros((n, n, n_z), dtype=np.bool_)
    nc = np.zeros((n, n), dtype=np.bool_)
    for i in range(n):
        for j in range(n):
            rr = route[i] * n_r + route[j]
            both = cav[i] and cav[j]
            for k in range(kp):
                zone_o[i, j, k] = zone[rr, k]
                target_i[i, j, k] = target_a[rr, k]
                stop_j[i, j, k] = stop_b[rr, k]
                if both and i != j and valid[rr, k] and rear[i] <= target_a[rr, k] and rear[j] <= target_b[rr, k]:
                    live[i, j, k] = True
                    conflicting[i, j] = True
            if both:
                for z in range(n_z):
                    cz[i, j, z] = conflict[rr, z]
                nc[i, j] = i != j and not conflicting[i, j]
    return live, conflicting, zone_o, target_i, stop_j, cz, nc


def _scene_pairs_numpy(idx: SceneIndex, st: SceneState) -> ScenePairs:
    n = st.n
    cav = st.valid & st.is_cav
    valid, target_a, target_b, zone, stop_b, conflict = idx.derived("_pair_rows_by_route_pair",
                                                                    lambda: _by_route_pair(idx))
    rr = (st.route[:, None] * idx.n_routes + st.route[None, :]).ravel()  # the route pair of each vehicle pair

    def of_pairs(table: np.ndarray) -> np.ndarray:  # (R * R, K) -> (N, N, K)
        return table.take(rr, axis=0).reshape(n, n, -1)

    target_i = of_pairs(target_a)
    rear = st.s - 0.5 * st.length
    # live[i, j, k]: zone k of the route pair is conflicting and ahead of both rears
    live = of_pairs(valid)
    live = live & (rear[:, None, None] <= target_i) & (rear[None, :, None] <= of_pairs(target_b))
    pair = cav[:, None] & cav[None, :] & ~np.eye(n, dtype=bool)
    live = live & pair[..., None]
    cz = of_pairs(conflict) & cav[:, None, None] & cav[None, :, None]
    conflicting = live.any(axis=-1)
    out = ScenePairs(live=live, conflicting=conflicting, zone=of_pairs(zone), target_i=target_i,
                     stop_j=of_pairs(stop_b), cz=cz, nc=pair & ~conflicting)
    for a in vars(out).values():
        a.flags.writeable = False
    return out


def _by_route_pair(idx: SceneIndex) -> tuple[np.ndarray, ...]:
    """rp_valid, rp_target_a, rp_target_b, rp_zone, rp_stop_b (R * R, Kp) and the map's conflict as
    (R * R, Z) (`map_tables`), rows by route pair a * R + b (a gather of vehicle pairs is then one take)."""
    n_r = idx.n_routes
    rows = tuple(a.reshape(n_r * n_r, -1) for a in (idx.rp_valid, idx.rp_target_a, idx.rp_target_b, idx.rp_zone,
                                                     idx.rp_stop_b))
    conflict = np.ascontiguousarray(map_tables(idx).conflict.transpose(1, 2, 0)).reshape(n_r * n_r, -1)
    return rows + (conflict,)


def constraint_rows(sp: ScenePairs, priority: np.ndarray, exit_t: np.ndarray, t_min: np.ndarray | None,
                    t: float) -> tuple[np.ndarray, ...]:
    """The constraint rows of priority set `priority` (N, N) bool: vehicle, zone, partner (int), s [m],
    t_min, t_max [s] absolute (C,). Per pair <i, j> and zone k they share ahead (sp.live, row-major
    over i, j, k): first i's t_max rows (t + exit_t[i, z] at its target line, -inf t_min), then j's
    t_min rows at its stop line (t + t_min[j, z], or i's t_max when t_min is None; +inf t_max).
    exit_t, t_min (N, Z) [s] relative to t: one rollout's exit times and applied t_min. Compiled
    (`constraint_rows_numpy`: the reference)."""
    return _constraint_rows(sp.live, sp.zone, sp.target_i, sp.stop_j, priority, exit_t,
                            exit_t if t_min is None else t_min, t_min is not None, t)


@njit(cache=True)
def _constraint_rows(live, zone, target_i, stop_j, priority, exit_t, t_min, has_t_min, t):
    n, kp = live.shape[0], live.shape[2]
    m = 0
    for i in range(n):
        for j in range(n):
            if priority[i, j]:
                for k in range(kp):
                    if live[i, j, k]:
                        m += 1
    vehicle, partner = np.empty(2 * m, dtype=np.intp), np.empty(2 * m, dtype=np.intp)
    zone_o, s = np.empty(2 * m, dtype=zone.dtype), np.empty(2 * m, dtype=target_i.dtype)
    t_lo, t_hi = np.empty(2 * m), np.empty(2 * m)
    r = 0
    for i in range(n):
        for j in range(n):
            if not priority[i, j]:
                continue
            for k in range(kp):
                if not live[i, j, k]:
                    continue
                z = zone[i, j, k]
                t_exit = t + exit_t[i, z]  # inf when i does not leave within the horizon
                vehicle[r], zone_o[r], partner[r], s[r], t_lo[r], t_hi[r] = i, z, j, target_i[i, j, k], -np.inf, t_exit
                q = m + r
                vehicle[q], zone_o[q], partner[q], s[q], t_hi[q] = j, z, i, stop_j[i, j, k], np.inf
                t_lo[q] = t + t_min[j, z] if has_t_min else t_exit
                r += 1
    return vehicle, zone_o, partner, s, t_lo, t_hi


def constraint_rows_numpy(sp: ScenePairs, priority: np.ndarray, exit_t: np.ndarray, t_min: np.ndarray | None,
                          t: float) -> tuple[np.ndarray, ...]:
    """`constraint_rows` as array expressions (the reference)."""
    ii, jj, kk = np.nonzero(sp.live & priority[..., None])
    z = sp.zone[ii, jj, kk]
    t_exit = t + exit_t[ii, z]
    t_lo = t_exit if t_min is None else t + t_min[jj, z]
    inf = np.full(len(ii), np.inf)
    return (np.concatenate([ii, jj]), np.concatenate([z, z]), np.concatenate([jj, ii]),
            np.concatenate([sp.target_i[ii, jj, kk], sp.stop_j[ii, jj, kk]]), np.concatenate([-inf, t_lo]),
            np.concatenate([t_exit, inf]))


def pair_rows(idx: SceneIndex, st: SceneState, sets: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every (set b, pair <i, j> of it, zone k they share ahead) as index arrays b, i, j, k, z (zone
    index) of one length; sets (B, N, N) bool."""
    sp = scene_pairs(idx, st)
    bb, ii, jj, kk = np.nonzero(sets[..., None] & sp.live[None])
    return bb, ii, jj, kk, sp.zone[ii, jj, kk]


def t_min_of_exits(b: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray, exit_t: np.ndarray,
                   n_sets: int, n: int, n_z: int) -> np.ndarray:
    """(B, N, Z) [s] the t_min each yielding CAV j gets per zone: the latest predicted exit time
    exit_t[b, i, z] (B, N, Z) of its prioritized partners (-inf: none; a partner not leaving within
    the horizon sets none, as the CAVs ignore an unbounded t_min row). Rows b, i, j, z (int, one
    length) as `pair_rows` lists them (`t_min_of_exits_numpy`: the reference)."""
    return _t_min_of_exits(b, i, j, z, exit_t, n_sets, n, n_z)


@njit(cache=True)
def _t_min_of_exits(b: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray, exit_t: np.ndarray,
                    n_sets: int, n: int, n_z: int) -> np.ndarray:
    tm = np.full((n_sets, n, n_z), -np.inf)
    for r in range(len(b)):
        e = exit_t[b[r], i[r], z[r]]
        if abs(e) < np.inf and e > tm[b[r], j[r], z[r]]:
            tm[b[r], j[r], z[r]] = e
    return tm


def t_min_of_exits_numpy(b: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray, exit_t: np.ndarray,
                         n_sets: int, n: int, n_z: int) -> np.ndarray:
    """`t_min_of_exits` as array expressions (the reference)."""
    tm = np.full((n_sets, n, n_z), -np.inf)
    e = exit_t[b, i, z]
    fin = np.isfinite(e)
    np.maximum.at(tm, (b[fin], j[fin], z[fin]), e[fin])
    return tm


@njit(cache=True)
def rejected_on_receipt(b_reject: float, a_max: float, t_max_slack: float, t: float, sets: np.ndarray,
                        live: np.ndarray, zone: np.ndarray, target_i: np.ndarray, stop_j: np.ndarray,
                        s_all: np.ndarray, v_all: np.ndarray, k: int, hl: np.ndarray, v_cap: np.ndarray,
                        route: np.ndarray, t_min: np.ndarray, exit_t: np.ndarray, previous: np.ndarray,
                        has_previous: bool, own_stop: np.ndarray, own_target: np.ndarray,
                        cz: np.ndarray) -> np.ndarray:
    """(B,) bool: a CAV rejects candidate b of sets (B, N, N) received at sample k of its rollouts
    s_all, v_all (B, N, T+1) [m, m/s]: a row it cannot meet (`cav.rejected_candidates`; the pair rows
    live, zone, target_i, stop_j of `ScenePairs`, v_cap (R,) [m/s] by route (N,) int, t_min, exit_t
    (B, N, Z) [s]) or, with has_previous, a priority of previous (N, N) it can no longer give up that
    the set drops (`cav.lost_priorities`, the routes' own lines own_stop / own_target (R, Z) [m], cz
    (N, N, Z)). In one call, the same arithmetic as those on the states at receipt (half lengths hl
    (N,) [m]; `planning.constraints.rejected_sets_numpy`: the reference)."""
    s, v = s_all[:, :, k], v_all[:, :, k]
    rej = rejected_candidates(b_reject, a_max, t_max_slack, t, sets, live, zone, target_i, stop_j, s, v, hl,
                              v_cap[route], t_min, exit_t)
    if has_previous:
        lost = _lost_jit(b_reject, s + hl, s - hl, v, own_stop[route], own_target[route], cz, previous, sets)
        for b in range(len(rej)):
            rej[b] = rej[b] or lost[b].any()
    return rej
