"""NC lists, conflicting CAV pairs and the space-time constraints of a predicted priority set."""

from __future__ import annotations

import numpy as np

from coopcli.planning.problem import Constraints
from coopcli.scene.constraints import live_pair_zones
from coopcli.prediction.rollout import Prediction
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState


def conflicting_cavs(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """(N, N) bool: CAVs i != j whose routes conflict in a zone both still have ahead."""
    return live_pair_zones(idx, st).any(axis=-1)


def nc_lists(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """nc[i, j] (N, N) bool: CAV j is on CAV i's NC list (no conflict in any zone both have ahead)."""
    cav = st.valid & st.is_cav
    pair = cav[:, None] & cav[None, :] & ~np.eye(st.n, dtype=bool)
    return pair & ~conflicting_cavs(idx, st)


def constraints_of(idx: SceneIndex, st: SceneState, priority: np.ndarray, pred: Prediction, b: int,
                   t: float) -> Constraints:
    """For every pair <i, j> of `priority` and every zone they share ahead: t_max of i at its target
    line (t + i's predicted exit time of that zone, rollout b) and t_min of j at its stop line: the
    t_min the prediction applied to j there (`Prediction.t_min`, the step engine: exactly what the
    predicted CAV honoured), else t + i's predicted exit time."""
    live = live_pair_zones(idx, st) & priority[..., None]
    ii, jj, kk = np.nonzero(live)
    ri, rj = st.route[ii], st.route[jj]
    z = idx.rp_zone[ri, rj, kk]
    t_exit = t + pred.zone_exit_t[b, ii, z]  # inf when i does not leave within the horizon
    t_min = t_exit if pred.t_min is None else t + pred.t_min[b, jj, z]
    n = len(ii)
    inf = np.full(n, np.inf)
    return Constraints(
        vehicle=np.concatenate([ii, jj]),
        zone=np.concatenate([z, z]),
        partner=np.concatenate([jj, ii]),
        s=np.concatenate([idx.rp_target_a[ri, rj, kk], idx.rp_stop_b[ri, rj, kk]]),
        t_min=np.concatenate([-inf, t_min]),
        t_max=np.concatenate([t_exit, inf]),
    )
