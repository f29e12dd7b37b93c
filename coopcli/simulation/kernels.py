"""Compiled per-step kernels of the simulator (numba): the drivers' decisions and the collision test.

For N = 10 vehicles and a handful of zones the (N, N, Z) decision tables of a step are a few
hundred elements: as numpy expressions each step costs ~100 array operations of ~1-2 us each,
compiled loops cost a few microseconds. `decide` computes exactly what `decide_numpy` computes
(same operations in the same order; tests compare both element by element); `decide_numpy` is the
readable reference and the fallback when numba is missing. Trigonometric functions are evaluated
by numpy outside the kernels so both paths see identical inputs.
"""

from __future__ import annotations

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; keep the simulator usable without it
    njit = None

BIG = 1e9  # [m] "no obstacle" in masked minima
V_STAND = 0.1  # [m/s] a vehicle slower than this is standing (deadlock breaker)
# A vehicle that braked hard for a zone can come to stand with its front a little past the stop
# line; it has not entered the zone and must not start into it while another vehicle is in it
# (before this, both of two vehicles just past their lines counted as inside and went: openDD rdb5).
ENTRY_SLACK = 1.0  # [m] a standing front at most this far past a stop line is at the zone's entry


def _earliest(d: float, v: float, a: float, v_cap: float) -> float:
    """Scalar `coopcli.simulation.cav.earliest_arrival` (same operations)."""
    d = max(d, 0.0)
    v_cap = max(v_cap, v)
    d_acc = (v_cap * v_cap - v * v) / (2.0 * a)
    if d <= d_acc:
        return (np.sqrt(v * v + 2.0 * a * d) - v) / a
    return (v_cap - v) / a + (d - d_acc) / max(v_cap, 1e-6)


def _decide(s, v, hl, length, pf, cav, vcap, p_reach, p_tc, p_tf, v_judge, a_reach_cav, a_max_cav, t,
            conflict, j_prio, j_stop, j_target, i_stop, i_target, i_hold, l_valid, l_lo, l_hi, l_off,
            nc, priority, t_min, release, yields_prev):
    """d_halt (N,) [m] distance of the front to the nearest line it must halt at (BIG: none),
    d_lead (N,) [m] bumper gap to the leader (BIG: none), jl (N,) leader index (0 when none),
    stuck (N,): every reason for i to halt is a waiting vehicle (standing, v < V_STAND, or
    yielding itself at the previous step: yields_prev) it yields to by
    right of way (no occupied zone, no t_min, no moving vehicle): i is part of a possible
    deadlock. release (N,): the deadlock breaker picked i: it yields to no waiting vehicle, and
    every other vehicle in conflict with it yields to it.
    yields (N,): i halts for a vehicle it yields to by right of way (not released).
    v_judge (N,) [m/s]: the speed at which human drivers judge j to approach (`hdv.judged_speed`);
    p_tc (N,) [s]: each driver's critical gap now (`hdv.critical_gap_now`)."""
    n = s.shape[0]
    n_z = i_stop.shape[1]
    front = s + hl
    rear = s - hl
    d_lead = np.empty(n)
    jl = np.zeros(n, dtype=np.intp)
    for i in range(n):
        best = BIG
        bj = 0
        first = True
        for j in range(n):
            g = BIG
            if l_valid[i, j] and (l_lo[i, j] - hl[j] <= s[j]) and (s[j] <= l_hi[i, j] + hl[j]):
                pos = s[j] + l_off[i, j]
                if pos > s[i]:
                    g = pos - s[i] - hl[i] - hl[j]
            if first or g < best:
                best = g
                bj = j
                first = False
        d_lead[i] = best
        jl[i] = bj
    # per (j, z): distance to the stop line, not past the target line, inside
    d_stop_j = np.empty((n, n_z))
    np_j = np.empty((n, n_z), dtype=np.bool_)
    inside_j = np.empty((n, n_z), dtype=np.bool_)
    t_arr_j = np.empty((n, n_z))
    any_cav = False
    for j in range(n):
        any_cav = any_cav or cav[j]
    for j in range(n):
        for z in range(n_z):
            d = j_stop[j, z] - front[j]
            d_stop_j[j, z] = d
            np_j[j, z] = rear[j] <= j_target[j, z]
            inside_j[j, z] = (d <= 0) and np_j[j, z]
            if any_cav:
                t_arr_j[j, z] = _earliest(d, v[j], a_reach_cav, vcap[j])
    d_halt = np.empty(n)
    stuck = np.zeros(n, dtype=np.bool_)
    yields = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        has_lead = d_lead[i] < 0.5 * BIG
        rear_lead = front[i] + d_lead[i]
        vmin_i = BIG
        dl_stand = False
        dl_other = False
        for z in range(n_z):
            d_stop_i = i_stop[i, z] - front[i]
            before = d_stop_i > 0
            fu = has_lead and (rear_lead <= i_target[i, z]) and (rear_lead >= i_stop[i, z] - length[i])
            t_need = p_tf[i] if fu else p_tc[i]
            t_reach = (np.sqrt(v[i] * v[i] + 2 * p_reach[i] * max(d_stop_i, 0.0)) - v[i]) / p_reach[i]
            tt = t_reach + t_need
            stop = False
            if before:
                for j in range(n):
                    ex = nc[i, j]
                    conf = conflict[i, j, z] and not ex
                    if not (conf and np_j[j, z]):
                        continue  # not open
                    if inside_j[j, z]:
                        stop = True
                        dl_other = True
                        continue
                    if release[j] and not release[i]:
                        stop = True  # everyone in conflict with the breaker's pick waits for it (no gap)
                        dl_other = True
                        continue
                    rule = (j_prio[i, j, z] and not (priority[i, j] or ex)) or (conf and priority[j, i])
                    if not rule:
                        continue
                    if cav[i]:
                        acc = t_arr_j[j, z] >= tt
                    else:
                        acc = (max(d_stop_j[j, z], 0.0) * pf[i]) >= tt * v_judge[j]
                    if not acc:
                        if v[j] < V_STAND or yields_prev[j]:
                            if release[i]:
                                continue  # deadlock breaker: i goes, waiting vehicles wait
                            dl_stand = True
                        else:
                            dl_other = True
                        stop = True
                        yields[i] = True
                if any_cav and t + _earliest(d_stop_i, v[i], a_max_cav, vcap[i]) < t_min[i, z]:
                    stop = True
                    dl_other = True
            elif v[i] < V_STAND and d_stop_i >= -ENTRY_SLACK and rear[i] <= i_target[i, z]:
                # standing at the entry: wait for a vehicle in the zone that moves or is further in
                for j in range(n):
                    if conflict[i, j, z] and not nc[i, j] and inside_j[j, z] and (
                            v[j] >= V_STAND or d_stop_j[j, z] < d_stop_i):
                        stop = True
                        dl_other = True
            if stop:
                d_hold = i_hold[i, z] - front[i]
                d_line = d_hold if d_hold > 0 else d_stop_i
                if d_line < vmin_i:
                    vmin_i = d_line
        d_halt[i] = vmin_i
        stuck[i] = dl_stand and not dl_other
    return d_halt, d_lead, jl, stuck, yields


def _collide(x, y, c, sn, length, width, valid):
    """(P, 2) pairs i < j (row-major order) whose rectangles overlap (bounding-circle prefilter,
    then the separating axis theorem of `coopcli.geometry.rectangles.overlap`); c, sn = cos, sin
    of the headings."""
    n = x.shape[0]
    out = np.empty((n * (n - 1) // 2, 2), dtype=np.intp)
    k = 0
    for a in range(n):
        if not valid[a]:
            continue
        ra = 0.5 * np.hypot(length[a], width[a])
        hla, hwa = 0.5 * length[a], 0.5 * width[a]
        for b in range(a + 1, n):
            if not valid[b]:
                continue
            rb = 0.5 * np.hypot(length[b], width[b])
            dx = x[b] - x[a]
            dy = y[b] - y[a]
            if dx * dx + dy * dy > (ra + rb) ** 2:
                continue
            hlb, hwb = 0.5 * length[b], 0.5 * width[b]
            ca, sa, cb, sb = c[a], sn[a], c[b], sn[b]
            cab = abs(ca * cb + sa * sb)
            sab = abs(sa * cb - ca * sb)
            sep = abs(dx * ca + dy * sa) > hla + hlb * cab + hwb * sab
            sep = sep or abs(-dx * sa + dy * ca) > hwa + hlb * sab + hwb * cab
            sep = sep or abs(dx * cb + dy * sb) > hlb + hla * cab + hwa * sab
            sep = sep or abs(-dx * sb + dy * cb) > hwb + hla * sab + hwa * cab
            if not sep:
                out[k, 0], out[k, 1] = a, b
                k += 1
    return out[:k]


def _advance(step, s, v, a, t_slow, valid, hl, cav, v0, d_halt, d_lead, has_lead, v_lead, pf, p_s0, p_margin,
             p_a, p_b, p_T, p_bmax, a_buf, lag, jerk_max, b_max_cav, a_max_cav, dt, slow_speed,
             i_stop, i_target, pass_of, s_entry_r, s_exit_r):
    """One step of accelerations (IDM toward the nearer of halt line and leader, HDV reaction lag,
    CAV jerk limit) and ballistic integration, as `coopcli.simulation.simulate` did it in numpy.
    Writes a_buf[step % n_buf]. Returns a, s_new, v_new, t_slow (N,), and the events of the step:
    ent, ext (N, Z) (front over a stop line, rear over a target line), entered, ended (N,)
    (over the scene entry / exit border)."""
    n = s.shape[0]
    n_z = i_stop.shape[1]
    n_buf = a_buf.shape[0]
    a_out = np.empty(n)
    s_new = np.empty(n)
    v_new = np.empty(n)
    ts = np.empty(n)
    ent = np.zeros((n, n_z), dtype=np.bool_)
    ext = np.zeros((n, n_z), dtype=np.bool_)
    entered = np.zeros(n, dtype=np.bool_)
    ended = np.zeros(n, dtype=np.bool_)
    row = step % n_buf
    da = jerk_max * dt
    for i in range(n):
        g_line = d_halt[i] + (p_s0[i] - p_margin[i])
        g_lead = d_lead[i] * pf[i]
        use_line = g_line < g_lead
        gap = g_line if use_line else g_lead
        vl = 0.0 if (use_line or not has_lead[i]) else v_lead[i]
        vi = v[i]
        r = vi / max(v0[i], 0.1)
        r *= r
        s_star = max(vi * (p_T[i] + (vi - vl) / (2.0 * np.sqrt(p_a[i] * p_b[i]))), 0.0) + p_s0[i]
        q = s_star / max(gap, 0.01)
        a_cmd = max(p_a[i] * (1.0 - r * r - q * q), -p_bmax[i])
        a_buf[row, i] = a_cmd
    for i in range(n):
        if cav[i]:
            lo, hi = a[i] - da, a[i] + da
            x = min(max(a_buf[row, i], lo), hi)
            ai = min(max(x, -b_max_cav), a_max_cav)
        else:
            ai = a_buf[(step - lag[i]) % n_buf, i]
        ai = ai * (1.0 if valid[i] else 0.0)
        a_out[i] = ai
        vn = v[i] + ai * dt
        tau = v[i] / max(-ai, 1e-9) if vn < 0 else dt
        vn = max(vn, 0.0)
        sn = s[i] + 0.5 * (v[i] + vn) * tau
        s_new[i] = sn
        v_new[i] = vn
        ts[i] = t_slow[i] + dt if vn < slow_speed else 0.0
        if valid[i]:
            f0, f1 = s[i] + hl[i], sn + hl[i]
            r0, r1 = s[i] - hl[i], sn - hl[i]
            for z in range(n_z):
                if pass_of[i, z] >= 0:
                    ent[i, z] = (f0 < i_stop[i, z]) and (f1 >= i_stop[i, z])
                    ext[i, z] = (r0 <= i_target[i, z]) and (r1 > i_target[i, z])
            entered[i] = (s[i] < s_entry_r[i]) and (sn >= s_entry_r[i])
            ended[i] = (s[i] < s_exit_r[i]) and (sn >= s_exit_r[i])
    return a_out, s_new, v_new, ts, ent, ext, entered, ended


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


if njit is not None:
    _earliest = njit(cache=True, inline="always")(_earliest)
    decide = njit(cache=True)(_decide)
    collide = njit(cache=True)(_collide)
    advance = njit(cache=True)(_advance)
    pose = njit(cache=True)(_pose)
else:  # pragma: no cover
    decide = _decide
    collide = _collide
    advance = _advance
    pose = _pose


def decide_numpy(s, v, hl, length, pf, cav, vcap, p_reach, p_tc, p_tf, v_judge, a_reach_cav, a_max_cav, t,
                 conflict, j_prio, j_stop, j_target, i_stop, i_target, i_hold, l_valid, l_lo, l_hi, l_off,
                 nc, priority, t_min, release, yields_prev):
    """The reference of `decide` as dense (N, N, Z) numpy tables (the simulator's former step)."""
    from coopcli.simulation.cav import earliest_arrival

    n = len(s)
    ar = np.arange(n)
    front, rear = s + hl, s - hl
    # leaders on the true routes: gap_m[i, j] bumper gap to j ahead of i on i's path
    sj = s[None, :]
    on = l_valid & (l_lo - hl[None, :] <= sj) & (sj <= l_hi + hl[None, :])
    pos = sj + l_off
    on &= pos > s[:, None]
    gap_m = np.where(on, pos - s[:, None] - hl[:, None] - hl[None, :], BIG)
    jl = gap_m.argmin(axis=1)
    d_lead = gap_m[ar, jl]
    has_lead = d_lead < 0.5 * BIG
    d_stop_i = i_stop - front[:, None]  # (N, Z)
    before_i = d_stop_i > 0
    d_stop_j = j_stop - front[:, None]  # (N_j, Z)
    np_j = rear[:, None] <= j_target
    inside_j = (d_stop_j <= 0) & np_j
    conf = conflict & ~nc[..., None]  # CAVs on the NC list are ignored
    open_ = conf & before_i[:, None, :] & np_j[None]
    rule = j_prio & ~(priority | nc)[..., None]
    rule |= conf & priority.T[..., None]  # <j, i> in the set: i yields to j
    ask = open_ & rule & ~inside_j[None]
    # gap acceptance: j arrives no sooner than i reaches its line plus t_c (t_f behind a leader in the zone)
    rear_lead = front + d_lead
    fu = has_lead[:, None] & (rear_lead[:, None] <= i_target) & (rear_lead[:, None] >= i_stop - length[:, None])
    t_need = np.where(fu, p_tf[:, None], p_tc[:, None])
    t_reach = (np.sqrt(v[:, None] ** 2 + 2 * p_reach[:, None] * np.maximum(d_stop_i, 0.0)) - v[:, None]) / p_reach[:, None]
    rhs = (t_reach + t_need)[:, None, :] * v_judge[None, :, None]
    accept = (np.maximum(d_stop_j, 0.0)[None] * pf[:, None, None]) >= rhs
    if cav.any():
        # CAVs assume a prioritized vehicle may accelerate at a_reach from now (a standing one too)
        t_arr_j = earliest_arrival(d_stop_j, v[:, None], a_reach_cav, vcap[:, None])
        accept_cav = t_arr_j[None] >= (t_reach + t_need)[:, None, :]
        accept = np.where(cav[:, None, None], accept_cav, accept)
    pick = (release[None, :] & ~release[:, None])[..., None]  # everyone waits for the breaker's pick (no gap)
    standing = ((v < V_STAND) | yields_prev)[None, :, None]  # waiting: standing or yielding itself
    refuse = ask & ~pick & ~accept & ~(release[:, None, None] & standing)  # the pick ignores waiting ones
    stop_in = np.any(open_ & (inside_j[None] | pick), axis=1)  # (N, Z)
    # standing at the entry (front at most ENTRY_SLACK past the stop line): wait for a vehicle in the
    # zone that moves or is further in
    edge = ~before_i & (v < V_STAND)[:, None] & (d_stop_i >= -ENTRY_SLACK) & (rear[:, None] <= i_target)
    deeper = (v >= V_STAND)[None, :, None] | (d_stop_j[None] < d_stop_i[:, None, :])  # [i, j, z]
    stop_in |= np.any(conf & edge[:, None, :] & inside_j[None] & deeper, axis=1)
    stop_stand = np.any(refuse & standing, axis=1)
    stop_move = np.any(refuse & ~standing, axis=1)
    stop_z = stop_in | stop_stand | stop_move
    # t_min constraints: a halt line while the earliest possible arrival is before t_min
    stop_t = np.zeros_like(stop_z)
    if cav.any():
        t_arr = earliest_arrival(d_stop_i, v[:, None], a_max_cav, vcap[:, None])
        stop_t = before_i & (t + t_arr < t_min)
        stop_z |= stop_t
    stuck = stop_stand.any(axis=1) & ~(stop_in | stop_move | stop_t).any(axis=1)
    yields = (stop_stand | stop_move).any(axis=1)
    d_hold = i_hold - front[:, None]
    d_line = np.where(d_hold > 0, d_hold, d_stop_i)
    d_halt = np.where(stop_z, d_line, BIG).min(axis=1)
    return d_halt, d_lead, jl, stuck, yields


def advance_numpy(step, s, v, a, t_slow, valid, hl, cav, v0, d_halt, d_lead, has_lead, v_lead, pf, p_s0, p_margin,
                  p_a, p_b, p_T, p_bmax, a_buf, lag, jerk_max, b_max_cav, a_max_cav, dt, slow_speed,
                  i_stop, i_target, pass_of, s_entry_r, s_exit_r):
    """The reference of `advance` as numpy array expressions (the simulator's former step)."""
    from coopcli.simulation.hdv import idm

    n_buf = a_buf.shape[0]
    ar = np.arange(len(s))
    g_line = d_halt + (p_s0 - p_margin)
    g_lead = d_lead * pf
    use_line = g_line < g_lead
    gap = np.where(use_line, g_line, g_lead)
    vl = np.where(use_line | ~has_lead, 0.0, v_lead)
    a_cmd = idm(v, v0, gap, vl, p_a, p_b, p_T, p_s0, p_bmax)
    a_buf[step % n_buf] = a_cmd
    a_hdv = a_buf[(step - lag) % n_buf, ar]
    da = jerk_max * dt
    a_cav = np.clip(np.clip(a_cmd, a - da, a + da), -b_max_cav, a_max_cav)
    a = np.where(cav, a_cav, a_hdv) * valid
    v_new = v + a * dt
    halting = v_new < 0
    tau = np.where(halting, v / np.maximum(-a, 1e-9), dt)
    v_new = np.maximum(v_new, 0.0)
    s_new = s + 0.5 * (v + v_new) * tau
    t_slow = np.where(v_new < slow_speed, t_slow + dt, 0.0)
    front, rear = s + hl, s - hl
    f_new, r_new = s_new + hl, s_new - hl
    ent = valid[:, None] & (front[:, None] < i_stop) & (f_new[:, None] >= i_stop) & (pass_of >= 0)
    ext = valid[:, None] & (rear[:, None] <= i_target) & (r_new[:, None] > i_target) & (pass_of >= 0)
    entered = valid & (s < s_entry_r) & (s_new >= s_entry_r)
    ended = valid & (s < s_exit_r) & (s_new >= s_exit_r)
    return a, s_new, v_new, t_slow, ent, ext, entered, ended
