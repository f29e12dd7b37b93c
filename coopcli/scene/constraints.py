"""Which CAV pairs a priority set constrains where: the rows of space-time constraints, one place
for the planners' derivation (`planning.constraints.constraints_of`) and the predictor that applies
them (`prediction.exact`)."""

from __future__ import annotations

import numpy as np

from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState


def live_pair_zones(idx: SceneIndex, st: SceneState) -> np.ndarray:
    """live[i, j, k] (N, N, Kp) bool, read-only: CAVs i and j conflict in their k-th shared zone
    (idx.rp_*) and neither has left it (rear past the target line).

    A planner cycle asks for it many times on one scene (NC lists, committed pairs, every prediction
    and its constraints): remembered for the last few scenes, keyed on the map's identity and the
    values of the state's arrays it reads (so a state changed in place is a new key)."""
    key = (st.route.dtype.char, st.s.dtype.char, st.length.dtype.char, st.valid.dtype.char, st.is_cav.dtype.char,
           st.route.tobytes(), st.s.tobytes(), st.length.tobytes(), st.valid.tobytes(), st.is_cav.tobytes())
    hit = _LIVE.get(key)
    if hit is None or hit[0] is not idx:
        if len(_LIVE) >= LIVE_CACHE:
            _LIVE.pop(next(iter(_LIVE)))
        hit = (idx, _live_pair_zones(idx, st))
        hit[1].flags.writeable = False
        _LIVE[key] = hit
    return hit[1]


LIVE_CACHE = 8  # scenes remembered (oldest dropped first)
_LIVE: dict[tuple, tuple[SceneIndex, np.ndarray]] = {}


def _live_pair_zones(idx: SceneIndex, st: SceneState) -> np.ndarray:
    cav = st.valid & st.is_cav
    ri, rj = st.route[:, None], st.route[None, :]
    rear = st.s - 0.5 * st.length
    # live[i, j, k]: zone k of the route pair is conflicting and ahead of both rears
    live = idx.rp_valid[ri, rj]
    live = live & (rear[:, None, None] <= idx.rp_target_a[ri, rj]) & (rear[None, :, None] <= idx.rp_target_b[ri, rj])
    pair = cav[:, None] & cav[None, :] & ~np.eye(st.n, dtype=bool)
    return live & pair[..., None]


def pair_rows(idx: SceneIndex, st: SceneState, sets: np.ndarray) -> tuple[np.ndarray, ...]:
    """Every (set b, pair <i, j> of it, zone k they share ahead) as index arrays b, i, j, k, z (zone
    index) of one length; sets (B, N, N) bool."""
    live = live_pair_zones(idx, st)
    bb, ii, jj, kk = np.nonzero(sets[..., None] & live[None])
    z = idx.rp_zone[st.route[ii], st.route[jj], kk]
    return bb, ii, jj, kk, z


def t_min_of_exits(b: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray, exit_t: np.ndarray,
                   n_sets: int, n: int, n_z: int) -> np.ndarray:
    """(B, N, Z) [s] the t_min each yielding CAV j gets per zone: the latest predicted exit time
    exit_t[b, i, z] (B, N, Z) of its prioritized partners (-inf: none; a partner not leaving within
    the horizon sets none, as the CAVs ignore an unbounded t_min row)."""
    tm = np.full((n_sets, n, n_z), -np.inf)
    e = exit_t[b, i, z]
    fin = np.isfinite(e)
    if fin.any():  # (ufunc.at costs more than the rest, even with no rows)
        np.maximum.at(tm, (b[fin], j[fin], z[fin]), e[fin])
    return tm
