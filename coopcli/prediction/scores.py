"""What `rollout.scored` must compute compiled from B rollouts, in one call (a prediction of a
planner cycle is small: the numpy calls around the kernels cost as much as the kernels): the zone
events and the loss integrals. The weights and the switching cost are cheap and stay in `cost`."""

from __future__ import annotations

import numpy as np

from coopcli.compiled import njit
from coopcli.prediction.cost import loss_integrals
from coopcli.prediction.crossings import zone_events


@njit(cache=True)
def rollout_scores(stop: np.ndarray, target: np.ndarray, x: np.ndarray, shift: np.ndarray, t: np.ndarray,
                   zid: np.ndarray, zr_valid: np.ndarray, route: np.ndarray, valid: np.ndarray, pz: np.ndarray,
                   pv: np.ndarray, cand: np.ndarray, overlap: np.ndarray, n_z: int, v: np.ndarray, v_max: np.ndarray,
                   dt: float) -> tuple[np.ndarray, ...]:
    """`crossings.zone_events` (its arguments first, its 11 results first) and the loss integrals
    (B, N) [s] of v, v_max (B, N, T+1) float64 C-contiguous (`cost.loss_integrals`)."""
    (entry_t, exit_t, entered, exited, on_zone, rank, conflict, order, unfulfilled, collision,
     any_unf) = zone_events(stop, target, x, shift, t, zid, zr_valid, route, valid, pz, pv, cand, overlap, n_z)
    return (entry_t, exit_t, entered, exited, on_zone, rank, conflict, order, unfulfilled, collision, any_unf,
            loss_integrals(v, v_max, dt))
