"""THE vehicle step: one time step of B worlds of N vehicles (compiled with numba).

Whatever moves a vehicle calls `step`: the simulator (B = 1 world, every step), the predictor (B
candidate priority sets of one scene, `coopcli.prediction.exact`), the SUMO loop's CAVs. One step
of one world, in this order (as the simulator always did it):

1. perception: who conflicts with whom where, from the perception regions (`StepTables`, refreshed
   by the caller at planner cycles), leaders on the true routes (shared paths);
2. decisions: every vehicle's nearest halt line: an occupied zone, a vehicle it yields to by right of
   way (the map's rule, or the priority set: <j, i> in the set makes i yield to j) whose gap it
   refuses (CAVs: j's earliest arrival at a_reach; HDVs: the critical-gap rule on the perceived
   distance), a t_min halt line of a CAV (while its earliest arrival at a_max is before t_min),
   standing at a zone's entry while another is inside;
3. the deadlock breaker: a vehicle standing at its halt line only for standing vehicles it yields to
   for longer than `deadlock_wait` is released (the longest waiter; everyone in conflict waits for it);
4. accelerations: IDM toward the nearer of halt line and leader (`models.idm.idm_acceleration`),
   HDVs apply the command of `lag` steps ago, CAVs are jerk limited and clipped to [-b_max, a_max];
5. ballistic integration (Treiber & Kanagaraj 2015): v' = max(v + a dt, 0), s' = s + (v + v')/2 tau,
   exact when the vehicle comes to a halt within the step.

Parameters travel as records (NamedTuples of arrays, which numba takes as one argument each):
`VehicleParams` per slot, `StepConsts` shared, the `World` state (mutated in place) and the
`Maneuver` rows the CAVs act on. `coopcli.scene.step_numpy` is the numpy reference (tests compare
both element by element).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from coopcli.models.gap_acceptance import reach_time, rule_accepts
from coopcli.models.idm import idm_acceleration
from coopcli.scene.cav import earliest_time_jit as _earliest
from coopcli.scene.perception import StepTables

BIG = 1e9  # [m] "no obstacle" in masked minima
V_STAND = 0.1  # [m/s] a vehicle slower than this is standing (deadlock breaker)
# A vehicle that braked hard for a zone can come to stand with its front a little past the stop
# line; it has not entered the zone and must not start into it while another vehicle is in it
# (before this, both of two vehicles just past their lines counted as inside and went: openDD rdb5).
ENTRY_SLACK = 1.0  # [m] a standing front at most this far past a stop line is at the zone's entry

_idm = njit(cache=True, inline="always")(idm_acceleration)
_reach = njit(cache=True, inline="always")(reach_time)
_accepts = njit(cache=True, inline="always")(rule_accepts)


class VehicleParams(NamedTuple):
    """Per-slot parameters (N,): route (int, the one driven), hl / length [m] half and full length,
    cav (bool), IDM a, b [m/s^2], T [s], s0 [m], b_max [m/s^2] (IDM's braking clip), stop_margin [m],
    speed_factor (desired speed / speed limit), gap acceptance t_c, t_f [s], a_reach [m/s^2] (own time
    to reach the line), lag (int) reaction time in steps (HDVs), s_leave [m] centre arc length past
    which the vehicle has left the scene, known (bool): its yielding is known, so it counts for the
    deadlock breaker (False for the HDVs SUMO drives)."""

    route: np.ndarray
    hl: np.ndarray
    length: np.ndarray
    cav: np.ndarray
    a: np.ndarray
    b: np.ndarray
    T: np.ndarray
    s0: np.ndarray
    b_max: np.ndarray
    stop_margin: np.ndarray
    speed_factor: np.ndarray
    t_c: np.ndarray
    t_f: np.ndarray
    a_reach: np.ndarray
    lag: np.ndarray
    s_leave: np.ndarray
    known: np.ndarray


class StepConsts(NamedTuple):
    """Shared constants: dt [s], slow_speed [m/s] (t_slow counts below it); the CAV controller's
    a_reach (prioritized vehicles are assumed to accelerate at it), a_max, b_max [m/s^2], jerk_max
    [m/s^3]; the human judgement: impatience [s/s], v_floor [m/s], gap_weight [-], v_ref [m/s]
    (`simulation.hdv.judged_speed`); the deadlock breaker: deadlock_wait [s], deadlock_line [m],
    deadlock_release [s]."""

    dt: float
    slow_speed: float
    a_reach_cav: float
    a_max_cav: float
    b_max_cav: float
    jerk_max: float
    impatience: float
    v_floor: float
    gap_weight: float
    v_ref: float
    deadlock_wait: float
    deadlock_line: float
    deadlock_release: float


class World(NamedTuple):
    """The state of B worlds (B, N), mutated by `step`: s [m] centre arc length, v [m/s], a [m/s^2]
    applied in the last step, t_slow [s], valid (slot holds a vehicle), yields (it halted for a
    vehicle it yields to, last step), t_wait [s] standing at its halt line yielding, release (the
    deadlock breaker's pick) until release_until [s], region (perception region, refreshed by the
    caller), a_buf (B, n_buf, N) commanded accelerations of the last steps, n_deadlocks (B,)."""

    s: np.ndarray
    v: np.ndarray
    a: np.ndarray
    t_slow: np.ndarray
    valid: np.ndarray
    yields: np.ndarray
    t_wait: np.ndarray
    release: np.ndarray
    release_until: np.ndarray
    region: np.ndarray
    a_buf: np.ndarray
    n_deadlocks: np.ndarray


class Maneuver(NamedTuple):
    """Rows of what the CAVs act on (M rows; world b uses row mrow[b]): priority (M, N, N) bool
    (priority[i, j]: i goes first), nc (M, N, N) bool (j on i's NC list), t_min (M, N, Z) [s]
    absolute, -inf where none."""

    priority: np.ndarray
    nc: np.ndarray
    t_min: np.ndarray


def new_world(b_n: int, s: np.ndarray, v: np.ndarray, a: np.ndarray, valid: np.ndarray, n_buf: int = 1,
              t_slow: np.ndarray | None = None) -> World:
    """B copies of one scene's state (N,) (nobody waiting, no breaker pick)."""
    n = len(s)

    def rep(x, dtype=np.float64):
        return np.array(np.broadcast_to(np.asarray(x, dtype=dtype), (b_n, n)), order="C")

    return World(s=rep(s), v=rep(v), a=rep(a), t_slow=rep(0.0 if t_slow is None else t_slow),
                 valid=rep(valid, bool), yields=np.zeros((b_n, n), dtype=bool), t_wait=np.zeros((b_n, n)),
                 release=np.zeros((b_n, n), dtype=bool), release_until=np.zeros((b_n, n)),
                 region=np.zeros((b_n, n), dtype=np.intp), a_buf=np.zeros((b_n, n_buf, n)),
                 n_deadlocks=np.zeros(b_n, dtype=np.intp))


@njit(cache=True)
def refresh_regions(tb: StepTables, vp: VehicleParams, w: World, b: int) -> None:
    """Perception regions of world b's vehicles at their positions now (the simulator's
    `perceive`: at planner cycles and when a vehicle leaves or is reinserted)."""
    n = w.s.shape[1]
    for j in range(n):
        r = vp.route[j]
        s = w.s[b, j]
        nb = tb.n_bp[r]
        k = 0
        while k < nb and tb.bp[r, k] < s:
            k += 1
        at = 1 if (k < nb and tb.bp[r, k] == s) else 0
        w.region[b, j] = 2 * k + at


@njit(cache=True)
def _step_world(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, m: int,
                pf: np.ndarray, b: int, t: float, k: int) -> None:
    """One step of world b (maneuver row m, perceived/true distance factors pf (N,), time t [s],
    step index k) in place."""
    n = w.s.shape[1]
    n_z = tb.own_stop.shape[1]
    s, v, valid, route, hl = w.s[b], w.v[b], w.valid[b], vp.route, vp.hl
    priority, nc, t_min = man.priority[m], man.nc[m], man.t_min[m]
    release, yields_prev = w.release[b], w.yields[b]
    front = s + hl
    rear = s - hl
    # --- leaders on the true routes: the nearest vehicle ahead on i's path (shared stretches)
    d_lead = np.empty(n)
    jl = np.zeros(n, dtype=np.intp)
    for i in range(n):
        best = BIG
        bj = 0
        first = True
        for j in range(n):
            g = BIG
            ri, rj = route[i], route[j]
            if valid[i] and valid[j] and i != j and tb.sh_valid[ri, rj] and (tb.sh_lo[ri, rj] - hl[j] <= s[j]) \
                    and (s[j] <= tb.sh_hi[ri, rj] + hl[j]):
                pos = s[j] + tb.sh_off[ri, rj]
                if pos > s[i]:
                    g = pos - s[i] - hl[i] - hl[j]
            if first or g < best:
                best = g
                bj = j
                first = False
        d_lead[i] = best
        jl[i] = bj
    # --- per (j, z): j's stop line distance, not past its target line, inside (its perceived routes)
    d_stop_j = np.empty((n, n_z))
    np_j = np.empty((n, n_z), dtype=np.bool_)
    inside_j = np.empty((n, n_z), dtype=np.bool_)
    t_arr_j = np.empty((n, n_z))
    u = np.empty(n, dtype=np.intp)
    v_judge = np.empty(n)
    any_cav = False
    for j in range(n):
        any_cav = any_cav or vp.cav[j]
        u[j] = tb.region_set[route[j], w.region[b, j]]
        vf = max(v[j], c.v_floor)
        v_judge[j] = vf if c.gap_weight == 0.0 else vf ** (1.0 - c.gap_weight) * c.v_ref ** c.gap_weight
    for j in range(n):
        for z in range(n_z):
            d = tb.stop_u[u[j], z] - front[j]
            d_stop_j[j, z] = d
            np_j[j, z] = rear[j] <= tb.target_u[u[j], z]
            inside_j[j, z] = (d <= 0) and np_j[j, z]
            if any_cav:
                t_arr_j[j, z] = _earliest(d, v[j], c.a_reach_cav, tb.v_cap[route[j]])
    # --- decisions: the nearest halt line of every vehicle
    d_halt = np.empty(n)
    stuck = np.zeros(n, dtype=np.bool_)
    yields = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        ri = route[i]
        has_lead = d_lead[i] < 0.5 * BIG
        rear_lead = front[i] + d_lead[i]
        vmin_i = BIG
        dl_stand = False
        dl_other = False
        if vp.cav[i] or c.impatience == 0.0:
            tc_i = vp.t_c[i]
        else:  # impatience: the critical gap shrinks while waiting, down to t_f (simulation.hdv)
            tc_i = max(vp.t_c[i] - c.impatience * w.t_wait[b, i], min(vp.t_f[i], vp.t_c[i]))
        for z in range(n_z):
            i_stop, i_target = tb.own_stop[ri, z], tb.own_target[ri, z]
            d_stop_i = i_stop - front[i]
            before = d_stop_i > 0
            fu = has_lead and (rear_lead <= i_target) and (rear_lead >= i_stop - vp.length[i])
            t_need = vp.t_f[i] if fu else tc_i
            t_reach = _reach(v[i], d_stop_i, vp.a_reach[i])
            tt = t_reach + t_need
            stop = False
            if before:
                for j in range(n):
                    if not (valid[i] and valid[j] and i != j):
                        continue
                    ex = nc[i, j]
                    cf = tb.conflict_u[ri, u[j], z]
                    conf = cf and not ex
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
                    j_prio = tb.prio_u[ri, u[j], z]
                    rule = (j_prio and not (priority[i, j] or ex)) or (conf and priority[j, i])
                    if not rule:
                        continue
                    if vp.cav[i]:
                        acc = t_arr_j[j, z] >= tt
                    else:
                        acc = _accepts(d_stop_j[j, z] * pf[i], v_judge[j], t_reach, t_need)
                    if not acc:
                        if v[j] < V_STAND or yields_prev[j]:
                            if release[i]:
                                continue  # deadlock breaker: i goes, waiting vehicles wait
                            dl_stand = True
                        else:
                            dl_other = True
                        stop = True
                        yields[i] = True
                if any_cav and vp.cav[i] and t + _earliest(d_stop_i, v[i], c.a_max_cav, tb.v_cap[ri]) < t_min[i, z]:
                    stop = True
                    dl_other = True
            elif v[i] < V_STAND and d_stop_i >= -ENTRY_SLACK and rear[i] <= i_target:
                # standing at the entry: wait for a vehicle in the zone that moves or is further in
                for j in range(n):
                    if valid[i] and valid[j] and i != j and tb.conflict_u[ri, u[j], z] and not nc[i, j] \
                            and inside_j[j, z] and (v[j] >= V_STAND or d_stop_j[j, z] < d_stop_i):
                        stop = True
                        dl_other = True
            if stop:
                d_hold = tb.own_hold[ri, z] - front[i]
                d_line = d_hold if d_hold > 0 else d_stop_i
                if d_line < vmin_i:
                    vmin_i = d_line
        d_halt[i] = vmin_i
        stuck[i] = dl_stand and not dl_other
    for i in range(n):
        yields[i] = yields[i] and vp.known[i]
    # --- deadlock breaker: standing at its halt line only for standing vehicles it yields to
    any_release = False
    kbest = -1
    wbest = -1.0
    for i in range(n):
        waiting = valid[i] and v[i] < V_STAND and d_halt[i] <= c.deadlock_line and d_halt[i] <= d_lead[i] and yields[i]
        w.t_wait[b, i] = w.t_wait[b, i] + c.dt if waiting else 0.0
        stuck[i] = stuck[i] and waiting
        any_release = any_release or release[i]
        if stuck[i] and w.t_wait[b, i] > wbest:
            wbest = w.t_wait[b, i]
            kbest = i
    if kbest >= 0 and not any_release and wbest > c.deadlock_wait:
        release[kbest] = True  # the longest wait; ties: the lowest slot
        w.release_until[b, kbest] = t + c.deadlock_release
        w.n_deadlocks[b] += 1
    # --- accelerations (IDM toward the nearer of halt line and leader) and ballistic integration
    a_buf = w.a_buf[b]
    n_buf = a_buf.shape[0]
    row = k % n_buf
    da = c.jerk_max * c.dt
    for i in range(n):
        ri = route[i]
        g_line = d_halt[i] + (vp.s0[i] - vp.stop_margin[i])
        g_lead = d_lead[i] * pf[i]
        use_line = g_line < g_lead
        gap = g_line if use_line else g_lead
        vl = 0.0 if (use_line or not d_lead[i] < 0.5 * BIG) else v[jl[i]]
        m_grid = tb.grid_vmax.shape[1]
        gi = min(max(np.rint(s[i] / tb.ds), 0.0), m_grid - 1.0)
        v0 = vp.speed_factor[i] * tb.grid_vmax[ri, int(gi)]
        a_buf[row, i] = _idm(v[i], v0, gap, vl, vp.a[i], vp.b[i], vp.T[i], vp.s0[i], vp.b_max[i])
    for i in range(n):
        if vp.cav[i]:
            x = min(max(a_buf[row, i], w.a[b, i] - da), w.a[b, i] + da)
            ai = min(max(x, -c.b_max_cav), c.a_max_cav)
        else:
            ai = a_buf[(k - vp.lag[i]) % n_buf, i]
        ai = ai * (1.0 if valid[i] else 0.0)
        w.a[b, i] = ai
        vi = v[i]
        vn = vi + ai * c.dt
        tau = vi / max(-ai, 1e-9) if vn < 0 else c.dt
        vn = max(vn, 0.0)
        sn = s[i] + 0.5 * (vi + vn) * tau
        w.t_slow[b, i] = w.t_slow[b, i] + c.dt if vn < c.slow_speed else 0.0
        if valid[i]:
            s[i] = sn
            v[i] = vn
        else:
            v[i] = 0.0
    # --- the breaker's pick goes until its front is over the stop line of its last zone
    for i in range(n):
        if release[i]:
            past_all = True
            for z in range(n_z):
                if tb.on_zone[route[i], z] and not (s[i] + hl[i] >= tb.own_stop[route[i], z]):
                    past_all = False
            release[i] = (not past_all) and (t < w.release_until[b, i]) and valid[i]
    for i in range(n):
        yields_prev[i] = yields[i]


@njit(cache=True)
def step(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, mrow: np.ndarray,
         pf: np.ndarray, t: float, k: int) -> None:
    """Advance every world b of w by one step in place (maneuver row mrow[b], pf (B, N) perceived /
    true distance factors, time t [s] at the start of the step, step index k)."""
    for b in range(w.s.shape[0]):
        _step_world(tb, vp, c, w, man, mrow[b], pf[b], b, t, k)
