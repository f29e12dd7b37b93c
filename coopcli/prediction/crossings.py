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
            for k in range(n_zr):
                lk = line[i, k]
                c = 0
                for s in range(n_t1):
                    if x[b, i, s] + sh < lk:
                        c += 1
                e[b, i, k] = c
                hit[b, i, k] = c < n_t1
                if c == 0:
                    tt[b, i, k] = 0.0
                elif c >= n_t1:
                    tt[b, i, k] = np.inf
                else:
                    tt[b, i, k] = crossing_time(np.float64(x[b, i, c - 1] + sh), np.float64(x[b, i, c] + sh),
                                                np.float64(lk), t[c - 1], dt)
    return e, tt, hit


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
