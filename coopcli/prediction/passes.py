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

from coopcli.prediction.crossings import crossing_time, first_crossings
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
            lk, sh = line[i, z], shift[i]
            c = 0  # as first_crossings: the samples before the line
            for k in range(n_t1):
                if s_b[b, i, k] + sh < lk:
                    c += 1
            if c == 0:
                e = 0.0
            elif c >= n_t1:
                continue  # never within the horizon: sets no t_min
            else:
                e = crossing_time(s_b[b, i, c - 1] + sh, s_b[b, i, c] + sh, lk, t[c - 1], dt)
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
