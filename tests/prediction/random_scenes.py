"""Random valid scenes for property tests: vehicles before their first zone (able to stop there
comfortably) or past their last one, safely spaced on shared lanes, random CAV/HDV split, and
random consistent priority sets over conflicting CAV pairs."""

from __future__ import annotations

import numpy as np

from coopcli.map.scenario import ScenarioMap
from coopcli.scene.interactions import build_interactions
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import SceneState, make_state

LENGTH = 4.5  # [m]
B_COMFORT = 2.0  # [m/s^2] initial states can stop before their first stop line at this deceleration


def _fits(idx: SceneIndex, r: np.ndarray, s: np.ndarray, v: np.ndarray, k: int) -> bool:
    """Vehicle k keeps a safe gap (2 m + 1.5 s * follower speed) to every vehicle on a shared path."""
    for i, j in [(k, j) for j in range(k)] + [(j, k) for j in range(k)]:
        on, pos = idx.on_path(r[i], r[j], s[j], LENGTH)
        for d in pos[on] - s[i]:
            if abs(d) < LENGTH + 0.5 or (d >= 0 and d - LENGTH < 2.0 + 1.5 * v[i]):
                return False
    return True


def random_state(m: ScenarioMap, idx: SceneIndex, rng: np.random.Generator, n: int, tries: int = 50) -> SceneState:
    """Up to n vehicles (at least 2): each is placed with up to `tries` attempts, else left out."""
    routes = m.routes
    entry = idx.entry
    for _ in range(20):
        r = np.zeros(n, dtype=np.intp)
        s = np.zeros(n)
        v = np.zeros(n)
        k = 0
        for _ in range(n):
            for _ in range(tries):
                r[k] = rng.integers(0, len(routes))
                v[k] = rng.uniform(0.0, 1.0) * idx.grid_vmax[r[k], 0]
                zs = idx.rz_stop[r[k]][idx.rz_valid[r[k]]]
                zt = idx.rz_target[r[k]][idx.rz_valid[r[k]]]
                first = zs.min() if len(zs) else routes[r[k]].length - 10.0
                last = zt.max() if len(zt) else 0.0
                hi = first - 0.5 * LENGTH - v[k] ** 2 / (2 * B_COMFORT) - 3.0
                if rng.uniform() < 0.8 and hi > 5.0:
                    s[k] = rng.uniform(5.0, hi)
                else:
                    s[k] = rng.uniform(last + LENGTH, min(last + 40.0, routes[r[k]].length - 5.0))
                if _fits(idx, r, s, v, k):
                    k += 1
                    break
        if k < 2:
            continue
        r, s, v = r[:k], s[:k], v[:k]
        is_cav = rng.uniform(size=k) < 0.6
        cand = np.zeros((k, len(routes)), dtype=bool)
        cand[np.arange(k), r] = True
        for i in np.nonzero(~is_cav)[0]:
            # an HDV may take any route of its entry that runs through its position
            for c in np.nonzero(entry == entry[r[i]])[0]:
                if idx.on_path(c, r[i], s[i])[0][0]:  # routes of one entry: one stretch
                    cand[i, c] = True
        st = make_state(r, s, v, len(routes), is_cav=is_cav, candidate_routes=cand, length=LENGTH)
        # HDVs are predicted on their assumed route: keep the spacing valid there too
        inter = build_interactions(idx, st)
        if all(_fits(idx, inter.route, inter.s0, v, i) for i in range(k)):
            return st
    raise RuntimeError("no valid random scene found")


def random_sets(idx: SceneIndex, st: SceneState, rng: np.random.Generator, b: int) -> np.ndarray:
    """(b, N, N): set 0 empty, the others random subsets of conflicting CAV pairs oriented by a
    random permutation (so acyclic and consistent)."""
    inter = build_interactions(idx, st)
    conf = inter.conflicting & st.is_cav[:, None] & st.is_cav[None, :]
    out = np.zeros((b, st.n, st.n), dtype=bool)
    for k in range(1, b):
        rank = rng.permutation(st.n)
        take = np.triu(conf & (rng.uniform(size=conf.shape) < 0.5), 1)
        take = take | take.T
        out[k] = take & (rank[:, None] < rank[None, :])
    return out
