"""The numpy reference of `coopcli.scene.step.step`: the same step of B worlds as dense
(B, N, N, Z) decision tables (tests compare both element by element; `simulate_run(reference=True)`
and `predict(engine="numpy")` use it). The scalar formulas are the same functions the kernel
compiles (IDM, the gap rule, the earliest arrival as a ufunc)."""

from __future__ import annotations

import numpy as np

from coopcli.models.gap_acceptance import reach_time, rule_accepts
from coopcli.models.idm import idm_acceleration
from coopcli.scene.cav import earliest_arrival
from coopcli.scene.index import on_shared
from coopcli.scene.kinematics import ballistic, can_stop
from coopcli.scene.perception import StepTables
from coopcli.scene.step import BIG, ENTRY_SLACK, V_STAND, Maneuver, StepConsts, VehicleParams, World


def refresh_numpy(tb: StepTables, vp: VehicleParams, w: World, b: int, lo: int = 0, hi: int | None = None) -> None:
    """`step.refresh_regions` in numpy (slots lo..hi-1: `step.refresh_slots`)."""
    sl = slice(lo, hi)
    bp = tb.bp[vp.route[sl]]  # (N, M)
    s = w.s[b, sl]
    k = np.sum(bp < s[:, None], axis=1)
    padded = np.concatenate([bp, np.full((len(s), 1), np.inf)], axis=1)
    at = padded[np.arange(len(s)), k] == s
    w.region[b, sl] = 2 * k + at


def step_numpy(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, mrow: np.ndarray,
               pf: np.ndarray, t: float, k: int) -> None:
    """`step.step` as array expressions over all B worlds at once (in place)."""
    b_n, n = w.s.shape
    ar = np.arange(n)
    route, hl, cav = vp.route, vp.hl, vp.cav
    s, v, valid = w.s, w.v, w.valid
    priority, nc, t_min = man.priority[mrow], man.nc[mrow], man.t_min[mrow]  # (B, N, N), (B, N, Z)
    release, yields_prev = w.release, w.yields
    front, rear = s + hl, s - hl
    same_run = vp.group[:, None] == vp.group[None, :]  # slots of independent runs never meet (`world.batched_params`)
    pair = valid[:, :, None] & valid[:, None, :] & (~np.eye(n, dtype=bool) & same_run)[None]  # (B, N, N)
    # leaders: gap_m[b, i, j] bumper gap to j ahead of i on i's path
    ri, rj = route[:, None], route[None, :]
    on, pos = on_shared(tb.sh_valid[ri, rj], tb.sh_lo[ri, rj], tb.sh_hi[ri, rj], tb.sh_off[ri, rj], s[:, None, :],
                        hl[None, :])  # (B, N, N, S): per stretch of j's route on i's path
    on &= pair[..., None] & (pos > s[:, :, None, None])
    gap_m = np.where(on, pos - s[:, :, None, None] - hl[None, :, None, None] - hl[None, None, :, None], BIG)
    gap_m = gap_m.min(axis=3)
    jl = gap_m.argmin(axis=2)  # (B, N)
    d_lead = np.take_along_axis(gap_m, jl[..., None], axis=2)[..., 0]
    has_lead = d_lead < 0.5 * BIG
    w.lead[:] = np.where(has_lead, jl, -1)
    # perception of j: its set of possible routes u (B, N)
    u = tb.region_set[route[None, :], w.region]
    conflict = tb.conflict_u[route[None, :, None], u[:, None, :]] & pair[..., None]  # (B, N, N, Z)
    j_prio = tb.prio_u[route[None, :, None], u[:, None, :]] & conflict
    j_stop, j_target = tb.stop_u[u], tb.target_u[u]  # (B, N, Z)
    i_stop, i_target, i_hold = tb.own_stop[route], tb.own_target[route], tb.own_hold[route]  # (N, Z)
    d_stop_i = i_stop[None] - front[..., None]  # (B, N, Z)
    before_i = d_stop_i > 0
    d_stop_j = j_stop - front[..., None]
    np_j = rear[..., None] <= j_target
    inside_j = (d_stop_j <= 0) & np_j
    conf = conflict & ~nc[..., None]
    open_ = conf & before_i[:, :, None, :] & np_j[:, None]
    rule = j_prio & ~(priority | nc)[..., None]
    rule |= conf & priority.transpose(0, 2, 1)[..., None]  # <j, i> in the set: i yields to j
    ask = open_ & rule & ~inside_j[:, None]
    # gap acceptance: t_f behind a leader in the zone, else t_c (HDVs: impatience)
    rear_lead = front + d_lead
    fu = has_lead[..., None] & (rear_lead[..., None] <= i_target) & (rear_lead[..., None] >= i_stop - vp.length[:, None])
    if c.impatience == 0.0:
        tc_now = np.broadcast_to(vp.t_c, (b_n, n))
    else:
        tc_now = np.where(cav, vp.t_c, np.maximum(vp.t_c - c.impatience * w.t_wait, np.minimum(vp.t_f, vp.t_c)))
    t_need = np.where(fu, vp.t_f[None, :, None], tc_now[..., None])
    t_reach = reach_time(v[..., None], d_stop_i, vp.a_reach[None, :, None])
    tt = t_reach + t_need  # (B, N, Z)
    vf = np.maximum(v, c.v_floor)
    v_judge = vf if c.gap_weight == 0.0 else vf ** (1.0 - c.gap_weight) * c.v_ref ** c.gap_weight
    accept = rule_accepts(d_stop_j[:, None] * pf[:, :, None, None], v_judge[:, None, :, None], t_reach[:, :, None],
                          t_need[:, :, None])
    any_cav = bool(cav.any())
    if any_cav:
        # CAVs assume a prioritized vehicle may accelerate at a_reach from now (a standing one too)
        t_arr_j = earliest_arrival(d_stop_j, v[..., None], c.a_reach_cav, tb.v_cap[route][None, :, None])
        accept = np.where(cav[None, :, None, None], t_arr_j[:, None] >= tt[:, :, None], accept)
    pick = (release[:, None, :] & ~release[:, :, None])[..., None]  # everyone waits for the breaker's pick
    # j counts as standing when it stands, or yields and can still stop before its line at b (step.V_STAND)
    stoppable = can_stop(v[..., None], d_stop_j, vp.b[None, :, None])  # (B, N, Z)
    standing = ((v < V_STAND)[..., None] | (yields_prev[..., None] & stoppable))[:, None]
    refuse = ask & ~pick & ~accept & ~(release[:, :, None, None] & standing)
    stop_in = np.any(open_ & (inside_j[:, None] | pick), axis=2)  # (B, N, Z)
    edge = ~before_i & (v < V_STAND)[..., None] & (d_stop_i >= -ENTRY_SLACK) & (rear[..., None] <= i_target)
    deeper = (v >= V_STAND)[:, None, :, None] | (d_stop_j[:, None] < d_stop_i[:, :, None])
    stop_in |= np.any(conf & edge[:, :, None] & inside_j[:, None] & deeper, axis=2)
    stop_stand = np.any(refuse & standing, axis=2)
    stop_move = np.any(refuse & ~standing, axis=2)
    stop_z = stop_in | stop_stand | stop_move
    stop_t = np.zeros_like(stop_z)
    if any_cav:
        t_arr = earliest_arrival(d_stop_i, v[..., None], c.a_max_cav, tb.v_cap[route][None, :, None])
        stop_t = before_i & cav[None, :, None] & (t + t_arr < t_min)
        stop_z |= stop_t
    stuck = stop_stand.any(axis=2) & ~(stop_in | stop_move | stop_t).any(axis=2)
    yields = (stop_stand | stop_move).any(axis=2) & vp.known
    d_hold = i_hold[None] - front[..., None]
    d_line = np.where(d_hold > 0, d_hold, d_stop_i)
    d_halt = np.where(stop_z, d_line, BIG).min(axis=2)
    # deadlock breaker
    waiting = valid & (v < V_STAND) & (d_halt <= c.deadlock_line) & (d_halt <= d_lead) & yields
    w.t_wait[:] = np.where(waiting, w.t_wait + c.dt, 0.0)
    stuck &= waiting
    for b in np.nonzero(stuck.any(axis=1))[0]:  # the rare event of a step, per world and group (run)
        for g in np.unique(vp.group[stuck[b]]):
            in_g = vp.group == g
            if release[b, in_g].any():
                continue
            tw = np.where(stuck[b] & in_g, w.t_wait[b], -1.0)
            if tw.max() > c.deadlock_wait:
                kb = int(np.argmax(tw))
                release[b, kb] = True
                w.release_until[b, kb] = t + c.deadlock_release
                w.n_deadlocks[b, kb] += 1
    # accelerations and ballistic integration
    g_line = d_halt + (vp.s0 - vp.stop_margin)
    g_lead = d_lead * pf
    use_line = g_line < g_lead
    gap = np.where(use_line, g_line, g_lead)
    vl = np.where(use_line | ~has_lead, 0.0, np.take_along_axis(v, jl, axis=1))
    m_grid = tb.grid_vmax.shape[1]
    v0 = vp.speed_factor * tb.grid_vmax[route, np.clip(np.rint(s / tb.ds), 0, m_grid - 1).astype(np.intp)]
    n_buf = w.a_buf.shape[1]
    own = ~vp.external | vp.known  # an unknown external slot's own command is not computed
    w.a_buf[:, k % n_buf] = np.where(own, idm_acceleration(v, v0, gap, vl, vp.a, vp.b, vp.T, vp.s0, vp.b_max), 0.0)
    a_hdv = w.a_buf[:, (k - vp.lag) % n_buf, ar]
    a_cmd = w.a_buf[:, k % n_buf]
    da = c.jerk_max * c.dt
    a_cav = np.clip(np.clip(a_cmd, w.a - da, w.a + da), -c.b_max_cav, c.a_max_cav)
    a = np.where(vp.external, w.a_ext, np.where(cav, a_cav, a_hdv)) * valid
    d_s, v_new = ballistic(v, a, c.dt)
    s_new = s + d_s
    w.a[:] = a
    w.t_slow[:] = np.where(v_new < c.slow_speed, w.t_slow + c.dt, 0.0)
    s[:] = np.where(valid, s_new, s)
    v[:] = np.where(valid, v_new, 0.0)
    # the breaker's pick goes until its front is over the stop line of its last zone
    past_all = np.all(((s + hl)[..., None] >= i_stop[None]) | ~tb.on_zone[route][None], axis=2)
    release &= ~past_all & (t < w.release_until) & valid
    yields_prev[:] = yields
