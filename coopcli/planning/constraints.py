"""NC lists, conflicting CAV pairs and the space-time constraints of a predicted priority set."""

from __future__ import annotations

import numpy as np

from coopcli.planning.problem import Constraints
from coopcli.prediction.rollout import Prediction
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState


def live_pair_zones(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """live[i, j, k] (N, N, Kp) bool: CAVs i and j conflict in their k-th shared zone (idx.rp_*)
    and neither has left it (rear past the target line)."""
    cav = st.valid & st.is_cav
    ri, rj = st.route[:, None], st.route[None, :]
    rear = st.s - 0.5 * st.length
    # live[i, j, k]: zone k of the route pair is conflicting and ahead of both rears
    live = idx.rp_valid[ri, rj]
    live = live & (rear[:, None, None] <= idx.rp_target_a[ri, rj]) & (rear[None, :, None] <= idx.rp_target_b[ri, rj])
    pair = cav[:, None] & cav[None, :] & ~np.eye(st.n, dtype=bool)
    return live & pair[..., None]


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
    line and t_min of j at its stop line, both t + i's predicted exit time of that zone (rollout b)."""
    live = live_pair_zones(idx, st) & priority[..., None]
    ii, jj, kk = np.nonzero(live)
    ri, rj = st.route[ii], st.route[jj]
    z = idx.rp_zone[ri, rj, kk]
    t_exit = t + pred.zone_exit_t[b, ii, z]  # inf when i does not leave within the horizon
    n = len(ii)
    inf = np.full(n, np.inf)
    return Constraints(
        vehicle=np.concatenate([ii, jj]),
        zone=np.concatenate([z, z]),
        partner=np.concatenate([jj, ii]),
        s=np.concatenate([idx.rp_target_a[ri, rj, kk], idx.rp_stop_b[ri, rj, kk]]),
        t_min=np.concatenate([-inf, t_exit]),
        t_max=np.concatenate([t_exit, inf]),
    )
