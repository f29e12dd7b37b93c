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
