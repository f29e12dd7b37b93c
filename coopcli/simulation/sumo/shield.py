"""A geometric safety shield for the CAVs in SUMO: never drive into another vehicle's footprint.

SUMO's HDVs do not stop where coop's HDV model stops: a left turner waits inside the junction at
SUMO's internal waiting position, a queue can stand across a diverge. coop's conflict-zone logic
does not see such a footprint when it lies outside the zone lines, and SUMO's own junction logic
(the gridlock fallback) misses it where netconvert's net has no foe relation between the two
internal lanes (measured: main-road, seed 0 at 40 % CAVs). The shield caps each CAV's speed so it
can still stop `MARGIN` before the first point of its path where its rectangle (widened by `PAD`) would overlap the
current rectangle of any other vehicle: v <= sqrt(2 b_max (d - MARGIN)), and never brakes harder
than `emergency` (the CAV's emergency deceleration in SUMO), so the command stays physical.
"""

from __future__ import annotations

import numpy as np
from coopcli.compiled import njit

from coopcli.geometry.rectangles import separated

_separated = njit(cache=True, inline="always")(separated)

SAMPLE_DS = 0.5  # [m] spacing of the CAV's future centre positions that are tested
MARGIN = 1.0  # [m] the CAV stops this far before the first overlap
LOOK_EXTRA = 4.0  # [m] looked ahead beyond the stopping distance at b_max
PAD = 0.5  # [m] on each side of the tested rectangle: SUMO's lanes lie up to a few tenths off coop's route


def overlap(ax, ay, ah, al, aw, bx, by, bh, bl, bw) -> np.ndarray:
    """hit[m, n]: rectangle m of A (centre ax, ay [m], heading ah [rad], length al, width aw: (M,))
    overlaps rectangle n of B (N,) (THE separating-axis test, `geometry.rectangles.separated`)."""
    return ~separated(bx[None, :] - ax[:, None], by[None, :] - ay[:, None], np.cos(ah)[:, None], np.sin(ah)[:, None],
                      np.cos(bh)[None, :], np.sin(bh)[None, :], 0.5 * al[:, None], 0.5 * aw[:, None],
                      0.5 * bl[None, :], 0.5 * bw[None, :])


def _first_blocked(px, py, ph, el, ew, xc, yc, hc, lc, wc, other, n_look):
    """first[e]: index of the first sample k < n_look[e] where CAV e's rectangle (px, py, ph (E, K),
    el, ew (E,)) overlaps a vehicle c with other[e, c] (xc ... wc (C,)); -1 when none does."""
    e_n, k_n = px.shape
    first = np.full(e_n, -1, dtype=np.int64)
    for e in range(e_n):
        for k in range(min(k_n, n_look[e])):
            ca, sa = np.cos(ph[e, k]), np.sin(ph[e, k])
            for c in range(xc.shape[0]):
                if not other[e, c]:
                    continue
                if not _separated(xc[c] - px[e, k], yc[c] - py[e, k], ca, sa, np.cos(hc[c]), np.sin(hc[c]),
                                  0.5 * el[e], 0.5 * ew[e], 0.5 * lc[c], 0.5 * wc[c]):
                    first[e] = k
                    break
            if first[e] >= 0:
                break
    return first


_first_blocked = njit(cache=True)(_first_blocked)  # numba is a dependency


def shield_speed(idx, route: np.ndarray, s: np.ndarray, v: np.ndarray, x: np.ndarray, y: np.ndarray,
                 h: np.ndarray, length: np.ndarray, width: np.ndarray, valid: np.ndarray, cav: np.ndarray,
                 b_max: float, emergency: float, dt: float) -> np.ndarray:
    """(N,) [m/s] speed cap of every vehicle (inf for non-CAVs and where nothing is in the way).

    route, s (N,): coop route and centre arc length [m]; x, y, h (N,): current centre pose in the map
    frame [m, rad] (SUMO's); length, width (N,) [m]; valid, cav (N,) bool; b_max, emergency [m/s^2]."""
    n = len(s)
    cap = np.full(n, np.inf)
    ego = np.nonzero(cav & valid)[0]
    if not len(ego) or valid.sum() < 2:
        return cap
    look = v[ego] ** 2 / (2.0 * b_max) + MARGIN + LOOK_EXTRA  # (E,) [m]
    # near[e, j]: j's centre within reach of CAV e's tested rectangles (bounding circles; saves the SAT)
    reach = look[:, None] + 0.5 * (np.hypot(length, width)[ego, None] + np.hypot(length, width)[None, :]) + 2 * PAD
    near = valid[None, :] & (np.arange(n)[None, :] != ego[:, None]) & (np.hypot(x[None, :] - x[ego, None],
                                                                                y[None, :] - y[ego, None]) <= reach)
    cols = np.nonzero(near.any(axis=0))[0]
    if not len(cols):
        return cap
    d = np.arange(1, int(np.ceil(look.max() / SAMPLE_DS)) + 1) * SAMPLE_DS  # (K,) [m] ahead of the centre
    px, py, ph = idx.pose_xyh(route[ego][:, None], s[ego][:, None] + d[None, :])  # (E, K)
    xc, yc, hc, lc, wc = x[cols], y[cols], h[cols], length[cols], width[cols]
    # now[e, c]: CAV e touches it at its present pose already (not "ahead": a collision SUMO resolves)
    now = overlap(x[ego], y[ego], h[ego], length[ego], width[ego], xc, yc, hc, lc, wc)
    other = near[:, cols] & ~now  # (E, C)
    # first[e]: the first sample where CAV e at s + d[k] (padded) overlaps a vehicle where it stands now
    n_look = np.searchsorted(d, look, side="right").astype(np.int64)
    first = _first_blocked(px, py, ph, length[ego] + 2 * PAD, width[ego] + 2 * PAD, xc, yc, hc, lc, wc, other, n_look)
    has = first >= 0
    free = d[np.maximum(first, 0)] - SAMPLE_DS  # [m] the CAV's centre can advance this far
    c = np.maximum(np.sqrt(2.0 * b_max * np.maximum(free - MARGIN, 0.0)), np.maximum(v[ego] - emergency * dt, 0.0))
    cap[ego[has]] = c[has]
    return cap
