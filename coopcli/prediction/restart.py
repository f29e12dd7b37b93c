"""Restarting a pass of the t_min fixed point where it can first differ from the pass before (`prediction.exact`).

A candidate rolled out again with new t_min steps exactly as in its pass before up to the first step
whose t_min decision flips under them (`scene.step.TMinWatch` logs every watched decision per step:
the earliest arrival compared and whether the CAV halted); every other part of the step reads the
world's state only. So the compiled roll starts that candidate's next pass from the previous pass's
world state at the last mark at or before that step: its samples and decisions before it are kept
(they are those the full pass would record), and its watch's lo / hi are rebuilt from the kept
decisions (`rewind`). Marks are taken at samples n_keep, n_keep + EVERY, ... (before n_keep the worlds
are one and act on the previous maneuver; a restart before the first mark starts from 0).

A mark holds the parts of `World` a step reads before writing them, and the roll's own leaving
record: s, v, a, t_slow, valid, yields, t_wait, release, release_until, region, n_deadlocks, gone,
gone_v. Not held: a_buf (the predictor's one row, written by every step before it is read), a_ext
(set before every step), lead (only written).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from coopcli.compiled import njit

from coopcli.scene.step import TMinWatch, World

EVERY = 4  # [steps] between marks (measured at B100_N40, IDM: a restart falls ~1.5 steps before its flip)


class Marks(NamedTuple):
    """The world states of a roll at its marks (module docstring). on: marks are taken (a next pass
    may restart from them); k0 the first mark's sample, every [steps] between marks; the fields
    (C, B, N) (n_deadlocks: the breaker's picks per slot, as World) at mark c = sample k0 + c * every."""

    on: bool
    k0: int
    every: int
    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    t_slow: np.ndarray
    t_wait: np.ndarray
    release_until: np.ndarray
    gone_v: np.ndarray
    valid: np.ndarray
    yields: np.ndarray
    release: np.ndarray
    gone: np.ndarray
    region: np.ndarray
    n_deadlocks: np.ndarray


@njit(cache=True)
def marks(on: bool, b_n: int, n: int, n_keep: int, n_t: int) -> Marks:
    """The marks of a roll of b_n worlds of n slots over n_t steps, every EVERY steps (off: 1-sized
    arrays, nothing taken). Compiled: `exact.fixed_point` makes them."""
    every = EVERY
    c = (n_t - n_keep) // every + 1 if on and n_keep <= n_t else 0
    shape = (max(c, 1), b_n, n) if c else (1, 1, 1)
    f64, b8, ip = np.float64, np.bool_, np.intp
    return Marks(c > 0, n_keep, every, np.empty(shape, f64), np.empty(shape, f64), np.empty(shape, f64),
                 np.empty(shape, f64), np.empty(shape, f64), np.empty(shape, f64), np.empty(shape, f64),
                 np.empty(shape, b8), np.empty(shape, b8), np.empty(shape, b8), np.empty(shape, b8),
                 np.empty(shape, ip), np.empty(shape, ip))


@njit(cache=True, inline="always")
def is_mark(mk: Marks, k: int) -> bool:
    """Sample k is a mark."""
    return mk.on and k >= mk.k0 and (k - mk.k0) % mk.every == 0


@njit(cache=True, inline="always")
def take(mk: Marks, w: World, gone: np.ndarray, gone_v: np.ndarray, b: int, k: int) -> None:
    """Mark world b's state at sample k (a mark)."""
    c = (k - mk.k0) // mk.every
    for i in range(w.s.shape[1]):
        mk.s[c, b, i] = w.s[b, i]
        mk.v[c, b, i] = w.v[b, i]
        mk.a[c, b, i] = w.a[b, i]
        mk.t_slow[c, b, i] = w.t_slow[b, i]
        mk.t_wait[c, b, i] = w.t_wait[b, i]
        mk.release_until[c, b, i] = w.release_until[b, i]
        mk.gone_v[c, b, i] = gone_v[b, i]
        mk.valid[c, b, i] = w.valid[b, i]
        mk.yields[c, b, i] = w.yields[b, i]
        mk.release[c, b, i] = w.release[b, i]
        mk.gone[c, b, i] = gone[b, i]
        mk.region[c, b, i] = w.region[b, i]
        mk.n_deadlocks[c, b, i] = w.n_deadlocks[b, i]


@njit(cache=True, inline="always")
def resume(mk: Marks, w: World, gone: np.ndarray, gone_v: np.ndarray, b: int, k: int) -> None:
    """World b takes its state marked at sample k (a mark)."""
    c = (k - mk.k0) // mk.every
    for i in range(w.s.shape[1]):
        w.s[b, i] = mk.s[c, b, i]
        w.v[b, i] = mk.v[c, b, i]
        w.a[b, i] = mk.a[c, b, i]
        w.t_slow[b, i] = mk.t_slow[c, b, i]
        w.t_wait[b, i] = mk.t_wait[c, b, i]
        w.release_until[b, i] = mk.release_until[c, b, i]
        gone_v[b, i] = mk.gone_v[c, b, i]
        w.valid[b, i] = mk.valid[c, b, i]
        w.yields[b, i] = mk.yields[c, b, i]
        w.release[b, i] = mk.release[c, b, i]
        gone[b, i] = mk.gone[c, b, i]
        w.region[b, i] = mk.region[c, b, i]
        w.n_deadlocks[b, i] = mk.n_deadlocks[c, b, i]


@njit(cache=True)
def restart_steps(watch: TMinWatch, k0: int, every: int, t_new: np.ndarray, worlds: np.ndarray,
                  k_last: np.ndarray) -> np.ndarray:
    """(len(worlds),) the sample each of worlds starts its next pass at with t_new (B, N, Z) [s]: the
    last mark (k0, k0 + every, ...) at or before its first step whose logged t_min decision flips
    (none: k_last (B,), the last sample its pass recorded); 0 before the first mark."""
    out = np.zeros(len(worlds), dtype=np.intp)
    n, n_z = watch.entry.shape[1], watch.entry.shape[2]
    for q in range(len(worlds)):
        b = worlds[q]
        k = k_last[b]
        for i in range(n):
            for z in range(n_z):
                e = watch.entry[b, i, z]
                if e < 0:
                    continue
                tn = t_new[b, i, z]
                for s in range(k):  # the decision at step s would go the other way (never where none was logged)
                    if (watch.thr[e, s] < tn) != watch.halt[e, s]:
                        k = s
                        break
        out[q] = 0 if k < k0 else k0 + (k - k0) // every * every
    return out


@njit(cache=True)
def rewind(watch: TMinWatch, worlds: np.ndarray, start: np.ndarray) -> None:
    """The watch of worlds as a pass starting them at start (len(worlds),) holds it: the decisions
    logged before start kept, lo / hi theirs, the rest of the log cleared."""
    n, n_z, n_t = watch.entry.shape[1], watch.entry.shape[2], watch.thr.shape[1]
    for q in range(len(worlds)):
        b = worlds[q]
        for i in range(n):
            for z in range(n_z):
                e = watch.entry[b, i, z]
                if e < 0:
                    continue
                lo, hi = -np.inf, np.inf
                for s in range(start[q]):
                    thr = watch.thr[e, s]
                    if thr == thr:  # logged (as the step tightens them)
                        if watch.halt[e, s]:
                            lo = max(lo, thr)
                        else:
                            hi = min(hi, thr)
                for s in range(start[q], n_t):
                    watch.thr[e, s] = np.nan
                    watch.halt[e, s] = False
                watch.lo[b, i, z] = lo
                watch.hi[b, i, z] = hi
