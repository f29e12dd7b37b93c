"""The planner's cost of a prediction (DESIGN.md).

L(P) = sum_i w_i * integral over the horizon of (1 - v_i(t) / v_max_i(t)) dt, w_i = 1 + t_slow_i / 10 s,
plus the switching cost 1 s * |O(P) \\ O(P*_{k-1})|, O = the predicted crossing order as ordered
conflicting pairs. Optionally a stop penalty: a fixed cost per vehicle whose predicted speed falls
below STOP_SPEED (1 km/h) at some sample after t = 0 (`predicted_stops`). The integrand is clipped at 0 (driving above the limit earns nothing) and
integrated with the trapezoidal rule on the rollout's time grid.
"""

from __future__ import annotations

import numpy as np
from coopcli.compiled import njit

T_SLOW_SCALE = 10.0  # [s] w = 1 + t_slow / T_SLOW_SCALE
SWITCH_COST = 1.0  # [s] per ordered pair of the new order that is not in the previous one
STOP_SPEED = 1.0 / 3.6  # [m/s] a predicted speed below this is a stop (the stopped-vehicles metric's bound)


def weights(t_slow: np.ndarray, scale: float = T_SLOW_SCALE) -> np.ndarray:
    """Waiting-time weights w_i = 1 + t_slow_i / scale (10 s), (N,)."""
    return 1.0 + np.asarray(t_slow, dtype=float) / scale


def time_loss(v: np.ndarray, v_max: np.ndarray, w: np.ndarray, dt: float, valid: np.ndarray | None = None) -> np.ndarray:
    """(B,) [s]: v, v_max (B, N, T+1) [m/s] on the time grid of step dt [s]; w (N,); valid (N,).
    C-contiguous float64 records: the integrals compiled (`loss_integrals`), else `loss_integrals_numpy`."""
    fast = all(x.dtype == np.float64 and x.flags.c_contiguous and x.ndim == 3 for x in (v, v_max))
    integral = (loss_integrals if fast and v.shape == v_max.shape else loss_integrals_numpy)(v, v_max, float(dt))
    return weighted_loss(integral, w, valid)


def weighted_loss(integral: np.ndarray, w: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """(B,) [s] the time loss of the loss integrals (B, N) [s] with weights w (N,), invalid vehicles
    (valid (N,) False) weighing 0."""
    ww = w if valid is None else np.where(valid, w, 0.0)
    return integral @ ww


def switching_cost(order: np.ndarray, previous_order: np.ndarray | None, per_pair: float = SWITCH_COST) -> np.ndarray:
    """(B,) [s]: per_pair (1 s) per ordered pair (i, j) in order[b] (B, N, N) missing from previous_order (N, N)."""
    if previous_order is None:
        return np.zeros(order.shape[0])
    return per_pair * np.sum(order & ~previous_order[None], axis=(1, 2)).astype(float)


def predicted_stops(v: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """(B,) number of vehicles whose speed v (B, N, T+1) [m/s] falls below STOP_SPEED at some
    sample after t = 0 (a vehicle standing at t = 0 counts when it is still standing at the next sample)."""
    stopped = np.any(v[..., 1:] < STOP_SPEED, axis=-1)  # (B, N)
    if valid is not None:
        stopped = stopped & np.asarray(valid, dtype=bool)[None]
    return stopped.sum(axis=-1).astype(float)


def loss_integrals_numpy(v: np.ndarray, v_max: np.ndarray, dt: float) -> np.ndarray:
    """(B, N) [s] the integral of each vehicle's loss (the module docstring) in numpy (the reference)."""
    loss = np.clip(1.0 - v / np.maximum(v_max, 0.1), 0.0, None)
    return dt * (loss.sum(axis=-1) - 0.5 * (loss[..., 0] + loss[..., -1]))


@njit(cache=True)
def loss_integrals(v: np.ndarray, v_max: np.ndarray, dt: float) -> np.ndarray:
    """`loss_integrals_numpy` of C-contiguous float64 (B, N, T+1) records in one pass, bit for bit: the
    same operations, and the sum over the samples in numpy's pairwise order (`_pairwise_sum`)."""
    b_n, n, n_t1 = v.shape
    out = np.empty((b_n, n))
    loss = np.empty(n_t1)
    for b in range(b_n):
        for i in range(n):
            for k in range(n_t1):
                m = v_max[b, i, k]
                m = m if (m >= 0.1 or m != m) else 0.1  # np.maximum (NaN propagates)
                x = 1.0 - v[b, i, k] / m
                loss[k] = x if (x >= 0.0 or x != x) else 0.0  # np.clip(x, 0, None)
            out[b, i] = dt * (_pairwise_sum(loss, 0, n_t1) - 0.5 * (loss[0] + loss[n_t1 - 1]))
    return out


@njit(cache=True)
def _pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:
    """sum(a[lo:lo + n]) added in the order of numpy's float64 add.reduce over a contiguous axis
    (numpy/_core/src/umath/loops_utils.h.src, pairwise_sum: blocks of <= 128 with 8 partial sums,
    longer runs halved at a multiple of 8 and their sums added). Without recursion: numba's cache
    does not load a recursive kernel safely."""
    if n <= 128:
        return _block_sum(a, lo, n)
    # post-order over the halving tree: tasks (lo, n) to sum (n > 0) or an addition of the last two sums (n < 0)
    t_lo, t_n = np.empty(128, dtype=np.intp), np.empty(128, dtype=np.intp)
    sums = np.empty(64)
    t_lo[0], t_n[0] = lo, n
    n_task, n_sum = 1, 0
    while n_task:
        n_task -= 1
        lo_k, n_k = t_lo[n_task], t_n[n_task]
        if n_k < 0:
            n_sum -= 1
            sums[n_sum - 1] = sums[n_sum - 1] + sums[n_sum]
        elif n_k <= 128:
            sums[n_sum] = _block_sum(a, lo_k, n_k)
            n_sum += 1
        else:
            n2 = n_k // 2
            n2 -= n2 % 8
            t_lo[n_task], t_n[n_task] = 0, -1  # after both halves: left + right
            t_lo[n_task + 1], t_n[n_task + 1] = lo_k + n2, n_k - n2
            t_lo[n_task + 2], t_n[n_task + 2] = lo_k, n2  # the left half first
            n_task += 3
    return sums[0]


@njit(cache=True, inline="always")
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """numpy's pairwise sum of a[lo:lo + n], n <= 128 (no halving)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res
