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
   HDVs apply the command of `lag` steps ago, CAVs are jerk limited and clipped to [-b_max, a_max],
   an externally driven vehicle (`VehicleParams.external`: an RL agent, a replayed track) applies the
   acceleration its driver set in `World.a_ext` as it is (the others still see it as an HDV);
5. ballistic integration (Treiber & Kanagaraj 2015): v' = max(v + a dt, 0), s' = s + (v + v')/2 tau,
   exact when the vehicle comes to a halt within the step.

Parameters travel as records (NamedTuples of arrays, which numba takes as one argument each):
`VehicleParams` per slot, `StepConsts` shared, the `World` state (mutated in place) and the
`Maneuver` rows the CAVs act on. `coopcli.scene.step_numpy` is the numpy reference (tests compare
both element by element).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from coopcli.compiled import njit

from coopcli.models.gap_acceptance import reach_time, rule_accepts
from coopcli.models.idm import idm_acceleration
from coopcli.scene.cav import earliest_time_jit as _earliest
from coopcli.scene.kinematics import ballistic, can_stop
from coopcli.scene.perception import StepTables

BIG = 1e9  # [m] "no obstacle" in masked minima
V_STAND = 0.1  # [m/s] a vehicle slower than this is standing (deadlock breaker)
# The deadlock breaker counts a vehicle j that yields as standing too (a wait for it can be circular),
# but only while j can still stop before its stop line at its comfortable deceleration b: a released
# vehicle ignores such j, and a fast j that is only about to yield could not stop for it (this
# released a CAV into a CAV at 12 m/s on main-road, seed 3: a CAV-CAV collision under heur).
# A vehicle that braked hard for a zone can come to stand with its front a little past the stop
# line; it has not entered the zone and must not start into it while another vehicle is in it
# (before this, both of two vehicles just past their lines counted as inside and went: openDD rdb5).
TWIN_REFS = 8  # references a world is compared with at most (B = 100 parted worlds: B^2 / 2 key compares a step)
ENTRY_SLACK = 1.0  # [m] a standing front at most this far past a stop line is at the zone's entry

_idm = njit(cache=True, inline="always")(idm_acceleration)
_reach = njit(cache=True, inline="always")(reach_time)
_accepts = njit(cache=True, inline="always")(rule_accepts)
_ballistic = njit(cache=True, inline="always")(ballistic)
_can_stop = njit(cache=True, inline="always")(can_stop)


@njit(cache=True, inline="always")
def same_bits(x: float, y: float) -> bool:
    """x and y are the same float, bit for bit (0.0 and -0.0 differ; NaN is never the same)."""
    return x == y and math.copysign(1.0, x) == math.copysign(1.0, y)


@njit(cache=True, inline="always")
def ix(x):
    """x (an int >= 0) as an unsigned index: numba then skips the negative-index wraparound it adds to
    every signed index it cannot prove >= 0 (those read from tables), ~10 % of a step's work. Only for
    indexing: unsigned and signed ints mix to floats in numba's arithmetic."""
    return np.uintp(x)


class VehicleParams(NamedTuple):
    """Per-slot parameters (N,): route (int, the one driven), hl / length [m] half and full length,
    cav (bool), IDM a, b [m/s^2], T [s], s0 [m], b_max [m/s^2] (IDM's braking clip), stop_margin [m],
    speed_factor (desired speed / speed limit), gap acceptance t_c, t_f [s], a_reach [m/s^2] (own time
    to reach the line), lag (int) reaction time in steps (HDVs), s_leave [m] centre arc length past
    which the vehicle has left the scene, known (bool): its yielding is known, so it counts for the
    deadlock breaker (False for the HDVs SUMO drives), external (bool): driven from outside, it applies
    `World.a_ext` instead of its own command (perception and integration as for an HDV; unless known,
    its decisions and own command are not computed: they count for nobody, a_buf holds 0).
    Neighbour lists (from the routes: who can matter at all, `neighbours`): lead_j (N, L) the vehicles
    that can lead i (first lead_n[i]), one entry per stretch of their route on i's path, with lead_lo,
    lead_hi, lead_off (N, L) [m]: j = lead_j[i, e] is on that stretch while lead_lo <= s_j <= lead_hi
    (half lengths included), at s_j + lead_off on i's route (`StepTables.sh_*` of the pair);
    ent_j (N, E) the vehicles that can conflict with i, in the zones of i's route in route order:
    those of its q-th zone are ent_j[i, ent_lo[i, q]:ent_hi[i, q]] (ascending); asked_z (N, A) the
    zones in which some vehicle's entries read j (first asked_n[j]). group (N,) int: the run a slot
    belongs to when several independent runs share one world (`simulation.simulate.simulate_runs`; 0 otherwise): the
    deadlock breaker picks per group, and the neighbour lists never cross groups."""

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
    external: np.ndarray
    lead_j: np.ndarray
    lead_n: np.ndarray
    lead_lo: np.ndarray
    lead_hi: np.ndarray
    lead_off: np.ndarray
    ent_j: np.ndarray
    ent_lo: np.ndarray
    ent_hi: np.ndarray
    asked_z: np.ndarray
    asked_n: np.ndarray
    group: np.ndarray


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
    caller), a_buf (B, n_buf, N) commanded accelerations of the last steps, n_deadlocks (B, N) the
    times the breaker picked each slot;
    a_ext (B, N) [m/s^2] the accelerations of the external slots (set by the caller before a step),
    lead (B, N) the leader slot found in the last step (on the positions before it; -1: none)."""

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
    a_ext: np.ndarray
    lead: np.ndarray


class Maneuver(NamedTuple):
    """Rows of what the CAVs act on (M rows; world b uses row mrow[b]): priority (M, N, N) bool
    (priority[i, j]: i goes first), nc (M, N, N) bool (j on i's NC list), t_min (M, N, Z) [s]
    absolute, -inf where none."""

    priority: np.ndarray
    nc: np.ndarray
    t_min: np.ndarray


class TMinWatch(NamedTuple):
    """Where a rollout's t_min halt decisions would flip (the predictor's fixed point, `prediction.exact`):
    for world b, CAV i, zone z with watched[b, i, z], the step compares its earliest arrival thr = t +
    earliest_time(a_max) with the t_min in force; lo [s] is the latest thr below it (the CAV halted),
    hi [s] the earliest at or above it (it went on). Any other t_min a' with lo < a' <= hi (lo = -inf:
    no halt) gives the same decisions, hence the same rollout. Per step, too: entry (B, N, Z) int the
    row e of (b, i, z) in thr and halt (-1 where not watched); thr (E, T) [s] the earliest arrival
    compared at step k (NaN: not compared, or the step's outcome is the same either way), halt (E, T)
    whether the CAV halted for it; a t_min a' that keeps every halt[e, k] == (thr[e, k] < a') for
    k < k' rolls out the same up to step k' (`prediction.restart`).
    on False: nothing recorded (1-sized arrays)."""

    on: bool
    watched: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    entry: np.ndarray
    thr: np.ndarray
    halt: np.ndarray


@njit(cache=True)
def no_watch() -> TMinWatch:
    """A TMinWatch that records nothing."""
    return TMinWatch(False, np.zeros((1, 1, 1), dtype=np.bool_), np.zeros((1, 1, 1)), np.zeros((1, 1, 1)),
                     np.zeros((1, 1, 1), dtype=np.intp), np.zeros((1, 1)), np.zeros((1, 1), dtype=np.bool_))


class StepWork(NamedTuple):
    """The step's work arrays (N,): front, rear, d_lead, v_judge, d_halt [m, m/s], jl, u (int),
    stuck, yields (bool); d_open (N, Z) [m]; the breaker's per group (at most N groups): g_best (int),
    g_wait [s], g_any (bool); the twins (`step_worlds`): order (B,) int the worlds in the order
    stepped, twin_of (B,) int the reference world whose twin world b is (-1: stepped in full), refs,
    n_twins, at (B,) int the references, their twins' count and next place in order, key (B,) [m, m/s]
    the sum of each world's s and v (equal states have equal sums: only those are compared), dirty (N,) bool,
    dec (N,) int the vehicles deciding, a reference's decisions r_d_halt [m], r_stuck, r_yields (N,)
    and its watched t_min comparisons r_thr (N, Z) [s] with r_st (N, Z) int (0: none, 1: compared, 2:
    compared and logged). Their values carry nothing from one step to the next, but for the twins'
    table of vehicles whose priority, nc or watched entries differ from their reference's:
    pn_dirty (B, N) bool, valid for world b while pn_row[b] (B,) int is its maneuver row (-1: not
    built) and pn_ref (B, 3) int holds its reference world, that world's row and watch.on; it holds as
    long as man.priority, man.nc and watch.watched are unchanged (a caller changing them allocates new
    work or sets pn_row[:] = -1; t_min is compared anew every step); pn_hint (B,) int the slot where
    world b's state differed from another world's last (compared first: any slot is a valid hint).
    Copies: cp_ref, cp_k (B,) int: world b took the new state of reference cp_ref[b] in the step of index
    cp_k[b] (-1: none); with trust[0] (the caller's promise that between two steps it changes a copy's
    state exactly as its reference's) such a world is that reference's twin again in the next step
    without comparing their states, where that reference (or the one it is a twin of) is among the
    first TWIN_REFS (twins of the others cost more than they save: B100_N40 fixed_point 76 -> 85-95 ms);
    ref_q (B,) int a reference's place in refs, seen_k (B,) int the step in which a world was last
    taken up (its reference is taken up before it)."""

    front: np.ndarray
    rear: np.ndarray
    d_lead: np.ndarray
    v_judge: np.ndarray
    d_halt: np.ndarray
    jl: np.ndarray
    u: np.ndarray
    stuck: np.ndarray
    yields: np.ndarray
    d_open: np.ndarray
    g_best: np.ndarray
    g_wait: np.ndarray
    g_any: np.ndarray
    order: np.ndarray
    twin_of: np.ndarray
    refs: np.ndarray
    n_twins: np.ndarray
    at: np.ndarray
    key: np.ndarray
    dirty: np.ndarray
    dec: np.ndarray
    r_d_halt: np.ndarray
    r_stuck: np.ndarray
    r_yields: np.ndarray
    r_thr: np.ndarray
    r_st: np.ndarray
    pn_dirty: np.ndarray
    pn_row: np.ndarray
    pn_ref: np.ndarray
    pn_hint: np.ndarray
    cp_ref: np.ndarray
    cp_k: np.ndarray
    trust: np.ndarray
    ref_q: np.ndarray
    seen_k: np.ndarray


@njit(cache=True)
def new_work(n: int, n_z: int, b_n: int, trust_copies: bool = False) -> StepWork:
    """Work arrays of a step of B = b_n worlds of N vehicles on a map of n_z zones; trust_copies: the
    caller keeps the promise of `StepWork.trust` (a copy's state changes between steps as its reference's)."""
    return StepWork(front=np.empty(n), rear=np.empty(n), d_lead=np.empty(n), v_judge=np.empty(n),
                    d_halt=np.empty(n), jl=np.zeros(n, dtype=np.intp), u=np.zeros(n, dtype=np.intp),
                    stuck=np.zeros(n, dtype=np.bool_), yields=np.zeros(n, dtype=np.bool_),
                    d_open=np.empty((n, n_z)), g_best=np.zeros(n, dtype=np.intp), g_wait=np.zeros(n),
                    g_any=np.zeros(n, dtype=np.bool_), order=np.zeros(b_n, dtype=np.intp),
                    twin_of=np.zeros(b_n, dtype=np.intp), refs=np.zeros(b_n, dtype=np.intp),
                    n_twins=np.zeros(b_n, dtype=np.intp), at=np.zeros(b_n, dtype=np.intp), key=np.zeros(b_n),
                    dirty=np.zeros(n, dtype=np.bool_), dec=np.zeros(n, dtype=np.intp), r_d_halt=np.empty(n),
                    r_stuck=np.zeros(n, dtype=np.bool_), r_yields=np.zeros(n, dtype=np.bool_), r_thr=np.empty((n, n_z)),
                    r_st=np.zeros((n, n_z), dtype=np.int8), pn_dirty=np.zeros((b_n, n), dtype=np.bool_),
                    pn_row=np.full(b_n, -1, dtype=np.intp), pn_ref=np.full((b_n, 3), -1, dtype=np.intp),
                    pn_hint=np.zeros(b_n, dtype=np.intp), cp_ref=np.full(b_n, -1, dtype=np.intp),
                    cp_k=np.full(b_n, -1, dtype=np.intp), trust=np.full(1, trust_copies),
                    ref_q=np.zeros(b_n, dtype=np.intp), seen_k=np.full(b_n, -1, dtype=np.intp))


def new_world(b_n: int, s: np.ndarray, v: np.ndarray, a: np.ndarray, valid: np.ndarray, n_buf: int = 1,
              t_slow: np.ndarray | None = None) -> World:
    """B copies of one scene's state (N,) (nobody waiting, no breaker pick)."""
    n = len(s)

    def vec(x, dtype=np.float64):
        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=dtype), (n,)))

    return world_copies(b_n, vec(s), vec(v), vec(a), vec(valid, bool), n_buf, vec(0.0 if t_slow is None else t_slow))


@njit(cache=True)
def world_copies(b_n: int, s: np.ndarray, v: np.ndarray, a: np.ndarray, valid: np.ndarray, n_buf: int,
                 t_slow: np.ndarray) -> World:
    """`new_world` of float64 s, v, a, t_slow and bool valid (N,) (compiled: the predictor makes its
    worlds inside `prediction.exact.fixed_point`)."""
    n = len(s)
    w = World(np.empty((b_n, n)), np.empty((b_n, n)), np.empty((b_n, n)), np.empty((b_n, n)),
              np.empty((b_n, n), dtype=np.bool_), np.zeros((b_n, n), dtype=np.bool_), np.zeros((b_n, n)),
              np.zeros((b_n, n), dtype=np.bool_), np.zeros((b_n, n)), np.zeros((b_n, n), dtype=np.intp),
              np.zeros((b_n, n_buf, n)), np.zeros((b_n, n), dtype=np.intp), np.zeros((b_n, n)),
              np.full((b_n, n), -1, dtype=np.intp))
    for b in range(b_n):
        w.s[b] = s
        w.v[b] = v
        w.a[b] = a
        w.t_slow[b] = t_slow
        w.valid[b] = valid
    return w


@njit(cache=True, inline="always")
def refresh_regions(tb: StepTables, vp: VehicleParams, w: World, b: int) -> None:
    """Perception regions of world b's vehicles at their positions now (the simulator's
    `perceive`: at planner cycles and when a vehicle leaves or is reinserted)."""
    refresh_slots(tb, vp, w, b, 0, w.s.shape[1])


@njit(cache=True, inline="always")
def refresh_slots(tb: StepTables, vp: VehicleParams, w: World, b: int, lo: int, hi: int) -> None:
    """`refresh_regions` of the slots lo..hi-1 only (one run of several in a world). The region is
    2 k + at, k the first breakpoint of the route not below s (ascending breakpoints); the search
    starts at the k of the region in force where the breakpoint before it is below s (vehicles move
    forward: mostly no breakpoint to pass; any region value is a valid start so checked)."""
    for j in range(lo, hi):
        r = vp.route[j]
        s = w.s[b, j]
        nb = tb.n_bp[r]
        k = w.region[b, j] // 2
        if k > nb or (k > 0 and not tb.bp[r, k - 1] < s):
            k = 0
        while k < nb and tb.bp[r, k] < s:
            k += 1
        at = 1 if (k < nb and tb.bp[r, k] == s) else 0
        w.region[b, j] = 2 * k + at


@njit(cache=True, inline="always")
def refresh_groups(tb: StepTables, vp: VehicleParams, w: World, b: int, left: np.ndarray) -> None:
    """`refresh_slots` of every group (run, consecutive slots) of world b holding a slot of `left` (N,)
    bool: a vehicle leaving changes what its own run perceives only."""
    n = w.s.shape[1]
    lo = 0
    while lo < n:
        hi = lo
        hit = False
        while hi < n and vp.group[hi] == vp.group[lo]:
            hit |= left[hi]
            hi += 1
        if hit:
            refresh_slots(tb, vp, w, b, lo, hi)
        lo = hi


@njit(cache=True)
def step(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, mrow: np.ndarray,
         pf: np.ndarray, t: float, k: int) -> None:
    """Advance every world b of w by one step in place (maneuver row mrow[b], pf (B, N) perceived /
    true distance factors, time t [s] at the start of the step, step index k)."""
    b_n = w.s.shape[0]
    step_worlds(tb, vp, c, w, man, mrow, pf, t, k, np.arange(b_n), b_n, new_work(w.s.shape[1], tb.target_u.shape[1], b_n),
                no_watch())


@njit(cache=True, inline="always")  # inlined into the callers' time loops: a call would copy every record
def step_worlds(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, mrow: np.ndarray,
                pf: np.ndarray, t: float, k: int, worlds: np.ndarray, b_n: int, work: StepWork, watch: TMinWatch) -> None:
    """`step` of the worlds worlds[:b_n] (indices into w's B) only (the others are left as they are);
    work: the step's work arrays (`new_work`; a caller stepping often allocates them once); watch: the
    t_min decisions to record (`TMinWatch`). The records' arrays are bound once per step and the
    worlds' rows indexed in place, never taken as views (bound or viewed per world, their reference
    counting cost ~20 % of a step).

    Twins: a world whose state equals at the start of the step that of a world g stepped in full before
    it, its reference (first the first world r0: candidates that differ in pairs whose vehicles are not
    yet near their zone, about half of a prediction's steps; then the others in turn: candidates that
    share the pairs in which they part from r0 stay twins of each other, a third of the rest on a
    roundabout), is stepped right after g on g's perception, and only its vehicles whose maneuver
    entries (priority, nc, t_min, watched over their conflict entries and zones) differ from g's
    decide anew; the others' watched t_min decisions are logged as g made them. If those vehicles
    decide as in g, the rest of the step is g's: the world takes g's new state. Bit for bit what
    stepping it alone gives."""
    # the tables as locals (loads hoisted out of the loops)
    c_a_max_cav = c.a_max_cav
    c_a_reach_cav = c.a_reach_cav
    c_b_max_cav = c.b_max_cav
    c_deadlock_line = c.deadlock_line
    c_deadlock_release = c.deadlock_release
    c_deadlock_wait = c.deadlock_wait
    c_dt = c.dt
    c_gap_weight = c.gap_weight
    c_impatience = c.impatience
    c_jerk_max = c.jerk_max
    c_slow_speed = c.slow_speed
    c_v_floor = c.v_floor
    c_v_ref = c.v_ref
    man_priority = man.priority
    man_nc = man.nc
    man_t_min = man.t_min
    watch_on = watch.on
    watch_watched = watch.watched
    watch_lo = watch.lo
    watch_hi = watch.hi
    watch_entry = watch.entry
    watch_thr = watch.thr
    watch_halt = watch.halt
    w_a = w.a
    w_a_buf = w.a_buf
    w_a_ext = w.a_ext
    w_lead = w.lead
    w_n_deadlocks = w.n_deadlocks
    w_region = w.region
    w_release = w.release
    w_release_until = w.release_until
    w_s = w.s
    w_t_slow = w.t_slow
    w_t_wait = w.t_wait
    w_v = w.v
    w_valid = w.valid
    w_yields = w.yields
    tb_conflict_u = tb.conflict_u
    tb_ds = tb.ds
    tb_grid_vmax = tb.grid_vmax
    tb_n_route_zones = tb.n_route_zones
    tb_own_hold = tb.own_hold
    tb_own_stop = tb.own_stop
    tb_own_target = tb.own_target
    tb_prio_u = tb.prio_u
    tb_region_set = tb.region_set
    tb_route_zones = tb.route_zones
    tb_stop_u = tb.stop_u
    tb_target_u = tb.target_u
    tb_v_cap = tb.v_cap
    vp_T = vp.T
    vp_a = vp.a
    vp_a_reach = vp.a_reach
    vp_asked_n = vp.asked_n
    vp_asked_z = vp.asked_z
    vp_b = vp.b
    vp_b_max = vp.b_max
    vp_cav = vp.cav
    vp_external = vp.external
    vp_ent_hi = vp.ent_hi
    vp_ent_j = vp.ent_j
    vp_ent_lo = vp.ent_lo
    vp_hl = vp.hl
    vp_known = vp.known
    vp_lag = vp.lag
    vp_lead_j = vp.lead_j
    vp_lead_n = vp.lead_n
    vp_lead_lo = vp.lead_lo
    vp_lead_hi = vp.lead_hi
    vp_lead_off = vp.lead_off
    vp_length = vp.length
    vp_route = vp.route
    vp_s0 = vp.s0
    vp_speed_factor = vp.speed_factor
    vp_stop_margin = vp.stop_margin
    vp_t_c = vp.t_c
    vp_t_f = vp.t_f
    vp_group = vp.group
    n = w_s.shape[1]
    route, hl = vp_route, vp_hl
    # work arrays shared by the worlds of the step
    front, rear, d_lead, v_judge, d_halt = work.front, work.rear, work.d_lead, work.v_judge, work.d_halt
    d_open, jl, u, stuck, yields = work.d_open, work.jl, work.u, work.stuck, work.yields
    order, dirty, dec = work.order, work.dirty, work.dec
    r_d_halt, r_stuck, r_yields, r_thr, r_st = work.r_d_halt, work.r_stuck, work.r_yields, work.r_thr, work.r_st
    n_buf = w_a_buf.shape[1]
    any_cav = False
    for j in range(n):
        any_cav = any_cav or vp_cav[j]
    # twins: the worlds whose state (every field of World but lead, which a step only writes) and pf
    # are those of a reference world stepped before them at the start of the step; each reference is
    # stepped in full, then its twins (order)
    twin_of, refs, n_twins, at, key = work.twin_of, work.refs, work.n_twins, work.at, work.key
    pn_dirty, pn_row, pn_ref, pn_hint = work.pn_dirty, work.pn_row, work.pn_ref, work.pn_hint
    cp_ref, cp_k, ref_q, seen_k = work.cp_ref, work.cp_k, work.ref_q, work.seen_k
    trust = work.trust[0]
    n_ref = 0
    for wb in range(b_n):
        b = ix(worlds[wb])
        twin_of[b] = -1
        seen_k[b] = k
        g = cp_ref[b]
        if trust and cp_k[b] == k - 1 and g >= 0 and seen_k[ix(g)] == k:
            # it took g's new state in the last step, and the caller changed both alike since: equal
            # states (g is taken up before it; g or g's reference is stepped in full now)
            rq = ix(g) if twin_of[ix(g)] < 0 else ix(twin_of[ix(g)])
            if ref_q[rq] < TWIN_REFS:
                twin_of[b] = rq
                n_twins[ix(ref_q[rq])] += 1
                continue
        key_b = 0.0
        for i in range(n):
            key_b += w_s[b, i] + w_v[b, i]
        key[b] = key_b
        for q in range(min(n_ref, TWIN_REFS)):  # first r0 = worlds[0], then the other references in turn
            rq = ix(refs[q])
            if key_b != key[rq]:
                continue  # (NaN: never the same, as in same_bits)
            same = True
            for ii in range(-1, n):  # first the slot where b differed last (a world parted from ref stays so)
                i = ix(pn_hint[b] if ii < 0 else ii)
                same = (same_bits(w_s[b, i], w_s[rq, i]) and same_bits(w_v[b, i], w_v[rq, i])
                        and same_bits(w_a[b, i], w_a[rq, i]) and same_bits(w_t_slow[b, i], w_t_slow[rq, i])
                        and w_valid[b, i] == w_valid[rq, i] and w_yields[b, i] == w_yields[rq, i]
                        and same_bits(w_t_wait[b, i], w_t_wait[rq, i]) and w_release[b, i] == w_release[rq, i]
                        and same_bits(w_release_until[b, i], w_release_until[rq, i]) and w_region[b, i] == w_region[rq, i]
                        and w_n_deadlocks[b, i] == w_n_deadlocks[rq, i] and same_bits(w_a_ext[b, i], w_a_ext[rq, i])
                        and same_bits(pf[b, i], pf[rq, i]))
                for r in range(n_buf):
                    same = same and same_bits(w_a_buf[b, r, i], w_a_buf[rq, r, i])
                if not same:
                    pn_hint[b] = i
                    break
            if same:
                twin_of[b] = rq
                n_twins[q] += 1
                break
        if twin_of[b] < 0:
            refs[n_ref] = b
            ref_q[b] = n_ref
            n_twins[n_ref] = 0
            n_ref += 1
    # order: each reference, then its twins (a twin reads its reference's perception and kept decisions)
    place = 0
    for q in range(n_ref):
        rg = ix(refs[q])
        order[place] = rg
        at[rg] = place + 1
        place += 1 + n_twins[q]
    for wb in range(b_n):
        b = ix(worlds[wb])
        rg = ix(twin_of[b]) if twin_of[b] >= 0 else b
        if rg != b:
            order[at[rg]] = b
            at[rg] += 1
    for wo in range(b_n):
        b = ix(order[wo])
        m = ix(mrow[b])  # the world's maneuver row
        twin = twin_of[b] >= 0
        ref = ix(twin_of[b]) if twin else b  # the reference of a twin
        keep = not twin and wo + 1 < b_n and twin_of[order[wo + 1]] == b  # kept for the twins stepped next
        n_dec = 0
        if twin:
            # a vehicle decides from the (equal) state and its own maneuver entries only: only those whose
            # entries differ from ref's (dirty) decide anew, the others as in ref (perception: ref's)
            mg = ix(mrow[ref])
            if pn_row[b] != m or pn_ref[b, 0] != ref or pn_ref[b, 1] != mg or pn_ref[b, 2] != watch_on:
                # its priority, nc and watched entries vs ref's: once per row (and ref, its row, watch.on)
                for i in range(n):
                    ri = ix(route[i])
                    pn_i = False
                    if not (vp_external[i] and not vp_known[i]):
                        for q in range(tb_n_route_zones[ri]):
                            z = ix(tb_route_zones[ri, q])
                            if watch_on and watch_watched[b, i, z] != watch_watched[ref, i, z]:
                                pn_i = True
                                break
                            for e in range(vp_ent_lo[i, q], vp_ent_hi[i, q]):
                                j = ix(vp_ent_j[i, ix(e)])
                                if (man_nc[m, i, j] != man_nc[mg, i, j] or man_priority[m, i, j] != man_priority[mg, i, j]
                                        or man_priority[m, j, i] != man_priority[mg, j, i]):
                                    pn_i = True
                                    break
                            if pn_i:
                                break
                    pn_dirty[b, i] = pn_i
                pn_row[b] = m
                pn_ref[b, 0] = ref
                pn_ref[b, 1] = mg
                pn_ref[b, 2] = watch_on
            for i in range(n):
                w_lead[b, i] = w_lead[ref, i]
                dirty_i = pn_dirty[b, i]
                if not dirty_i and not (vp_external[i] and not vp_known[i]):
                    ri = ix(route[i])
                    for q in range(tb_n_route_zones[ri]):  # (t_min: changed between steps by the caller)
                        z = ix(tb_route_zones[ri, q])
                        if man_t_min[m, i, z] != man_t_min[mg, i, z]:
                            dirty_i = True
                            break
                dirty[i] = dirty_i
                if dirty_i:
                    dec[n_dec] = i
                    n_dec += 1
                else:
                    d_halt[i] = r_d_halt[i]
                    stuck[i] = r_stuck[i]
                    yields[i] = r_yields[i]
        else:
            n_dec = n
            for i in range(n):
                front[i] = w_s[b, i] + hl[i]
                rear[i] = w_s[b, i] - hl[i]
            # --- leaders on the true routes: the nearest vehicle ahead on i's path (shared stretches)
            for i in range(n):
                stuck[i] = False
                yields[i] = False
                dec[i] = i
            for i in range(n):
                best = BIG
                bj = 0
                s_i = w_s[b, i]
                hl_i = hl[i]
                for e in range(vp_lead_n[i] if w_valid[b, i] else 0):  # ascending j: the first minimum as over all vehicles
                    j_e = vp_lead_j[i, e]
                    j = ix(j_e)
                    s_j = w_s[b, j]
                    if w_valid[b, j] and (vp_lead_lo[i, e] <= s_j) and (s_j <= vp_lead_hi[i, e]):
                        pos = s_j + vp_lead_off[i, e]
                        if pos > s_i:
                            g = pos - s_i - hl_i - hl[j]
                            if g < best:
                                best = g
                                bj = j_e
                d_lead[i] = best
                jl[i] = bj
                w_lead[b, i] = bj if best < 0.5 * BIG else -1
            # --- perception of j: the set u of routes it may still take, and d_open[j, z] its front's
            # distance to the stop line of zone z while it has not left z (NaN: left, or no vehicle), in
            # the zones where others' entries read it (they read each many times); the judged speed of humans
            for j in range(n):
                u_j = tb_region_set[ix(route[j]), ix(w_region[b, j])]
                u[j] = u_j
                uj = ix(u_j)
                front_j, rear_j, valid_j = front[j], rear[j], w_valid[b, j]
                for a in range(vp_asked_n[j]):
                    z = ix(vp_asked_z[j, a])
                    d_open[j, z] = tb_stop_u[uj, z] - front_j if (valid_j and rear_j <= tb_target_u[uj, z]) else np.nan
                vf = max(w_v[b, j], c_v_floor)
                v_judge[j] = vf if c_gap_weight == 0.0 else vf ** (1.0 - c_gap_weight) * c_v_ref ** c_gap_weight
        if keep and watch_on:
            for i in range(n):
                ri = ix(route[i])
                for q in range(tb_n_route_zones[ri]):
                    r_st[i, ix(tb_route_zones[ri, q])] = 0
        # --- decisions: the nearest halt line of every vehicle (zones on its own route only: elsewhere
        # nothing stops it; a twin: its dirty vehicles only)
        for di in range(n_dec):
            i = ix(dec[di])
            if vp_external[i] and not vp_known[i]:
                d_halt[i] = BIG  # its decisions count for nobody and it applies a_ext: not computed
                continue
            if not w_valid[b, i]:
                # not in the scene (left it: ~1/3 of a prediction's decisions): it reads no entry, so only a
                # CAV's t_min at a zone still ahead can halt it (and be logged); otherwise it halts nowhere
                ri = ix(route[i])
                ahead = False
                for q in range(tb_n_route_zones[ri] if vp_cav[i] else 0):
                    if tb_own_stop[ri, ix(tb_route_zones[ri, q])] - front[i] > 0:
                        ahead = True
                        break
                if not ahead:
                    d_halt[i] = BIG
                    stuck[i] = False
                    yields[i] = False
                    continue
            # i's values as locals: the loops below store to arrays, after which numba (LLVM) would
            # load them again (an array may alias any other)
            ri = ix(route[i])
            front_i = front[i]
            dl_i = d_lead[i]
            v_i = w_v[b, i]
            cav_i = vp_cav[i]
            rel_i = w_release[b, i]
            valid_i = w_valid[b, i]
            pf_i = pf[b, i]
            moving = v_i >= V_STAND
            has_lead = dl_i < 0.5 * BIG
            rear_lead = front_i + dl_i
            vmin_i = BIG
            dl_stand = False
            dl_other = False
            y_i = False  # i halts for a vehicle it yields to
            if cav_i or c_impatience == 0.0:
                tc_i = vp_t_c[i]
            else:  # impatience: the critical gap shrinks while waiting, down to t_f (simulation.hdv)
                tc_i = max(vp_t_c[i] - c_impatience * w_t_wait[b, i], min(vp_t_f[i], vp_t_c[i]))
            # led: the leader is nearer than every halt line i can get, for IDM (g_lead <= g_line below)
            # and for the deadlock breaker (d_halt > d_lead): then of i's decisions only whether it yields
            # to someone counts, and the search stops at the first refusal
            n_q = tb_n_route_zones[ri]
            d_first = BIG
            for q in range(n_q if has_lead else 0):  # (without a leader nothing is led)
                z = ix(tb_route_zones[ri, q])
                d_hold = tb_own_hold[ri, z] - front_i
                d_first = min(d_first, d_hold if d_hold > 0 else tb_own_stop[ri, z] - front_i)
            led = has_lead and dl_i < d_first and d_first + (vp_s0[i] - vp_stop_margin[i]) >= dl_i * pf_i
            for q in range(n_q):
                if led and y_i:
                    break
                z = ix(tb_route_zones[ri, q])
                i_stop, i_target = tb_own_stop[ri, z], tb_own_target[ri, z]
                d_stop_i = i_stop - front_i
                d_hold = tb_own_hold[ri, z] - front_i
                d_line = d_hold if d_hold > 0 else d_stop_i
                if moving and y_i and vmin_i <= d_line:
                    continue  # it yields and halts no farther already: the zone changes nothing (the breaker counts standing vehicles only)
                before = d_stop_i > 0
                stop = False
                if before:
                    fu = has_lead and (rear_lead <= i_target) and (rear_lead >= i_stop - vp_length[i])
                    t_need = vp_t_f[i] if fu else tc_i
                    # (computed before the entries need it: its sqrt then overlaps their loads)
                    t_reach = _reach(v_i, d_stop_i, vp_a_reach[i])
                    tt = t_reach + t_need
                    for e in range(vp_ent_lo[i, q] if valid_i else 0, vp_ent_hi[i, q] if valid_i else 0):
                        j = ix(vp_ent_j[i, ix(e)])
                        d_stop_j = d_open[j, z]
                        if not d_stop_j == d_stop_j:
                            continue  # j has left the zone: not open
                        uj = ix(u[j])
                        if man_nc[m, i, j] or not tb_conflict_u[ri, uj, z]:
                            continue  # no conflict (or j on i's NC list)
                        if d_stop_j <= 0:  # j is inside
                            stop = True
                            dl_other = True
                            continue
                        if w_release[b, j] and not rel_i:
                            stop = True  # everyone in conflict with the breaker's pick waits for it (no gap)
                            dl_other = True
                            continue
                        rule = (tb_prio_u[ri, uj, z] and not man_priority[m, i, j]) or man_priority[m, j, i]
                        if not rule:
                            continue
                        v_j = w_v[b, j]
                        if cav_i:
                            # CAVs assume a prioritized vehicle may accelerate at a_reach from now (a standing one too)
                            acc = _earliest(d_stop_j, v_j, c_a_reach_cav, tb_v_cap[ix(route[j])]) >= tt
                        else:
                            acc = _accepts(d_stop_j * pf_i, v_judge[j], t_reach, t_need)
                        if not acc:
                            if v_j < V_STAND or (w_yields[b, j] and _can_stop(v_j, d_stop_j, vp_b[j])):
                                if rel_i:
                                    continue  # deadlock breaker: i goes, waiting vehicles wait
                                dl_stand = True
                            else:
                                dl_other = True
                            stop = True
                            y_i = True
                            if led or moving:
                                break  # the zone's other entries change nothing any more
                    # a t_min halt of a moving CAV that halts here or nearer already changes nothing
                    if not led and any_cav and cav_i and not (moving and (stop or vmin_i <= d_line)):
                        tm = man_t_min[m, i, z]
                        watched = watch_on and watch_watched[b, i, z]
                        # the earliest arrival is >= 0: the sqrt only where a t_min can bind (t < t_min) or is watched
                        if watched or t < tm:
                            thr = t + _earliest(d_stop_i, v_i, c_a_max_cav, tb_v_cap[ri])
                            # logged where the decision can change the step: unless another halt line
                            # here or nearer and another cause of waiting decide the same already
                            logged = watched and not (dl_other and (stop or vmin_i <= d_line))
                            if logged:
                                e_w = ix(watch_entry[b, i, z])
                                watch_thr[e_w, k] = thr
                                watch_halt[e_w, k] = thr < tm
                            if keep and watched:  # replayed for the reference's twins
                                r_thr[i, z] = thr
                                r_st[i, z] = 2 if logged else 1
                            if thr < tm:
                                stop = True
                                dl_other = True
                                if watched:
                                    watch_lo[b, i, z] = max(watch_lo[b, i, z], thr)
                            elif watched:
                                watch_hi[b, i, z] = min(watch_hi[b, i, z], thr)
                elif not led and v_i < V_STAND and d_stop_i >= -ENTRY_SLACK and rear[i] <= i_target:
                    # standing at the entry: wait for a vehicle in the zone that moves or is further in
                    for e in range(vp_ent_lo[i, q], vp_ent_hi[i, q]):
                        j = ix(vp_ent_j[i, e])
                        uj = ix(u[j])
                        if valid_i and w_valid[b, j] and tb_conflict_u[ri, uj, z] and not man_nc[m, i, j]:
                            d_stop_j = tb_stop_u[uj, z] - front[j]
                            inside = d_stop_j <= 0 and rear[j] <= tb_target_u[uj, z]
                            if inside and (w_v[b, j] >= V_STAND or d_stop_j < d_stop_i):
                                stop = True
                                dl_other = True
                if stop and d_line < vmin_i:
                    vmin_i = d_line
            d_halt[i] = vmin_i
            stuck[i] = dl_stand and not dl_other
            yields[i] = y_i
        if keep:
            for i in range(n):
                r_d_halt[i] = d_halt[i]
                r_stuck[i] = stuck[i]
                r_yields[i] = yields[i]
        if twin:
            # the clean vehicles' watched t_min decisions as ref logged them (lo, hi: b's own bounds)
            for i in range(n if watch_on else 0):
                if dirty[i]:
                    continue
                ri = ix(route[i])
                for q in range(tb_n_route_zones[ri]):
                    z = ix(tb_route_zones[ri, q])
                    st = r_st[i, z]  # (set only where watched in ref: clean, so in b too)
                    if st:
                        thr = r_thr[i, z]
                        tm = man_t_min[m, i, z]
                        if st == 2:
                            e_w = ix(watch_entry[b, i, z])
                            watch_thr[e_w, k] = thr
                            watch_halt[e_w, k] = thr < tm
                        if thr < tm:
                            watch_lo[b, i, z] = max(watch_lo[b, i, z], thr)
                        else:
                            watch_hi[b, i, z] = min(watch_hi[b, i, z], thr)
            same = True
            for di in range(n_dec):
                i = ix(dec[di])
                same = same and d_halt[i] == r_d_halt[i] and stuck[i] == r_stuck[i] and yields[i] == r_yields[i]
            if same:  # every decision as in ref: so is the rest of the step
                for i in range(n):
                    w_s[b, i] = w_s[ref, i]
                    w_v[b, i] = w_v[ref, i]
                    w_a[b, i] = w_a[ref, i]
                    w_t_slow[b, i] = w_t_slow[ref, i]
                    w_valid[b, i] = w_valid[ref, i]
                    w_yields[b, i] = w_yields[ref, i]
                    w_t_wait[b, i] = w_t_wait[ref, i]
                    w_release[b, i] = w_release[ref, i]
                    w_release_until[b, i] = w_release_until[ref, i]
                    w_n_deadlocks[b, i] = w_n_deadlocks[ref, i]
                    for r in range(n_buf):
                        w_a_buf[b, r, i] = w_a_buf[ref, r, i]
                cp_ref[b] = ref
                cp_k[b] = k
                continue
        for i in range(n):
            yields[i] = yields[i] and vp_known[i]
        # --- deadlock breaker: standing at its halt line only for standing vehicles it yields to
        # (per group: a run's breaker never waits for another run's vehicles)
        g_best, g_wait, g_any = work.g_best, work.g_wait, work.g_any
        for i in range(n):
            g = ix(vp_group[i])
            g_best[g] = -1
            g_wait[g] = -1.0
            g_any[g] = False
        for i in range(n):
            d_halt_i = d_halt[i]
            waiting = w_valid[b, i] and w_v[b, i] < V_STAND and d_halt_i <= c_deadlock_line and d_halt_i <= d_lead[i] and yields[i]
            t_wait_i = w_t_wait[b, i] + c_dt if waiting else 0.0
            w_t_wait[b, i] = t_wait_i
            stuck_i = stuck[i] and waiting
            stuck[i] = stuck_i
            g = ix(vp_group[i])
            g_any[g] = g_any[g] or w_release[b, i]
            if stuck_i and t_wait_i > g_wait[g]:
                g_wait[g] = t_wait_i
                g_best[g] = i
        for i in range(n):
            g = ix(vp_group[i])
            kbest = g_best[g]
            if kbest == i and not g_any[g] and g_wait[g] > c_deadlock_wait:
                w_release[b, kbest] = True  # the longest wait; ties: the lowest slot
                w_release_until[b, kbest] = t + c_deadlock_release
                w_n_deadlocks[b, kbest] += 1
        # --- accelerations (IDM toward the nearer of halt line and leader) and ballistic integration
        row = ix(k % n_buf)
        da = c_jerk_max * c_dt
        m_grid = tb_grid_vmax.shape[1]
        for i in range(n):
            ri = ix(route[i])
            s0_i = vp_s0[i]
            dl_i = d_lead[i]
            g_line = d_halt[i] + (s0_i - vp_stop_margin[i])
            g_lead = dl_i * pf[b, i]
            use_line = g_line < g_lead
            gap = g_line if use_line else g_lead
            vl = 0.0 if (use_line or not dl_i < 0.5 * BIG) else w_v[b, ix(jl[i])]
            gi = min(max(np.rint(w_s[b, i] / tb_ds), 0.0), m_grid - 1.0)
            v0 = vp_speed_factor[i] * tb_grid_vmax[ri, ix(int(gi))]
            own = not vp_external[i] or vp_known[i]  # an unknown external slot's own command is not computed
            w_a_buf[b, row, i] = _idm(w_v[b, i], v0, gap, vl, vp_a[i], vp_b[i], vp_T[i], s0_i, vp_b_max[i]) if own else 0.0
        for i in range(n):
            valid_i = w_valid[b, i]
            if vp_external[i]:
                ai = w_a_ext[b, i]
            elif vp_cav[i]:
                a_i = w_a[b, i]
                x = min(max(w_a_buf[b, row, i], a_i - da), a_i + da)
                ai = min(max(x, -c_b_max_cav), c_a_max_cav)
            else:
                ai = w_a_buf[b, ix((k - vp_lag[i]) % n_buf), i]
            ai = ai * (1.0 if valid_i else 0.0)
            w_a[b, i] = ai
            d_s, vn = _ballistic(w_v[b, i], ai, c_dt)
            sn = w_s[b, i] + d_s
            w_t_slow[b, i] = w_t_slow[b, i] + c_dt if vn < c_slow_speed else 0.0
            if valid_i:
                w_s[b, i] = sn
                w_v[b, i] = vn
            else:
                w_v[b, i] = 0.0
        # --- the breaker's pick goes until its front is over the stop line of its last zone
        for i in range(n):
            if w_release[b, i]:
                past_all = True
                ri = ix(route[i])
                for q in range(tb_n_route_zones[ri]):
                    if not (w_s[b, i] + hl[i] >= tb_own_stop[ri, ix(tb_route_zones[ri, q])]):
                        past_all = False
                w_release[b, i] = (not past_all) and (t < w_release_until[b, i]) and w_valid[b, i]
        for i in range(n):
            w_yields[b, i] = yields[i]


@njit(cache=True, inline="always")
def share_world(w: World, src: int) -> None:
    """Every world of w takes the state of world src (all fields of `World`), in place."""
    for b in range(w.s.shape[0]):
        if b == src:
            continue
        w.s[b] = w.s[src]
        w.v[b] = w.v[src]
        w.a[b] = w.a[src]
        w.t_slow[b] = w.t_slow[src]
        w.valid[b] = w.valid[src]
        w.yields[b] = w.yields[src]
        w.t_wait[b] = w.t_wait[src]
        w.release[b] = w.release[src]
        w.release_until[b] = w.release_until[src]
        w.region[b] = w.region[src]
        w.a_buf[b] = w.a_buf[src]
        w.n_deadlocks[b] = w.n_deadlocks[src]
        w.a_ext[b] = w.a_ext[src]
        w.lead[b] = w.lead[src]
