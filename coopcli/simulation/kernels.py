"""Compiled helpers of the simulator's records (numba): poses on the route grids, the 2D
rectangle collision test and the events of a step. The vehicle step itself is `coopcli.scene.step`."""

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


def _events(s_old, s, valid_old, hl, i_stop, i_target, pass_of, s_entry, s_end, t, dt):
    """The events of one step of the slots (N,) from s_old to s [m] (centres; valid_old: in the
    scene before it; hl (N,) half lengths; s_entry, s_end (N,) [m] the slot route's scene entry and
    trip end): enter (K, 2) slot, zone whose stop line the front crossed, at t_enter (K,) [s];
    leave (L, 2) and t_exit (L,) the rear over a target line; entered (E,) the slots that crossed
    s_entry; ended (M,) and t_end (M,) those that crossed s_end. Zones with pass_of (N, Z) < 0 are
    not on the slot's trip. Times interpolate linearly within the step [t, t + dt]."""
    n, n_z = i_stop.shape
    enter = np.empty((n * n_z, 2), dtype=np.intp)
    leave = np.empty((n * n_z, 2), dtype=np.intp)
    t_enter = np.empty(n * n_z)
    t_exit = np.empty(n * n_z)
    entered = np.empty(n, dtype=np.intp)
    ended = np.empty(n, dtype=np.intp)
    t_end = np.empty(n)
    k_in = k_out = k_e = k_d = 0
    for i in range(n):
        if not valid_old[i]:
            continue
        f0, f1, r0, r1 = s_old[i] + hl[i], s[i] + hl[i], s_old[i] - hl[i], s[i] - hl[i]
        for z in range(n_z):
            if pass_of[i, z] < 0:
                continue
            if f0 < i_stop[i, z] and f1 >= i_stop[i, z]:
                enter[k_in, 0], enter[k_in, 1] = i, z
                t_enter[k_in] = t + dt * (i_stop[i, z] - f0) / _max_first(f1 - f0, 1e-9)
                k_in += 1
            if r0 <= i_target[i, z] and r1 > i_target[i, z]:
                leave[k_out, 0], leave[k_out, 1] = i, z
                t_exit[k_out] = t + dt * (i_target[i, z] - r0) / _max_first(r1 - r0, 1e-9)
                k_out += 1
        if s_old[i] < s_entry[i] and s[i] >= s_entry[i]:
            entered[k_e] = i
            k_e += 1
        if s_old[i] < s_end[i] and s[i] >= s_end[i]:
            ended[k_d] = i
            t_end[k_d] = t + dt * (s_end[i] - s_old[i]) / _max_first(s[i] - s_old[i], 1e-9)
            k_d += 1
    return enter[:k_in], t_enter[:k_in], leave[:k_out], t_exit[:k_out], entered[:k_e], ended[:k_d], t_end[:k_d]


def events_numpy(s_old, s, valid_old, hl, i_stop, i_target, pass_of, s_entry, s_end, t, dt):
    """`events` in numpy (the reference)."""
    f0, f1, r0, r1 = s_old + hl, s + hl, s_old - hl, s - hl
    on = valid_old[:, None] & (pass_of >= 0)
    enter = np.argwhere(on & (f0[:, None] < i_stop) & (f1[:, None] >= i_stop))
    leave = np.argwhere(on & (r0[:, None] <= i_target) & (r1[:, None] > i_target))
    i, z = enter.T
    t_enter = t + dt * (i_stop[i, z] - f0[i]) / np.maximum(f1[i] - f0[i], 1e-9)
    i, z = leave.T
    t_exit = t + dt * (i_target[i, z] - r0[i]) / np.maximum(r1[i] - r0[i], 1e-9)
    entered = np.nonzero(valid_old & (s_old < s_entry) & (s >= s_entry))[0]
    ended = np.nonzero(valid_old & (s_old < s_end) & (s >= s_end))[0]
    t_end = t + dt * (s_end[ended] - s_old[ended]) / np.maximum(s[ended] - s_old[ended], 1e-9)
    return enter, t_enter, leave, t_exit, entered, ended, t_end


@njit(cache=True, inline="always")
def _max_first(a, b):
    """Python's max(a, b): a unless b > a."""
    return b if b > a else a


collide = njit(cache=True)(_collide)
events = njit(cache=True)(_events)
pose = njit(cache=True)(_pose)
