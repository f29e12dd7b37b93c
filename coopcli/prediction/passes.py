"""The bookkeeping between the passes of the t_min fixed point (`prediction.exact.rollout_step`).

Before a pass (`begin_pass`): the worlds back at the scene's state, the t_min rows of the pass, the
worlds it rolls and from which sample (`restart`), their watch rewound and the early-stop record
cleared. After it (`settle`): per candidate rolled, the exit times of its partners, the t_min they
give (t_next), whether it is done (t_next keeps every watched t_min decision of the pass: the next
pass would roll out the same), the t_min it used, and the candidates the next pass rolls. Both are
compiled (one call each per pass instead of a few dozen array calls); `settle_numpy` is the
reference of `settle` (`crossings.first_crossings` and `scene.constraints.t_min_of_exits` over
the candidates rolled).
"""

from __future__ import annotations

import numpy as np
from coopcli.compiled import njit

from coopcli.prediction.crossings import first_crossing, first_crossings
from coopcli.prediction.early_stop import EarlyStop, clear
from coopcli.prediction.restart import restart_steps, rewind
from coopcli.scene.constraints import t_min_of_exits
from coopcli.scene.step import Maneuver, TMinWatch, World


@njit(cache=True)
def begin_pass(w: World, w0: World, reset: bool, man: Maneuver, t_in: np.ndarray, on: np.ndarray, sel: np.ndarray,
               restart: bool, watch: TMinWatch, k0: int, every: int, k_last: np.ndarray, es: EarlyStop,
               held: np.ndarray, row_off: np.ndarray) -> int:
    """Ready a pass that rolls worlds sel (ascending) with t_min t_in (B, N, Z) [s]: with reset, every
    world of w takes the state of w0 (one world, `new_world`; else w is new), man's candidate rows t_in, on (B,) the sample
    world b starts at (-1: not rolled; restart: the last mark before its first t_min decision that
    flips, `restart.restart_steps` of marks at k0, k0 + every, ... and k_last (B,); else 0), the watch of sel
    rewound to there, es cleared with held (B,) bool. Returns the number of pair rows of sel
    (row_off (B+1,): world b's rows [row_off[b]:row_off[b + 1]])."""
    for b in range(w.s.shape[0] if reset else 0):
        w.s[b] = w0.s[0]
        w.v[b] = w0.v[0]
        w.a[b] = w0.a[0]
        w.t_slow[b] = w0.t_slow[0]
        w.valid[b] = w0.valid[0]
        w.yields[b] = w0.yields[0]
        w.t_wait[b] = w0.t_wait[0]
        w.release[b] = w0.release[0]
        w.release_until[b] = w0.release_until[0]
        w.region[b] = w0.region[0]
        w.a_buf[b] = w0.a_buf[0]
        w.n_deadlocks[b] = w0.n_deadlocks[0]
        w.a_ext[b] = w0.a_ext[0]
        w.lead[b] = w0.lead[0]
    man.t_min[1:] = t_in
    if restart and watch.on:
        start = restart_steps(watch, k0, every, t_in, sel, k_last)
    else:
        start = np.zeros(len(sel), dtype=np.intp)
    on[:] = -1
    n_rows = 0
    for q in range(len(sel)):
        on[sel[q]] = start[q]
        n_rows += row_off[sel[q] + 1] - row_off[sel[q]]
    if watch.on:
        rewind(watch, sel, start)
    clear(es, held)
    return n_rows


@njit(cache=True)
def settle(s_b: np.ndarray, sel: np.ndarray, line: np.ndarray, shift: np.ndarray, t: np.ndarray,
           row_off: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray, watch: TMinWatch, check: bool,
           held: np.ndarray, t_in: np.ndarray, t_used: np.ndarray) -> np.ndarray:
    """After a pass that rolled worlds sel (records s_b (B, N, T+1) [m]): per world b of sel, t_next
    [s] the latest exit of each yielding CAV's partners (rear at shift (N,) [m] from the centre past
    line (N, Z) [m], interpolated at the sample times t (T+1,); an exit not within the horizon sets
    none); with check (a next pass may follow) b is done when t_next keeps every watched decision
    (lo < t_next <= hi). t_used[b] takes the t_min of the pass (t_in[b]; done: t_next), t_in[b] takes
    t_next. Returns the worlds of sel not done that were held (B,) or whose t_min changed: the
    next pass. Pair rows of world b: [row_off[b]:row_off[b + 1]] with partner ii, CAV jj, zone zz."""
    n, n_z = t_in.shape[1], t_in.shape[2]
    n_t1 = s_b.shape[2]
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    tn = np.empty((n, n_z))
    nxt = np.empty(len(sel), dtype=np.intp)
    m = 0
    for q in range(len(sel)):
        b = sel[q]
        tn[:] = -np.inf
        for r in range(row_off[b], row_off[b + 1]):
            i, j, z = ii[r], jj[r], zz[r]
            c, e = first_crossing(s_b, b, i, shift[i], line[i, z], t, dt)
            if c >= n_t1:
                continue  # never within the horizon: sets no t_min
            if e > tn[j, z]:
                tn[j, z] = e
        done = check and watch.on
        if done:
            for j in range(n):
                for z in range(n_z):
                    if watch.watched[b, j, z]:
                        lo, hi = watch.lo[b, j, z], watch.hi[b, j, z]
                        if not ((lo == -np.inf or tn[j, z] > lo) and tn[j, z] <= hi):
                            done = False
        changed = False
        for j in range(n):
            for z in range(n_z):
                t_used[b, j, z] = tn[j, z] if done else t_in[b, j, z]
                if tn[j, z] != t_in[b, j, z]:
                    changed = True
                t_in[b, j, z] = tn[j, z]
        if not done and (held[b] or changed):
            nxt[m] = b
            m += 1
    return nxt[:m]


def settle_numpy(s_b: np.ndarray, sel: np.ndarray, line: np.ndarray, shift: np.ndarray, t: np.ndarray,
                 row_off: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray, watch: TMinWatch, check: bool,
                 held: np.ndarray, t_in: np.ndarray, t_used: np.ndarray) -> np.ndarray:
    """`settle` as array expressions (the reference)."""
    b_n, n, n_z = t_in.shape
    bb = np.repeat(np.arange(b_n), np.diff(row_off))
    # exit times (B', N, Z) of the worlds of sel (inf: none)
    _, t_out, _ = first_crossings(np.ascontiguousarray(line, dtype=s_b.dtype), s_b[sel],
                                  np.ascontiguousarray(shift, dtype=s_b.dtype), t)
    e = np.full((b_n, n, max(n_z, 1)), np.inf)
    e[sel] = t_out
    t_next = t_min_of_exits(bb, ii, jj, zz, e, b_n, n, n_z)
    if check and watch.on:
        lo, hi, tn = watch.lo[sel], watch.hi[sel], t_next[sel]
        ok = ((lo == -np.inf) | (tn > lo)) & (tn <= hi)
        done = np.all(ok | ~watch.watched[sel], axis=(1, 2))
    else:
        done = np.zeros(len(sel), dtype=bool)
    t_used[sel] = np.where(done[:, None, None], t_next[sel], t_in[sel])
    nxt = sel[~done & (held[sel] | np.any(t_next[sel] != t_in[sel], axis=(1, 2)))]
    t_in[sel] = t_next[sel]
    return nxt


@njit(cache=True)
def first_rows(bb: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray, prev: np.ndarray, tm_prev: np.ndarray,
               b_n: int, n_t: int) -> tuple[np.ndarray, ...]:
    """The tables of a rollout's passes from its pair rows bb, ii, jj, zz (R,) (by world, `pair_rows`),
    the previous set prev (N, N) and its t_min tm_prev (N, Z) [s]: row_off (B+1,) world b's rows
    [row_off[b]:row_off[b + 1]]; the watch's watched (B, N, Z) (an entry per (b, j, z) of a row),
    entry, lo, hi, thr (E, T), halt as `TMinWatch` before any pass; pass 1's t_in (B, N, Z) (where a
    yielding CAV keeps exactly its partners of the previous set in a zone, tm_prev; else -inf),
    dyn (P, 4) the rows (maneuver row, i, j, z) of the other entries (held until the partner left)
    and held (B,) the worlds with such rows. `first_rows_numpy`: the reference."""
    n, n_z = tm_prev.shape
    n_r = len(bb)
    row_off = np.zeros(b_n + 1, dtype=np.intp)
    for r in range(n_r):
        row_off[bb[r] + 1] += 1
    for b in range(b_n):
        row_off[b + 1] += row_off[b]
    watched = np.zeros((b_n, n, n_z), dtype=np.bool_)
    fresh = np.zeros((b_n, n, n_z), dtype=np.bool_)  # an entry with a pair not in the previous set
    for r in range(n_r):
        watched[bb[r], jj[r], zz[r]] = True
        if not prev[ii[r], jj[r]]:
            fresh[bb[r], jj[r], zz[r]] = True
    entry = np.full((b_n, n, n_z), -1, dtype=np.intp)
    n_e = 0
    for b in range(b_n):
        for j in range(n):
            for z in range(n_z):
                if watched[b, j, z]:
                    entry[b, j, z] = n_e
                    n_e += 1
    t_in = np.full((b_n, n, n_z), -np.inf)
    held = np.zeros(b_n, dtype=np.bool_)
    n_d = 0
    for r in range(n_r):
        if fresh[bb[r], jj[r], zz[r]]:
            n_d += 1
    dyn = np.empty((n_d, 4), dtype=np.intp)
    d = 0
    for r in range(n_r):
        b, j, z = bb[r], jj[r], zz[r]
        if fresh[b, j, z]:
            dyn[d, 0], dyn[d, 1], dyn[d, 2], dyn[d, 3] = b + 1, ii[r], j, z
            d += 1
            held[b] = True
        else:
            t_in[b, j, z] = tm_prev[j, z]
    return (row_off, watched, entry, np.full((b_n, n, n_z), -np.inf), np.full((b_n, n, n_z), np.inf),
            np.full((n_e, n_t), np.nan), np.zeros((n_e, n_t), dtype=np.bool_), t_in, dyn, held)


def first_rows_numpy(bb: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray, prev: np.ndarray,
                     tm_prev: np.ndarray, b_n: int, n_t: int) -> tuple[np.ndarray, ...]:
    """`first_rows` as array expressions (the reference)."""
    n, n_z = tm_prev.shape
    row_off = np.searchsorted(bb, np.arange(b_n + 1)).astype(np.intp)
    watched = np.zeros((b_n, n, n_z), dtype=bool)
    watched[bb, jj, zz] = True
    entry = np.full(watched.shape, -1, dtype=np.intp)
    n_e = int(watched.sum())
    entry[watched] = np.arange(n_e)
    same = prev[ii, jj]  # row's pair was in the previous set
    key = (bb * n + jj) * n_z + zz
    fresh = np.zeros(b_n * n * n_z, dtype=bool)
    fresh[key[~same]] = True
    d = np.nonzero(fresh[key])[0]
    dyn = np.empty((len(d), 4), dtype=np.intp)
    dyn[:, 0], dyn[:, 1], dyn[:, 2], dyn[:, 3] = bb[d] + 1, ii[d], jj[d], zz[d]
    t_in = np.full((b_n, n, n_z), -np.inf)
    guess = ~fresh[key]
    t_in[bb[guess], jj[guess], zz[guess]] = tm_prev[jj[guess], zz[guess]]
    held = np.zeros(b_n, dtype=bool)
    held[bb[d]] = True
    return (row_off, watched, entry, np.full((b_n, n, n_z), -np.inf), np.full((b_n, n, n_z), np.inf),
            np.full((n_e, n_t), np.nan), np.zeros((n_e, n_t), dtype=bool), t_in, dyn, held)
