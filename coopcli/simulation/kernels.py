"""Compiled helpers of the simulator's records (numba): poses on the route grids and the 2D
rectangle collision test. The vehicle step itself is `coopcli.scene.step`."""

from __future__ import annotations

import numpy as np
from coopcli.compiled import njit

from coopcli.geometry.rectangles import separated

_separated = njit(cache=True, inline="always")(separated)


def _collide(x, y, c, sn, length, width, valid, group):
    """(P, 2) pairs i < j (row-major order) whose rectangles overlap (bounding-circle prefilter,
    then the separating axis test `coopcli.geometry.rectangles.separated`); c, sn = cos, sin
    of the headings; group (N,) int ascending: only slots of one group (run) can collide."""
    n = x.shape[0]
    out = np.empty((n * (n - 1) // 2, 2), dtype=np.intp)
    k = 0
    for a in range(n):
        if not valid[a]:
            continue
        ra = 0.5 * np.hypot(length[a], width[a])
        hla, hwa = 0.5 * length[a], 0.5 * width[a]
        for b in range(a + 1, n):
            if group[b] != group[a]:
                break
            if not valid[b]:
                continue
            rb = 0.5 * np.hypot(length[b], width[b])
            dx = x[b] - x[a]
            dy = y[b] - y[a]
            if dx * dx + dy * dy > (ra + rb) ** 2:
                continue
            hlb, hwb = 0.5 * length[b], 0.5 * width[b]
            if not _separated(dx, dy, c[a], sn[a], c[b], sn[b], hla, hwa, hlb, hwb):
                out[k, 0], out[k, 1] = a, b
                k += 1
    return out[:k]


def _pose(grid_x, grid_y, grid_h, length, ds, route, s):
    """x, y, heading (N,) by linear interpolation on the route grids (as SceneIndex.pose_xyh) and
    beyond (N,) [m] past the route's end (the caller continues those straight)."""
    n = s.shape[0]
    m = grid_x.shape[1]
    x = np.empty(n)
    y = np.empty(n)
    h = np.empty(n)
    beyond = np.empty(n)
    for k in range(n):
        r = route[k]
        s_in = min(s[k], length[r])
        g = min(max(s_in / ds, 0.0), m - 1.000001)
        i0 = int(g)
        f = g - i0
        x0, y0, h0 = grid_x[r, i0], grid_y[r, i0], grid_h[r, i0]
        x[k] = x0 + (grid_x[r, i0 + 1] - x0) * f
        y[k] = y0 + (grid_y[r, i0 + 1] - y0) * f
        h[k] = h0 + (grid_h[r, i0 + 1] - h0) * f
        beyond[k] = s[k] - s_in
    return x, y, h, beyond


collide = njit(cache=True)(_collide)
pose = njit(cache=True)(_pose)
