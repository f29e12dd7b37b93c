"""Ending a pass of the t_min fixed point early (`prediction.exact`): a world whose next pass is certain.

A pass whose candidate will surely be rolled out again is overwritten by that pass; all that is read
from it are its partners' exit times (-> t_next, `scene.constraints.t_min_of_exits`). So the compiled
roll stops stepping world b at sample k once both are known:

- t_next: every partner i of every pair row of b has either left its zone by sample k (rear past
  the target line: the exit time `passes.settle` finds, same samples and interpolation) or surely will
  not by the last sample (at a_max from now its rear cannot reach the line: a CAV's acceleration is
  clipped to a_max, and ballistic steps cover at most v dt + a_max dt^2 / 2);
- the next pass: with t_next, some watched t_min decision of the pass is already flipped
  (`TMinWatch`: lo and hi only tighten as the pass goes on, so it stays flipped), hence the
  candidate is not done, and it was held in pass 1 or its t_min changes.

The pass must not be the last (`on`). A stopped world's samples after the stop repeat its last
state (a: 0); the next pass overwrites them. The numpy reference rolls every pass fully.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from coopcli.compiled import njit

from coopcli.prediction.crossings import crossing_time
from coopcli.scene.step import Maneuver, TMinWatch

# [m] added to a partner's farthest reach: the rounding of its position over a horizon of steps
# (~1e-12 m) is far below it
REACH_SLACK = 1e-6
EARLY_STOP_MIN = 200  # worlds x vehicles below which a pass is rolled to the end (measured: at B = 1, N = 10
# building the record took ~0.08 ms of a ~1.1 ms predict, the whole roll ~0.18 ms)


class EarlyStop(NamedTuple):
    """When the roll may stop a world (module docstring). on: this pass is not the last; held (B,)
    bool: pass 1 holds some of b's pairs until the partner left (its t_min in force is then not
    man.t_min[b + 1]); world b's t_min entries (j, z) are ent_j / ent_z[ent_off[b]:ent_off[b + 1]],
    entry e's pair rows [row_off[e]:row_off[e + 1]] with the partner's slot row_i, the line row_line
    [m] and the shift row_shift [m] (-half length) the exit times cross; t (T+1,) [s] sample times;
    a_max [m/s^2] the CAVs' acceleration limit; min_slots: the rolled worlds x vehicles below which a
    pass is rolled to the end (EARLY_STOP_MIN when built, `for_pass`). Out: k_stop (B,) the last sample
    recorded of world b (T: the whole pass). Work: row_t (R,) [s] the partner's exit (inf: surely none),
    row_open (R,) not yet known, n_open (B,) rows of b not yet known."""

    on: bool
    held: np.ndarray
    ent_off: np.ndarray
    ent_j: np.ndarray
    ent_z: np.ndarray
    row_off: np.ndarray
    row_i: np.ndarray
    row_line: np.ndarray
    row_shift: np.ndarray
    t: np.ndarray
    a_max: float
    min_slots: int
    k_stop: np.ndarray
    row_t: np.ndarray
    row_open: np.ndarray
    n_open: np.ndarray


def early_stop(on: bool, b_n: int, pos: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray,
               line: np.ndarray, shift: np.ndarray, t: np.ndarray, a_max: float, n_t: int) -> EarlyStop:
    """The record of the passes of b_n worlds, built once for all of them (each pass `clear`s it and
    switches it on or off, `for_pass`): pos, ii, jj, zz (R,) the world, partner, yielding CAV and zone
    of the pair rows; line (N, Z) [m] the exit lines (`exact.exit_lines`) per vehicle and zone (inf: not on
    its route); shift (N,) [m]. Off (on False, no rows, or fewer than EARLY_STOP_MIN vehicle slots
    over all worlds: no pass would stop early, `for_pass`): empty tables."""
    def ints(x):
        return np.ascontiguousarray(x, dtype=np.intp)

    def floats(x):
        return np.ascontiguousarray(x, dtype=np.float64)

    return stop_record(bool(on), b_n, ints(pos), ints(ii), ints(jj), ints(zz), floats(line), floats(shift), floats(t),
                       float(a_max), n_t, int(EARLY_STOP_MIN))


@njit(cache=True)
def stop_record(on: bool, b_n: int, pos: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray,
                line: np.ndarray, shift: np.ndarray, t: np.ndarray, a_max: float, n_t: int,
                min_slots: int) -> EarlyStop:
    """`early_stop` below min_slots vehicle slots (compiled: `exact.fixed_point` builds it; rows sorted
    by world, CAV and zone, each entry's first row opening it)."""
    if not on or len(pos) == 0 or b_n * len(shift) < min_slots:
        e_i, e_f = np.zeros(0, dtype=np.intp), np.zeros(0)
        return EarlyStop(False, np.zeros(b_n, dtype=np.bool_), np.zeros(b_n + 1, dtype=np.intp), e_i, e_i,
                         np.zeros(1, dtype=np.intp), e_i, e_f, e_f, t, a_max, min_slots,
                         np.full(b_n, n_t, dtype=np.intp), e_f, np.zeros(0, dtype=np.bool_),
                         np.zeros(b_n, dtype=np.intp))
    n_r = len(pos)
    key = (pos * (jj.max() + 1) + jj) * (zz.max() + 1) + zz  # grows with (pos, jj, zz): a stable sort is lexsort's
    order = np.argsort(key, kind="mergesort")
    n_e = 0
    for q in range(n_r):
        if q == 0 or key[order[q]] != key[order[q - 1]]:
            n_e += 1
    row_off = np.empty(n_e + 1, dtype=np.intp)
    ent_j = np.empty(n_e, dtype=np.intp)
    ent_z = np.empty(n_e, dtype=np.intp)
    ent_off = np.zeros(b_n + 1, dtype=np.intp)
    n_open = np.zeros(b_n, dtype=np.intp)
    row_i = np.empty(n_r, dtype=np.intp)
    row_line = np.empty(n_r)
    row_shift = np.empty(n_r)
    e = 0
    for q in range(n_r):
        r = order[q]
        if q == 0 or key[r] != key[order[q - 1]]:
            row_off[e] = q
            ent_j[e] = jj[r]
            ent_z[e] = zz[r]
            ent_off[pos[r] + 1] += 1
            e += 1
        n_open[pos[r]] += 1
        row_i[q] = ii[r]
        row_line[q] = line[ii[r], zz[r]]
        row_shift[q] = shift[ii[r]]
    row_off[n_e] = n_r
    for b in range(b_n):
        ent_off[b + 1] += ent_off[b]
    return EarlyStop(on, np.zeros(b_n, dtype=np.bool_), ent_off, ent_j, ent_z, row_off, row_i, row_line, row_shift, t,
                     a_max, min_slots, np.full(b_n, n_t, dtype=np.intp), np.full(n_r, np.inf),
                     np.ones(n_r, dtype=np.bool_), n_open)


@njit(cache=True)
def for_pass(es: EarlyStop, last: bool, rolled: int, n: int, n_rows: int) -> EarlyStop:
    """es as the record of a pass that rolls `rolled` worlds of n slots with n_rows pair rows: off for
    the last pass, without rows, or below es.min_slots vehicle slots (there the roll costs less than
    the record's bookkeeping). Compiled: `exact.fixed_point` calls it between its passes."""
    on = es.on and not last and rolled * n >= es.min_slots and n_rows > 0
    if on == es.on:
        return es
    return EarlyStop(on, es.held, es.ent_off, es.ent_j, es.ent_z, es.row_off, es.row_i, es.row_line, es.row_shift,
                     es.t, es.a_max, es.min_slots, es.k_stop, es.row_t, es.row_open, es.n_open)


@njit(cache=True, inline="always")
def clear(es: EarlyStop, held: np.ndarray) -> None:
    """es as before any pass: no exit known, nothing stopped (k_stop: the last sample), held (B,) bool."""
    es.k_stop[:] = es.t.shape[0] - 1
    es.row_t[:] = np.inf
    es.row_open[:] = True
    for b in range(len(es.n_open)):
        es.n_open[b] = es.row_off[es.ent_off[b + 1]] - es.row_off[es.ent_off[b]]
        es.held[b] = held[b]


@njit(cache=True, inline="always")
def track_exits(es: EarlyStop, s_out: np.ndarray, v_out: np.ndarray, b: int, k: int, n_t: int, dt: float) -> None:
    """The partners' exits of world b known at sample k (s_out, v_out (B, N, T+1) recorded up to k)."""
    t_rem = (n_t - k) * dt
    dt_t = es.t[1] - es.t[0] if es.t.shape[0] > 1 else 0.0
    for e in range(es.ent_off[b], es.ent_off[b + 1]):
        for r in range(es.row_off[e], es.row_off[e + 1]):
            if not es.row_open[r]:
                continue
            i = es.row_i[r]
            sh = es.row_shift[r]
            lk = es.row_line[r]
            x = s_out[b, i, k] + sh
            if not x < lk:  # first sample at or past the line (s never decreases)
                es.row_t[r] = 0.0 if k == 0 else crossing_time(s_out[b, i, k - 1] + sh, x, lk, es.t[k - 1], dt_t)
            elif x + v_out[b, i, k] * t_rem + 0.5 * es.a_max * t_rem * t_rem + REACH_SLACK < lk:
                es.row_t[r] = np.inf  # cannot reach the line within the horizon
            else:
                continue
            es.row_open[r] = False
            es.n_open[b] -= 1


@njit(cache=True, inline="always")
def next_pass_certain(es: EarlyStop, watch: TMinWatch, man: Maneuver, b: int) -> bool:
    """World b's exits are all known (n_open 0) and with the t_next they give, rollout_step rolls b again
    (`same_rollout` false, and held or t_next differs from the t_min of the pass)."""
    if es.n_open[b] > 0:
        return False
    flips = False
    changed = es.held[b]
    for e in range(es.ent_off[b], es.ent_off[b + 1]):
        j, z = es.ent_j[e], es.ent_z[e]
        tn = -np.inf  # t_min_of_exits: the latest finite exit of the entry's partners
        for r in range(es.row_off[e], es.row_off[e + 1]):
            if es.row_t[r] < np.inf:
                tn = max(tn, es.row_t[r])
        lo, hi = watch.lo[b, j, z], watch.hi[b, j, z]
        if not ((lo == -np.inf or tn > lo) and tn <= hi):
            flips = True
        if tn != man.t_min[b + 1, j, z]:
            changed = True
    return flips and changed


@njit(cache=True, inline="always")
def freeze(s_out: np.ndarray, v_out: np.ndarray, a_out: np.ndarray, vmax_out: np.ndarray, b: int, k: int) -> None:
    """World b's samples after k repeat sample k, its accelerations from step k on are 0."""
    n, n_t1 = s_out.shape[1], s_out.shape[2]
    for i in range(n):
        for q in range(k + 1, n_t1):
            s_out[b, i, q] = s_out[b, i, k]
            v_out[b, i, q] = v_out[b, i, k]
            vmax_out[b, i, q] = vmax_out[b, i, k]
        for q in range(k, n_t1 - 1):
            a_out[b, i, q] = 0.0
