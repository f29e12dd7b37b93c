"""When each vehicle crosses each line of its route in a rollout: first sample and interpolated time
(compiled: one pass over B x N x lines x T, no (T+1, N, Zr, B) temporaries)."""

from __future__ import annotations

import numpy as np
from coopcli.compiled import njit


@njit(cache=True)
def first_crossings(line: np.ndarray, x: np.ndarray, shift: np.ndarray,
                    t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """e, tt, hit (B, N, Zr): the number of samples at which x + shift is still before line
    (x non-decreasing in t: the first sample at or past it; T+1 if never), the interpolated time [s]
    (0 if already so at t = 0, inf if never) and whether it happens within the samples.

    line (N, Zr) [m] in the dtype of x; x (B, N, T+1) [m] (any strides); shift (N,) [m] in the dtype
    of x (added in that dtype, as numpy would); t (T+1,) [s] uniform sample times."""
    b_n, n, n_t1 = x.shape
    n_zr = line.shape[1]
    e = np.empty((b_n, n, n_zr), dtype=np.intp)
    tt = np.empty((b_n, n, n_zr))
    hit = np.empty((b_n, n, n_zr), dtype=np.bool_)
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    for b in range(b_n):
        for i in range(n):
            sh = shift[i]
            rising = True  # x non-decreasing (no NaN): x + sh is too, the samples before a line lead
            for s in range(n_t1 - 1):
                rising &= x[b, i, s] <= x[b, i, s + 1]
            for k in range(n_zr):
                if rising:
                    c, tt[b, i, k] = _first_crossing_rising(x, b, i, sh, line[i, k], t, dt)
                else:
                    c, tt[b, i, k] = first_crossing(x, b, i, sh, line[i, k], t, dt)
                e[b, i, k] = c
                hit[b, i, k] = c < n_t1
    return e, tt, hit


@njit(cache=True, inline="always")
def _first_crossing_rising(x: np.ndarray, b: int, i: int, sh: float, line: float, t: np.ndarray,
                           dt: float) -> tuple[int, float]:
    """`first_crossing` where x[b, i] is non-decreasing: the count of samples before the line is the
    first sample at or past it, found by bisection (the same comparison in the same dtype)."""
    n_t1 = x.shape[2]
    lo, hi = 0, n_t1  # x + sh < line before lo, not from hi on
    while lo < hi:
        mid = (lo + hi) // 2
        if x[b, i, mid] + sh < line:
            lo = mid + 1
        else:
            hi = mid
    return _crossed_after(x, b, i, lo, sh, line, t, dt)


@njit(cache=True, inline="always")
def first_crossing(x: np.ndarray, b: int, i: int, sh: float, line: float, t: np.ndarray, dt: float) -> tuple[int, float]:
    """`first_crossings` of one vehicle i of rollout b (x (B, N, T+1) [m]) and one line [m]: the samples
    at which x + sh is still before the line, and the interpolated time [s] (0 / inf: already / never)."""
    n_t1 = x.shape[2]
    c = 0
    for s in range(n_t1):
        if x[b, i, s] + sh < line:
            c += 1
    return _crossed_after(x, b, i, c, sh, line, t, dt)


@njit(cache=True, inline="always")
def _crossed_after(x: np.ndarray, b: int, i: int, c: int, sh: float, line: float, t: np.ndarray,
                   dt: float) -> tuple[int, float]:
    """(c, the time [s] x[b, i] + sh reaches the line) for c samples before it: 0 / inf when already / never."""
    if c == 0:
        return c, 0.0
    if c >= x.shape[2]:
        return c, np.inf
    return c, crossing_time(np.float64(x[b, i, c - 1] + sh), np.float64(x[b, i, c] + sh), np.float64(line), t[c - 1],
                            dt)


@njit(cache=True, inline="always")
def crossing_time(x0: float, x1: float, line: float, t0: float, dt: float) -> float:
    """[s] when x, linear from x0 < line at t0 [s] to x1 >= line at t0 + dt, reaches line [m]."""
    frac = (line - x0) / max(x1 - x0, 1e-9)
    frac = min(max(frac, 0.0), 1.0)
    return t0 + frac * dt


@njit(cache=True)
def pair_zone_events(e_idx: np.ndarray, x_idx: np.ndarray, pz: np.ndarray, pv: np.ndarray, cand: np.ndarray,
                     n_t1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """zone_conflict, order, unfulfilled (B, N, N) bool of `Prediction` from the step intervals
    [e, x) each vehicle spends in each zone: e_idx, x_idx (B, N, Z) int the first sample of the
    front at the stop line / of the rear past the target line (n_t1 = T+1: never); pz, pv (N, N, Kp)
    the zone of the k-th conflict of i and j and whether it is one; cand (B, N, N) the sets.
    Per pair-zone that neither vehicle had left at t = 0 (both x > 0): they conflict when the
    intervals intersect, i orders before j when it enters first, and <i, j> of the set is not
    fulfilled when j enters before i has left or i never enters (`pair_zone_events_numpy`: the reference)."""
    b_n, n = e_idx.shape[0], e_idx.shape[1]
    kp = pz.shape[2]
    conflict = np.zeros((b_n, n, n), dtype=np.bool_)
    order = np.zeros((b_n, n, n), dtype=np.bool_)
    unfulfilled = np.zeros((b_n, n, n), dtype=np.bool_)
    for b in range(b_n):
        for i in range(n):
            for j in range(n):
                for k in range(kp):
                    if not pv[i, j, k]:
                        continue
                    z = pz[i, j, k]
                    ei, xi, ej, xj = e_idx[b, i, z], x_idx[b, i, z], e_idx[b, j, z], x_idx[b, j, z]
                    if xi <= 0 or xj <= 0:
                        continue
                    if max(ei, ej) < min(xi, xj):
                        conflict[b, i, j] = True
                    if ei < ej:
                        order[b, i, j] = True
                    if cand[b, i, j] and (ej < xi or ei >= n_t1):
                        unfulfilled[b, i, j] = True
    return conflict, order, unfulfilled


def pair_zone_events_numpy(e_idx: np.ndarray, x_idx: np.ndarray, pz: np.ndarray, pv: np.ndarray, cand: np.ndarray,
                           n_t1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`pair_zone_events` as array expressions (the reference)."""
    ar = np.arange(e_idx.shape[1])
    # e_i[b, i, j, k]: i's entry sample of the k-th zone i and j share
    ei = e_idx[:, ar[:, None, None], pz]
    xi = x_idx[:, ar[:, None, None], pz]
    ej = e_idx[:, ar[None, :, None], pz]
    xj = x_idx[:, ar[None, :, None], pz]
    live = pv & (xi > 0) & (xj > 0)  # zones neither vehicle had left at t = 0
    conflict = np.any(live & (np.maximum(ei, ej) < np.minimum(xi, xj)), axis=-1)
    order = np.any(live & (ei < ej), axis=-1)
    bad = live & ((ej < xi) | (ei >= n_t1))
    return conflict, order, cand & np.any(bad, axis=-1)


@njit(cache=True)
def zone_times(e_in: np.ndarray, t_in: np.ndarray, e_out: np.ndarray, t_out: np.ndarray, zid: np.ndarray,
               zr_valid: np.ndarray, n_z: int, n_t1: int) -> tuple[np.ndarray, ...]:
    """The crossings of each route's zones (B, N, Zr) (`first_crossings` of the stop lines: e_in,
    t_in; of the target lines: e_out, t_out) per zone index: entry_t, exit_t (B, N, Zp) [s] (inf:
    not within the horizon or not on the route), e_idx, x_idx (B, N, Zp) int (n_t1: never), on_zone
    (N, Zp) bool, and rank (B, N, Z) int: the place of each vehicle in the order of entry times per
    zone (ties: lower index first), as a stable argsort of argsorts. zid (N, Zr) the zone of each
    entry, zr_valid (N, Zr) which entries are real; Zp = max(Z, 1) (one dummy zone column when the
    map has none). `zone_times_numpy`: the reference."""
    b_n, n, n_zr = e_in.shape
    nzp = max(n_z, 1)
    entry_t = np.full((b_n, n, nzp), np.inf)
    exit_t = np.full((b_n, n, nzp), np.inf)
    e_idx = np.full((b_n, n, nzp), n_t1, dtype=np.intp)
    x_idx = np.full((b_n, n, nzp), n_t1, dtype=np.intp)
    on_zone = np.zeros((n, nzp), dtype=np.bool_)
    for i in range(n):
        for k in range(n_zr):
            if not zr_valid[i, k]:
                continue
            z = zid[i, k]
            on_zone[i, z] = True
            for b in range(b_n):
                entry_t[b, i, z] = t_in[b, i, k]
                exit_t[b, i, z] = t_out[b, i, k]
                e_idx[b, i, z] = e_in[b, i, k]
                x_idx[b, i, z] = e_out[b, i, k]
    rank = np.empty((b_n, n, n_z), dtype=np.intp)
    for b in range(b_n):
        for z in range(n_z):
            for i in range(n):
                ti = entry_t[b, i, z]
                c = 0
                for j in range(n):
                    tj = entry_t[b, j, z]
                    if tj < ti or (tj == ti and j < i):
                        c += 1
                rank[b, i, z] = c
    return entry_t, exit_t, e_idx, x_idx, on_zone, rank


def zone_times_numpy(e_in: np.ndarray, t_in: np.ndarray, e_out: np.ndarray, t_out: np.ndarray, zid: np.ndarray,
                     zr_valid: np.ndarray, n_z: int, n_t1: int) -> tuple[np.ndarray, ...]:
    """`zone_times` as array expressions (the reference)."""
    b_n, n = e_in.shape[:2]
    ii = np.nonzero(zr_valid)[0]  # the vehicle of each valid (vehicle, zone) entry, row-major
    zz = zid[zr_valid]
    nzp = max(n_z, 1)
    on_zone = np.zeros((n, nzp), dtype=bool)
    on_zone[ii, zz] = True
    entry_t = np.full((b_n, n, nzp), np.inf)
    exit_t = np.full((b_n, n, nzp), np.inf)
    e_idx = np.full((b_n, n, nzp), n_t1, dtype=np.intp)
    x_idx = np.full((b_n, n, nzp), n_t1, dtype=np.intp)
    entry_t[:, ii, zz] = t_in[:, zr_valid]
    exit_t[:, ii, zz] = t_out[:, zr_valid]
    e_idx[:, ii, zz] = e_in[:, zr_valid]
    x_idx[:, ii, zz] = e_out[:, zr_valid]
    order_in_zone = np.argsort(entry_t, axis=1, kind="stable")
    rank = np.argsort(order_in_zone, axis=1, kind="stable")[..., :n_z]
    return entry_t, exit_t, e_idx, x_idx, on_zone, rank


@njit(cache=True)
def zone_events(stop: np.ndarray, target: np.ndarray, x: np.ndarray, shift: np.ndarray, t: np.ndarray,
                zid: np.ndarray, zr_valid: np.ndarray, route: np.ndarray, valid: np.ndarray, pz: np.ndarray,
                pv: np.ndarray, cand: np.ndarray, overlap: np.ndarray, n_z: int) -> tuple[np.ndarray, ...]:
    """The evaluation of a rollout's zones in one call: `first_crossings` of the stop lines by the
    fronts (x + shift) and of the target lines by the rears (x - shift), their `zone_times` and
    `pair_zone_events`. stop, target (R, Zr) [m] in the dtype of x, zid (R, Zr) int, zr_valid (R, Zr)
    bool: each route's zone lines, read on the vehicles' routes route (N,) int (entries of invalid
    vehicles valid (N,) False are none); x (B, N, T+1) [m]; shift (N,) [m] in the dtype of x; overlap
    (B, N, N) bool the rectangles' hits; the rest as there. Returns entry_t, exit_t, entered, exited
    (B, N, Zp) (entered / exited: the time is finite), on_zone, rank, conflict, order, unfulfilled,
    and collision, any_unfulfilled (B,): an overlap or a zone conflict / an unfulfilled pair."""
    n_t1 = x.shape[2]
    n, n_zr = len(route), stop.shape[1]
    line_in, line_out = np.empty((n, n_zr), dtype=stop.dtype), np.empty((n, n_zr), dtype=target.dtype)
    zid_n, valid_n = np.empty((n, n_zr), dtype=zid.dtype), np.empty((n, n_zr), dtype=np.bool_)
    for i in range(n):
        r = route[i]
        for k in range(n_zr):
            line_in[i, k], line_out[i, k], zid_n[i, k] = stop[r, k], target[r, k], zid[r, k]
            valid_n[i, k] = zr_valid[r, k] and valid[i]
    e_in, t_in, _ = first_crossings(line_in, x, shift, t)
    e_out, t_out, _ = first_crossings(line_out, x, -shift, t)
    entry_t, exit_t, e_idx, x_idx, on_zone, rank = zone_times(e_in, t_in, e_out, t_out, zid_n, valid_n, n_z, n_t1)
    conflict, order, unfulfilled = pair_zone_events(e_idx, x_idx, pz, pv, cand, n_t1)
    b_n = x.shape[0]
    collision, any_unf = np.zeros(b_n, dtype=np.bool_), np.zeros(b_n, dtype=np.bool_)
    for b in range(b_n):
        for i in range(n):
            for j in range(n):
                if overlap[b, i, j] or conflict[b, i, j]:
                    collision[b] = True
                if unfulfilled[b, i, j]:
                    any_unf[b] = True
    return (entry_t, exit_t, np.isfinite(entry_t), np.isfinite(exit_t), on_zone, rank, conflict, order, unfulfilled,
            collision, any_unf)


def zone_events_numpy(stop: np.ndarray, target: np.ndarray, x: np.ndarray, shift: np.ndarray, t: np.ndarray,
                      zid: np.ndarray, zr_valid: np.ndarray, route: np.ndarray, valid: np.ndarray, pz: np.ndarray,
                      pv: np.ndarray, cand: np.ndarray, overlap: np.ndarray, n_z: int) -> tuple[np.ndarray, ...]:
    """`zone_events` with its gathers, scatters and reductions as array expressions (the reference;
    the crossings themselves by `first_crossings`)."""
    n_t1 = x.shape[2]
    e_in, t_in, _ = first_crossings(stop[route], x, shift, t)
    e_out, t_out, _ = first_crossings(target[route], x, -shift, t)
    entry_t, exit_t, e_idx, x_idx, on_zone, rank = zone_times_numpy(e_in, t_in, e_out, t_out, zid[route],
                                                                    zr_valid[route] & valid[:, None], n_z, n_t1)
    conflict, order, unfulfilled = pair_zone_events_numpy(e_idx, x_idx, pz, pv, cand, n_t1)
    return (entry_t, exit_t, np.isfinite(entry_t), np.isfinite(exit_t), on_zone, rank, conflict, order, unfulfilled,
            np.any(overlap | conflict, axis=(1, 2)), np.any(unfulfilled, axis=(1, 2)))
