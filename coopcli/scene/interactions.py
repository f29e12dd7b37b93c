"""Who interacts with whom: static neighbour lists of a scene (routes do not change in a rollout).

Built once per `predict` call from the SceneIndex and the vehicles' (assumed) routes, as padded
per-vehicle lists so that a rollout step costs O(B * N * (Cm + Lm)) instead of O(B * N * N * Z):

* conflict entries c of vehicle i: a vehicle j and a zone where their routes conflict,
  with both vehicles' stop/target lines there, i's halt line and the map's right of way;
* leader candidates l of vehicle i: vehicles whose route runs on i's path somewhere (same lane
  ahead, or a downstream lane shared after a merge), with the stretch and the s offset.

HDVs' routes are unknown: an HDV is assumed on its *most conflicting* candidate route, the one
with the most conflict zones still ahead of it (ties: its current route, then the lowest index).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.compiled import njit
from coopcli.scene.index import SceneIndex, on_shared, on_stretch
from coopcli.scene.state import SceneState

PAD = 1e6  # [m] line position of padding entries: far behind every vehicle
VALUE_DTYPE = np.float32  # the rollout's dtype: tiny per-step arrays, float32 halves the memory traffic


def assumed_routes(idx: SceneIndex, st: SceneState) -> tuple[np.ndarray, np.ndarray]:
    """Route (N,) and centre arc length (N,) every vehicle is predicted on (CAVs: their own); compiled
    (`assumed_routes_numpy`: the reference)."""
    valid, lo, hi, off = idx.derived("_sh_slot0_by_b", lambda: _slot0_by_b(idx))
    return _assumed_routes(valid, lo, hi, off, idx.rz_valid, idx.rz_target,
                           np.ascontiguousarray(st.route, dtype=np.intp), np.asarray(st.s, dtype=np.float64),
                           st.candidate_routes, st.is_cav)


@njit(cache=True)
def _assumed_routes(valid, lo, hi, off, rz_valid, rz_target, r_now, s, candidate_routes, is_cav):
    n, n_r = len(r_now), valid.shape[1]
    best = np.empty(n, dtype=np.intp)
    s_best = np.empty(n)
    for i in range(n):
        a = r_now[i]
        top = -2
        for c in range(n_r):
            # c runs through i's position (slot 0 of the pair: the common start)
            on, s_c = on_stretch(valid[a, c], lo[a, c], hi[a, c], off[a, c], s[i], 0.0)
            if c == a:
                score = n_r
            elif candidate_routes[i, c] and not is_cav[i] and on:
                score = 0
            else:
                score = -1
            if score >= 0:
                ahead = 0
                for k in range(rz_valid.shape[1]):
                    if rz_valid[c, k] and rz_target[c, k] >= s_c:
                        ahead += 1
                score += ahead * 4 * n_r + 2 * n_r - c
            if score > top:  # the first maximum
                top, best[i], s_best[i] = score, c, s_c
    return best, s_best


def assumed_routes_numpy(idx: SceneIndex, st: SceneState) -> tuple[np.ndarray, np.ndarray]:
    """`assumed_routes` as array expressions (the reference)."""
    n_r = idx.n_routes
    r_now = st.route
    # s_c[i, c]: vehicle i's s on candidate route c, where c runs through i's position
    # (routes of one entry share one stretch, their common start: slot 0)
    valid, lo, hi, off = idx.derived("_sh_slot0_by_b", lambda: _slot0_by_b(idx))
    on, s_c = on_shared(valid[r_now], lo[r_now], hi[r_now], off[r_now], st.s)  # (N, R)
    cand = st.candidate_routes & on & ~st.is_cav[:, None]
    cand[np.arange(st.n), r_now] = True
    # ahead[i, c]: zones of route c whose target line is still ahead of vehicle i
    ahead = (idx.rz_valid[None] & (idx.rz_target[None] >= s_c[..., None])).sum(axis=-1)
    score = np.where(cand, ahead * 4 * n_r + 2 * n_r - np.arange(n_r)[None], -1)
    score[np.arange(st.n), r_now] += n_r  # tie: stay on the current route
    best = np.argmax(score, axis=1)
    return best, s_c[np.arange(st.n), best]


def _slot0_by_b(idx: SceneIndex) -> tuple[np.ndarray, ...]:
    """sh_valid, sh_lo, sh_hi, sh_off of stretch slot 0 as [b, a] (R, R) tables (a gather by the
    vehicles' routes b is then one take; read-only)."""
    out = tuple(np.ascontiguousarray(a[..., 0].T) for a in (idx.sh_valid, idx.sh_lo, idx.sh_hi, idx.sh_off))
    for a in out:
        a.flags.writeable = False
    return out


@dataclass(frozen=True)
class Interactions:
    """Padded neighbour lists in the rollout's layout: index arrays (K, N), values (K, N, 1).

    Conflict entries (K = Cm): c_j the other vehicle; c_zone zone index; c_stop_i, c_target_i,
    c_hold_i [m] i's stop / target / halt line (centre-frame arc lengths on i's route);
    c_stop_j_c = j's stop line - j's half length (so d_stop_j = c_stop_j_c - s_j) and
    c_pass_j = j's target line + j's half length (j passed when s_j > c_pass_j) [m];
    c_j_prio: the map gives j right of way over i; c_nc: j is on i's NC list; c_valid.
    Only entries of zones neither vehicle had left at the start are listed.
    Padding entries have c_stop_i = c_target_i = c_hold_i = c_pass_j = -PAD and c_stop_j_c = +PAD
    (finite, so that masked sums stay finite), so every test on them is False without a mask.
    Leader candidates (K = Lm), one per vehicle j and stretch of its route on i's path: l_j; l_lo /
    l_hi [m] the stretch, widened by j's half length (j leads while any part of it is on the stretch;
    padding: lo = +inf); l_off [m]: s_j + l_off is j's position in i's frame; l_half_sum [m] half
    lengths of i and j; l_valid.
    route (N,), s0 (N,): the routes used and the start positions on them.
    pz_zone / pz_valid (N, N, Kp): the same conflict relation as pair arrays, for evaluation.
    c_chain_gap (Cm, N, 1) [m]: c_stop_i - c_hold_i (0 for padding); has_chain: any is > 0.
    """

    route: np.ndarray
    s0: np.ndarray
    c_j: np.ndarray
    c_zone: np.ndarray
    c_stop_i: np.ndarray
    c_target_i: np.ndarray
    c_hold_i: np.ndarray
    c_stop_j_c: np.ndarray
    c_pass_j: np.ndarray
    c_j_prio: np.ndarray
    c_nc: np.ndarray
    c_valid: np.ndarray
    l_j: np.ndarray
    l_lo: np.ndarray
    l_hi: np.ndarray
    l_off: np.ndarray
    l_half_sum: np.ndarray
    l_valid: np.ndarray
    pz_zone: np.ndarray
    pz_valid: np.ndarray
    c_chain_gap: np.ndarray
    has_chain: bool

    @property
    def conflicting(self) -> np.ndarray:
        """(N, N) bool: vehicles i and j conflict in at least one zone."""
        return self.pz_valid.any(axis=-1)


def _pad_rows(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For a (N, M) mask: (rows, cols, valid), each (K, N), listing each row's True columns first
    (K = max count, at least 1); padding points at column 0 with valid False."""
    n, m = mask.shape
    w = max(int(mask.sum(axis=1).max()) if n else 0, 1)
    order = np.argsort(~mask, axis=1, kind="stable")[:, :w]
    valid = np.take_along_axis(mask, order, axis=1)
    cols = np.where(valid, order, 0)
    rows = np.broadcast_to(np.arange(n)[:, None], cols.shape)
    return rows.T.copy(), cols.T.copy(), valid.T.copy()


def pair_zones(idx: SceneIndex, st: SceneState, route: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pz_zone, pz_valid (N, N, Kp) of vehicles on `route` (N,): the zone of the k-th conflict of i's
    and j's routes, and whether it is one (both valid, i != j). Compiled (`pair_zones_numpy`: the reference)."""
    return _pair_zones(idx.rp_zone, idx.rp_valid, np.ascontiguousarray(route, dtype=np.intp),
                       np.asarray(st.valid, dtype=np.bool_))


@njit(cache=True)
def _pair_zones(rp_zone, rp_valid, route, valid):
    n, kp = len(route), rp_zone.shape[2]
    zone = np.empty((n, n, kp), dtype=rp_zone.dtype)
    ok = np.empty((n, n, kp), dtype=np.bool_)
    for i in range(n):
        for j in range(n):
            both = valid[i] and valid[j] and i != j
            for k in range(kp):
                zone[i, j, k] = rp_zone[route[i], route[j], k]
                ok[i, j, k] = both and rp_valid[route[i], route[j], k]
    return zone, ok


def pair_zones_numpy(idx: SceneIndex, st: SceneState, route: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`pair_zones` as array expressions (the reference)."""
    ok = st.valid[:, None] & st.valid[None, :] & ~np.eye(st.n, dtype=bool)
    ri, rj = route[:, None], route[None, :]
    return idx.rp_zone[ri, rj], idx.rp_valid[ri, rj] & ok[..., None]


def build_interactions(idx: SceneIndex, st: SceneState) -> Interactions:
    """The neighbour lists of a scene (pure; vectorized over vehicle pairs)."""
    route, s0 = assumed_routes(idx, st)
    n = st.n
    hl = 0.5 * st.length
    ok = st.valid[:, None] & st.valid[None, :] & ~np.eye(n, dtype=bool)
    ri, rj = route[:, None], route[None, :]
    # pz_valid[i, j, k]: k-th zone where vehicle i's and j's routes conflict
    pz_zone, pz_valid = pair_zones(idx, st, route)
    kp = pz_valid.shape[-1]
    # entries of zones that i or j has already left can never matter again: not listed
    gone_i = s0[:, None, None] - hl[:, None, None] > idx.rp_target_a[ri, rj]
    gone_j = s0[None, :, None] - hl[None, :, None] > idx.rp_target_b[ri, rj]
    rows, cols, cv = _pad_rows((pz_valid & ~gone_i & ~gone_j).reshape(n, n * kp))
    cj, ck = cols // kp, cols % kp
    g = (route[rows], route[cj], ck)

    def val(a: np.ndarray, pad: float) -> np.ndarray:
        return np.where(cv, a, pad)[..., None].astype(VALUE_DTYPE)

    # leader candidates (j, k): j's route runs on i's path in stretch k, except where j is already on
    # it behind i (nobody overtakes on one lane, so there it never leads i)
    n_s = idx.sh_valid.shape[-1]
    on, pos = idx.on_path(ri, rj, s0[None, :], hl[None, :])
    behind = on & (pos <= s0[:, None, None])
    lrows, lcols, lv = _pad_rows((idx.sh_valid[ri, rj] & ok[..., None] & ~behind).reshape(n, n * n_s))
    lj, lk = lcols // n_s, lcols % n_s
    lg = (route[lrows], route[lj], lk)
    chain = np.where(cv, idx.rp_stop_a[g] - idx.rp_hold_a[g], 0.0)[..., None].astype(VALUE_DTYPE)
    return Interactions(
        route=route,
        s0=s0,
        c_j=cj,
        c_zone=idx.rp_zone[g],
        c_stop_i=val(idx.rp_stop_a[g], -PAD),
        c_target_i=val(idx.rp_target_a[g], -PAD),
        c_hold_i=val(idx.rp_hold_a[g], -PAD),
        c_stop_j_c=val(idx.rp_stop_b[g] - hl[cj], PAD),
        c_pass_j=val(idx.rp_target_b[g] + hl[cj], -PAD),
        c_j_prio=(idx.rp_prio_ba[g] & cv)[..., None],
        c_nc=(st.nc[rows, cj] & cv)[..., None],
        c_valid=cv[..., None],
        l_j=lj,
        l_lo=np.where(lv, idx.sh_lo[lg] - hl[lj], np.inf)[..., None].astype(VALUE_DTYPE),
        l_hi=np.where(lv, idx.sh_hi[lg] + hl[lj], -np.inf)[..., None].astype(VALUE_DTYPE),
        l_off=np.where(lv, idx.sh_off[lg], 0.0)[..., None].astype(VALUE_DTYPE),
        l_half_sum=(hl[lrows] + hl[lj])[..., None].astype(VALUE_DTYPE),
        l_valid=lv[..., None],
        pz_zone=pz_zone,
        pz_valid=pz_valid,
        c_chain_gap=chain,
        has_chain=bool(np.any(chain > 0)),
    )
