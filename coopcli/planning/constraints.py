"""NC lists, conflicting CAV pairs and the space-time constraints of a predicted priority set."""

from __future__ import annotations

import numpy as np

from coopcli.planning.problem import Constraints
from coopcli.scene.cav import CAVParams, lost_priorities, rejected_candidates, revokes_commitment
from coopcli.scene.constraints import (  # noqa: F401 (live_pair_zones: the planners')
    constraint_rows,
    live_pair_zones,
    rejected_on_receipt,
    scene_pairs,
)
from coopcli.scene.perception import map_tables, step_tables
from coopcli.prediction.rollout import Prediction
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState


def conflicting_cavs(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """(N, N) bool, read-only: CAVs i != j whose routes conflict in a zone both still have ahead."""
    return scene_pairs(idx, st).conflicting


def nc_lists(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """nc[i, j] (N, N) bool, read-only: CAV j is on CAV i's NC list (no conflict in any zone both have ahead)."""
    return scene_pairs(idx, st).nc


def constraints_of(idx: SceneIndex, st: SceneState, priority: np.ndarray, pred: Prediction, b: int,
                   t: float) -> Constraints:
    """For every pair <i, j> of `priority` and every zone they share ahead: t_max of i at its target
    line (t + i's predicted exit time of that zone, rollout b) and t_min of j at its stop line: the
    t_min the prediction applied to j there (`Prediction.t_min`, the step engine: exactly what the
    predicted CAV honoured), else t + i's predicted exit time (`scene.constraints.constraint_rows`)."""
    t_min = None if pred.t_min is None else pred.t_min[b]
    return Constraints(*constraint_rows(scene_pairs(idx, st), priority, pred.zone_exit_t[b], t_min, t))


def rejected_sets(idx: SceneIndex, st: SceneState, sets: np.ndarray, pred: Prediction, cp: CAVParams, k: int,
                  dt: float, previous: np.ndarray | None) -> np.ndarray:
    """(B,) bool: a CAV would reject the plan of candidate b when it receives it at sample k (the
    latency): a constraint it cannot meet (`cav.rejected_candidates`) or a priority taken away that it
    can no longer give up (`cav.revokes_commitment` against the previous set), exactly the simulator's
    `receive_plan` on the predicted state. Only for predictions of the step engine (CAV-exact)."""
    b_n = sets.shape[0]
    if pred.t_min is None:
        return np.zeros(b_n, dtype=bool)
    k = min(k, pred.s.shape[2] - 1)
    sp = scene_pairs(idx, st)
    r = np.ascontiguousarray(st.route, dtype=np.intp)
    mt = map_tables(idx)
    has_prev = previous is not None
    prev = np.asarray(previous, dtype=bool) if has_prev else np.zeros((st.n, st.n), dtype=bool)
    return rejected_on_receipt(cp.b_reject, cp.a_max, cp.t_max_slack, k * dt, np.ascontiguousarray(sets, dtype=bool),
                               sp.live, sp.zone, sp.target_i, sp.stop_j, pred.s, pred.v, k, 0.5 * st.length,
                               step_tables(idx).v_cap, r, pred.t_min,
                               pred.zone_exit_t, prev, has_prev, mt.own_stop, mt.own_target, sp.cz)


def rejected_sets_numpy(idx: SceneIndex, st: SceneState, sets: np.ndarray, pred: Prediction, cp: CAVParams, k: int,
                        dt: float, previous: np.ndarray | None) -> np.ndarray:
    """`rejected_sets` as calls of the cav functions on numpy arrays (the reference)."""
    b_n = sets.shape[0]
    if pred.t_min is None:
        return np.zeros(b_n, dtype=bool)
    k = min(k, pred.s.shape[2] - 1)
    hl = 0.5 * st.length
    s, v = np.ascontiguousarray(pred.s[:, :, k]), np.ascontiguousarray(pred.v[:, :, k])  # (B, N) at receipt
    sp = scene_pairs(idx, st)
    rej = rejected_candidates(cp.b_reject, cp.a_max, cp.t_max_slack, k * dt, np.ascontiguousarray(sets), sp.live,
                              sp.zone, sp.target_i, sp.stop_j, s, v, hl, step_tables(idx).v_cap[st.route],
                              pred.t_min, pred.zone_exit_t)
    if previous is not None and (previous & ~sets).any():  # only a set that drops a pair can take one away
        mt = map_tables(idx)
        r = st.route
        rej |= revokes_commitment(cp, s + hl, s - hl, v, mt.own_stop[r], mt.own_target[r], sp.cz, previous,
                                  sets).any(axis=-1)
    return rej


def committed_pairs(idx: SceneIndex, st: SceneState, previous: np.ndarray | None, cp: CAVParams) -> np.ndarray:
    """(N, N) bool: pairs <i, j> of the previous set that CAV i can no longer give up (it cannot stop
    before the shared zone at b_reject any more: `cav.lost_priorities`). A set without them would be
    rejected on receipt, so the planners keep them in every set."""
    n = st.n
    if previous is None or not previous.any():
        return np.zeros((n, n), dtype=bool)
    mt = map_tables(idx)
    r = st.route
    hl = 0.5 * st.length
    return lost_priorities(cp, st.s + hl, st.s - hl, st.v, mt.own_stop[r], mt.own_target[r], scene_pairs(idx, st).cz,
                           previous, np.zeros((n, n), dtype=bool))


def with_committed(sets: np.ndarray, committed: np.ndarray) -> np.ndarray:
    """The sets (..., N, N) with the committed pairs put in (and their reverses taken out)."""
    if not committed.any():
        return sets
    return (sets & ~committed.T) | committed
