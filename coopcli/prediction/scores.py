"""What `rollout.scored` derives from B rollouts, in one compiled call (a prediction of a planner
cycle is small: the numpy calls around three kernels cost as much as the kernels)."""

from __future__ import annotations

import numpy as np

from coopcli.compiled import njit
from coopcli.prediction.cost import SWITCH_COST, T_SLOW_SCALE, loss_integrals
from coopcli.prediction.crossings import zone_events


@njit(cache=True)
def rollout_scores(stop: np.ndarray, target: np.ndarray, x: np.ndarray, shift: np.ndarray, t: np.ndarray,
                   zid: np.ndarray, zr_valid: np.ndarray, route: np.ndarray, valid: np.ndarray, pz: np.ndarray,
                   pv: np.ndarray, cand: np.ndarray, overlap: np.ndarray, n_z: int, v: np.ndarray, v_max: np.ndarray,
                   dt: float, t_slow: np.ndarray, previous_order: np.ndarray,
                   has_previous: bool) -> tuple[np.ndarray, ...]:
    """`crossings.zone_events` (its arguments first, its 11 results first) and the cost's parts:
    the loss integrals (B, N) [s] of v, v_max (B, N, T+1) float64 C-contiguous (`cost.loss_integrals`),
    the weights w (N,) (`cost.weights` of t_slow (N,) float64 [s]) and w where valid else 0 (N,) (the
    time loss is integrals @ that, in numpy), and the switching cost (B,) [s] against previous_order
    (N, N) bool (`cost.switching_cost`; zeros without has_previous). The same operations as those."""
    (entry_t, exit_t, entered, exited, on_zone, rank, conflict, order, unfulfilled, collision,
     any_unf) = zone_events(stop, target, x, shift, t, zid, zr_valid, route, valid, pz, pv, cand, overlap, n_z)
    integral = loss_integrals(v, v_max, dt)
    n = len(t_slow)
    w, w_valid = np.empty(n), np.empty(n)
    for i in range(n):
        w[i] = 1.0 + t_slow[i] / T_SLOW_SCALE
        w_valid[i] = w[i] if valid[i] else 0.0
    b_n = order.shape[0]
    switch = np.zeros(b_n)
    if has_previous:
        for b in range(b_n):
            c = 0
            for i in range(n):
                for j in range(n):
                    if order[b, i, j] and not previous_order[i, j]:
                        c += 1
            switch[b] = SWITCH_COST * np.float64(c)
    return (entry_t, exit_t, entered, exited, on_zone, rank, conflict, order, unfulfilled, collision, any_unf,
            integral, w, w_valid, switch)
