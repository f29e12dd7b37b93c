"""The step engine of `predict`: B candidate priority sets rolled out with THE step of the simulator.

Every candidate is one world of `coopcli.scene.step` (leading axis B). CAVs are driven by exactly
the controller they run (`WorldModel.cav`) with the constraints the candidate would send them: the
pairs of the set, the NC lists, and t_min at the yielding CAV's stop line = the prioritized CAV's
exit time of the zone (what `planning.constraints.constraints_of` sends). HDVs are driven by the same
step with the prediction driver's IDM and gap-rule parameters on their assumed route (no noise, no
reaction time), or, with a learned driver, as external slots whose acceleration before every step
is the driver's command in that world's state (`LearnedHDVs`, `rollout_numba.commands`). Until the
plan is received (`n_keep` steps: the latency) the previous maneuver applies. Perception tables are
refreshed every planner period and when a vehicle leaves the scene, as in the simulator.

t_min depends on the exit times it produces, so the rollout is repeated: pass 1 applies the t_min
of the maneuver in force where a yielding CAV keeps exactly its partners of the previous set in a
zone (what the previous prediction found), and holds it at its line until its partner has left the
zone elsewhere; every further pass uses the exit times of the pass before as t_min (only candidates
whose t_min changed, or that held a CAV, are rolled out again), at most `max_passes` times. A
candidate whose new t_min leave every t_min decision of its pass as it was (`scene.step.TMinWatch`,
compiled roll only) is done: the next pass would roll out the same and find the same exits, so it
has converged with the new t_min, bit for bit what that pass would return. Conversely, a pass
(not the last) stops stepping a candidate once its next pass is certain and its partners' exit
times are all known (`early_stop`, compiled roll only): the rest of that pass would be overwritten.
And a further pass starts a candidate at the last mark before the first step whose t_min decision
can flip under its new t_min (`restart`, compiled roll only): up to there it would step as the pass
before did, whose samples it keeps. The passes roll in place on the B candidates' records, all of
them in one compiled call (`fixed_point`: numba types and unboxes the records once per prediction,
not once per pass and call).
The t_min a pass *used* is returned with it: the plan sends exactly those, so the CAVs reproduce the
final pass whether or not the iteration converged (converged: t_min equals the partner's predicted
exit, the tightest feasible order).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from coopcli.compiled import njit

from coopcli.models.gap_acceptance import GapAcceptanceParams, RuleGapAcceptance
from coopcli.models.idm import IDM, IDMParams
from coopcli.models.protocol import Driver, DriverModel
from coopcli.prediction import rollout_numba
from coopcli.prediction import early_stop as stops
from coopcli.prediction.early_stop import (EarlyStop, early_stop, for_pass, freeze, next_pass_certain, stop_record,
                                         track_exits)
from coopcli.prediction.passes import begin_pass, first_rows, first_rows_numpy, settle, settle_numpy
from coopcli.prediction.rollout_numba import LearnedDriver, LearnedScene, Scratch, commands
from coopcli.scene.constraints import pair_rows
from coopcli.scene.index import SceneIndex
from coopcli.scene.interactions import Interactions, build_interactions
from coopcli.scene.perception import StepTables, step_tables
from coopcli.scene.state import SceneState
from coopcli.prediction.restart import Marks, is_mark, marks, resume, take
from coopcli.scene.step import (Maneuver, StepConsts, TMinWatch, VehicleParams, World, ix, new_work, new_world,
                               no_watch, refresh_groups, refresh_regions, same_bits, share_world, step_worlds,
                               world_copies)
from coopcli.scene.step_numpy import refresh_numpy, step_numpy
from coopcli.scene.world import HDVValues, WorldModel, batched_params, leave_lines, step_consts, vehicle_params

GONE = 1e9  # [m] where a learned HDV's command sees a vehicle that left the scene (past every line)
MAX_PASSES = 4  # rollouts of a candidate at most (pass 1: held until the partner left; then t_min)


class LearnedHDVs(NamedTuple):
    """The HDVs a learned driver moves: external slots of the step whose acceleration is the driver's
    `rollout_numba.commands` in each world's state (what `predict`'s features engine computes for
    them). on: any; ext (N,) bool the slots it drives; scene, driver, work its records; held / ask
    (C, N, 1) bool their conflict entries (sets pair only CAVs: none held; ask: the map's rule);
    s32, v32, a32, vm32 (N,) float32 work arrays (the command reads a world's state in float32).
    The memo of `_learned_commands`: reads (R, N) int the vehicles whose s, v vehicle i's command
    reads (itself, its leader and conflict candidates, padding included); seen_s, seen_v (N,) int32
    the bits of s32, v32 last evaluated; seen (1,) bool: they are set; moved, todo (N,) bool work."""

    on: bool
    ext: np.ndarray
    scene: LearnedScene
    driver: LearnedDriver
    work: Scratch
    held: np.ndarray
    ask: np.ndarray
    s32: np.ndarray
    v32: np.ndarray
    a32: np.ndarray
    vm32: np.ndarray
    reads: np.ndarray
    seen_s: np.ndarray
    seen_v: np.ndarray
    seen: np.ndarray
    moved: np.ndarray
    todo: np.ndarray


@njit(cache=True, inline="always")
def _learned_commands(lrn: LearnedHDVs, w: World, worlds: np.ndarray, b_n: int) -> None:
    """w.a_ext of the learned HDVs of the worlds worlds[:b_n] from their state now.

    Memoised: `commands` is a pure function of the s, v (float32) of the vehicles lrn.reads[:, i]
    (held, ask and the scene are fixed per rollout), so where those are bit for bit the ones last
    evaluated (the previous world, or the last of the previous call) a32[i] is already its command
    and only the other vehicles are evaluated. Candidates differ in a few CAV pairs: most HDVs see
    the same state in most worlds (~97 % of the forward passes at B = 100, bench/prediction.py)."""
    n = w.s.shape[1]
    s32, v32, a32, ext, reads = lrn.s32, lrn.v32, lrn.a32, lrn.ext, lrn.reads
    s_bits, v_bits = s32.view(np.int32), v32.view(np.int32)
    seen_s, seen_v, moved, todo = lrn.seen_s, lrn.seen_v, lrn.moved, lrn.todo
    for wb in range(b_n):
        b = worlds[wb]
        for i in range(n):  # a vehicle that left the scene is nobody's leader or conflict any more
            s32[i] = w.s[b, i] if w.valid[b, i] else GONE
            v32[i] = w.v[b, i]
            moved[i] = not lrn.seen[0] or s_bits[i] != seen_s[i] or v_bits[i] != seen_v[i]
            seen_s[i] = s_bits[i]
            seen_v[i] = v_bits[i]
        lrn.seen[0] = True
        for i in range(n):
            todo[i] = False
            if ext[i]:
                for r in range(reads.shape[0]):
                    if moved[reads[r, i]]:
                        todo[i] = True
                        break
        commands(lrn.scene, lrn.driver, lrn.work, s32, v32, lrn.held, lrn.ask, 0, todo, a32, lrn.vm32)
        for i in range(n):
            if ext[i]:
                w.a_ext[b, i] = a32[i]


def _leave(vp: VehicleParams, w: World, gone: np.ndarray, gone_v: np.ndarray, b: int, left: np.ndarray) -> bool:
    """Vehicles of world b past their scene exit leave (as in the simulator): no longer in the
    scene for the others, on at their speed now (gone_v), marked in left (N,); True if any left."""
    out = False
    for i in range(w.s.shape[1]):
        if w.valid[b, i] and w.s[b, i] > vp.s_leave[i]:
            w.valid[b, i] = False
            gone[b, i] = True
            gone_v[b, i] = w.v[b, i]
            left[i] = True
            out = True
    return out


_leave_jit = njit(cache=True, inline="always")(_leave)


@njit(cache=True, inline="always")
def _hold_dynamic(w: World, vp: VehicleParams, tb: StepTables, man: Maneuver, dyn: np.ndarray) -> None:
    """Pass 1: t_min = +inf at (row, j, z) while a partner i of the pair (row, i, j, z) has not left
    zone z (rear past its target line), -inf after. dyn (P, 4) int rows sorted by (row, j, z)."""
    for p in range(dyn.shape[0]):
        man.t_min[dyn[p, 0], dyn[p, 2], dyn[p, 3]] = -np.inf
    for p in range(dyn.shape[0]):
        r, i, j, z = dyn[p, 0], dyn[p, 1], dyn[p, 2], dyn[p, 3]
        b = r - 1
        if w.s[b, i] - vp.hl[i] <= tb.own_target[vp.route[i], z]:
            man.t_min[r, j, z] = np.inf


def _roll(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, n_keep: int, n_t: int,
          period: int, dyn: np.ndarray, lrn: LearnedHDVs, watch: TMinWatch, es: EarlyStop, start: np.ndarray,
          mk: Marks, s_out: np.ndarray, v_out: np.ndarray, a_out: np.ndarray, vmax_out: np.ndarray) -> None:
    """The time loop (numba-compiled below; `roll_numpy` is the same loop with the numpy step);
    records s, v, v_max (B, N, T+1) and a (B, N, T) (the layout of `Prediction`). The B worlds start as one
    state (`new_world`): while the previous maneuver applies (k < n_keep) they are one world, stepped once.
    lrn: the HDVs a learned driver moves (their accelerations set before every step); watch: the t_min
    decisions recorded from step n_keep on (`scene.step.TMinWatch`, worlds as candidates; before, the
    worlds act on the previous maneuver's row); es: when a world's next pass is certain, it is stepped
    no further (`early_stop`; es.k_stop: where); start (B,): world b is rolled from sample start[b] on
    (-1: not at all; > 0: from its state marked there by the pass before, whose samples before it it
    keeps, `restart`); mk: the marks taken (and those resumed from)."""
    # arrays as locals (loads hoisted out of the loops)
    w_a = w.a
    w_s = w.s
    w_v = w.v
    vp_route = vp.route
    tb_ds = tb.ds
    tb_grid_vmax = tb.grid_vmax
    b_n, n = w_s.shape
    mrow = np.zeros(b_n, dtype=np.intp)
    pf = np.ones((b_n, n))
    gone_v = np.zeros((b_n, n))
    gone = np.zeros((b_n, n), dtype=np.bool_)
    left = np.zeros(n, dtype=np.bool_)
    m_grid = tb_grid_vmax.shape[1]
    work = new_work(n, tb.target_u.shape[1], b_n, True)  # (the loop below keeps StepWork.trust's promise)
    idle = no_watch()
    worlds = np.zeros(b_n, dtype=np.intp)  # the worlds stepped (worlds[:b_on], ascending)
    b_on = 0
    k_first = n_t + 1
    for b in range(b_n):
        if start[b] == 0:
            worlds[b_on] = b
            b_on += 1
            refresh_regions(tb, vp, w, b)
        if start[b] >= 0:
            k_first = min(k_first, start[b])
    for k in range(k_first, n_t + 1):
        if k > 0:  # worlds restarting here take the state marked there (their samples before it are kept)
            b_was = b_on
            for b in range(b_n):
                if start[b] == k:
                    resume(mk, w, gone, gone_v, b, k)
                    if es.on:
                        for q in range(k):
                            track_exits(es, s_out, v_out, b, q, n_t, c.dt)
                    worlds[b_on] = b
                    b_on += 1
            if b_on > b_was:
                worlds[:b_on] = np.sort(worlds[:b_on])
        if is_mark(mk, k):
            for wb in range(b_on):
                take(mk, w, gone, gone_v, worlds[wb], k)
        for wb in range(b_on):
            b = ix(worlds[wb])
            for i in range(n):
                s_i = w_s[b, i]
                s_out[b, i, k] = s_i
                v_out[b, i, k] = gone_v[b, i] if gone[b, i] else w_v[b, i]
                gi = min(max(np.rint(s_i / tb_ds), 0.0), m_grid - 1.0)
                vmax_out[b, i, k] = tb_grid_vmax[ix(vp_route[i]), ix(int(gi))]
            if es.on:
                track_exits(es, s_out, v_out, b, k, n_t, c.dt)
        if k == n_t:
            break
        if es.on and k >= n_keep:  # (while the worlds are one, the first carries them all)
            kept = 0
            for wb in range(b_on):
                b = worlds[wb]
                if next_pass_certain(es, watch, man, b):
                    es.k_stop[b] = k
                    freeze(s_out, v_out, a_out, vmax_out, b, k)
                else:
                    worlds[kept] = b
                    kept += 1
            b_on = kept
        if k > 0 and k % period == 0:
            for wb in range(b_on):
                refresh_regions(tb, vp, w, worlds[wb])
        for b in range(b_n):
            mrow[b] = 0 if k < n_keep else b + 1
        if dyn.shape[0]:
            _hold_dynamic(w, vp, tb, man, dyn)
        b_step = min(b_on, 1) if k < n_keep else b_on  # worlds stepped: one while they are one world
        if lrn.on:
            _learned_commands(lrn, w, worlds, b_step)
        step_worlds(tb, vp, c, w, man, mrow, pf, k * c.dt, k, worlds, b_step, work, watch if k >= n_keep else idle)
        if k < n_keep and b_on:
            share_world(w, worlds[0])
            for wb in range(1, b_on):  # copies of the first world (StepWork.cp_ref)
                work.cp_ref[worlds[wb]] = worlds[0]
                work.cp_k[worlds[wb]] = k
        for wb in range(b_on):
            # a copy whose vehicles beyond the scene go on at another speed than its reference's is none
            b = ix(worlds[wb])
            if work.cp_k[b] == k:
                g = ix(work.cp_ref[b])
                for i in range(n):
                    if gone[b, i] != gone[g, i] or (gone[b, i] and not same_bits(gone_v[b, i], gone_v[g, i])):
                        work.cp_k[b] = -1
                        break
        for wb in range(b_on):
            b = ix(worlds[wb])
            for i in range(n):
                a_out[b, i, k] = w_a[b, i]
                if gone[b, i]:
                    w_s[b, i] += gone_v[b, i] * c.dt  # beyond the scene: on at its leaving speed
                    a_out[b, i, k] = 0.0
            if _leave_jit(vp, w, gone, gone_v, b, left):
                refresh_groups(tb, vp, w, b, left)
                left[:] = False


roll = njit(cache=True)(_roll)


def roll_numpy(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, n_keep: int, n_t: int,
               period: int, dyn: np.ndarray, lrn: LearnedHDVs, watch: TMinWatch, es: EarlyStop, start: np.ndarray,
               mk: Marks, s_out: np.ndarray, v_out: np.ndarray, a_out: np.ndarray, vmax_out: np.ndarray) -> None:
    """`roll` with the numpy reference step (the worlds rolled as arrays; the loop is over time); the
    learned HDVs' accelerations by `rollout.NumpyCommands` (lrn.work holds it); watch, es, mk: unused
    (the numpy step records nothing, every pass runs to the end from sample 0: start 0 or -1)."""
    if np.any(start > 0):
        raise ValueError("the numpy roll restarts no world: start must be 0 or -1")
    sel = np.nonzero(start == 0)[0]
    if len(sel) == len(start):
        _roll_numpy(tb, vp, c, w, man, n_keep, n_t, period, dyn, lrn, s_out, v_out, a_out, vmax_out)
        return
    pos = np.full(len(start), -1, dtype=np.intp)
    pos[sel] = np.arange(len(sel))
    mine = pos[dyn[:, 0] - 1] >= 0
    dyn_sel = np.concatenate([pos[dyn[mine, 0] - 1, None] + 1, dyn[mine, 1:]], axis=1)
    rows = np.concatenate([[0], sel + 1])
    outs = [x[sel] for x in (s_out, v_out, a_out, vmax_out)]
    _roll_numpy(tb, vp, c, World(*(x[sel] for x in w)), Maneuver(*(x[rows] for x in man)), n_keep, n_t, period,
                dyn_sel, lrn, *outs)
    for x, y in zip((s_out, v_out, a_out, vmax_out), outs):
        x[sel] = y


def _roll_numpy(tb: StepTables, vp: VehicleParams, c: StepConsts, w: World, man: Maneuver, n_keep: int, n_t: int,
                period: int, dyn: np.ndarray, lrn: LearnedHDVs, s_out: np.ndarray, v_out: np.ndarray,
                a_out: np.ndarray, vmax_out: np.ndarray) -> None:
    """`roll_numpy` of every world of w."""
    b_n, n = w.s.shape
    gone_v = np.zeros((b_n, n))
    gone = np.zeros((b_n, n), dtype=bool)
    pf = np.ones((b_n, n))
    m_grid = tb.grid_vmax.shape[1]
    for b in range(b_n):
        refresh_numpy(tb, vp, w, b)
    for k in range(n_t + 1):
        s_out[:, :, k] = w.s
        v_out[:, :, k] = np.where(gone, gone_v, w.v)
        vmax_out[:, :, k] = tb.grid_vmax[vp.route, np.clip(np.rint(w.s / tb.ds), 0, m_grid - 1).astype(np.intp)]
        if k == n_t:
            break
        if k > 0 and k % period == 0:
            for b in range(b_n):
                refresh_numpy(tb, vp, w, b)
        mrow = np.zeros(b_n, dtype=np.intp) if k < n_keep else np.arange(1, b_n + 1)
        if len(dyn):
            man.t_min[dyn[:, 0], dyn[:, 2], dyn[:, 3]] = -np.inf
            r, i, j, z = dyn.T
            held = w.s[r - 1, i] - vp.hl[i] <= tb.own_target[vp.route[i], z]
            man.t_min[r[held], j[held], z[held]] = np.inf
        if lrn.on:
            s_seen = np.where(w.valid, w.s, GONE).T.astype(np.float32)
            acc, _ = lrn.work(s_seen, w.v.T.astype(np.float32), lrn.held, lrn.ask)
            w.a_ext[:] = np.where(lrn.ext, acc.T, 0.0)
        step_numpy(tb, vp, c, w, man, mrow, pf, k * c.dt, k)
        a_out[:, :, k] = np.where(gone, 0.0, w.a)
        w.s[:] = np.where(gone, w.s + gone_v * c.dt, w.s)
        leave = w.valid & (w.s > vp.s_leave)
        if leave.any():
            gone_v[leave] = w.v[leave]
            gone |= leave
            w.valid[:] &= ~leave
            for b, i in zip(*np.nonzero(leave)):  # its own run's slots (`step.refresh_groups`)
                run = np.nonzero(vp.group == vp.group[i])[0]
                refresh_numpy(tb, vp, w, b, run[0], run[-1] + 1)


def rollout_step(idx: SceneIndex, state: SceneState, route: np.ndarray, s0_route: np.ndarray,
                 inter: Interactions | None, driver: DriverModel, cand: np.ndarray,
                 prev: np.ndarray, prev_t_min: np.ndarray | None, prev_nc: np.ndarray | None, world: WorldModel,
                 n_t: int, n_keep: int, dt: float, *, compiled: bool = True, learned: bool = False,
                 max_passes: int = MAX_PASSES, scenes: Sequence[slice] | None = None) -> tuple[np.ndarray, ...]:
    """s, v, v_max (T+1, N, B), a (T, N, B) of the B candidates cand (B, N, N) and the t_min (B, N, Z)
    [s] the CAVs honoured (see the module docstring). route, s0_route (N,): the routes predicted on
    and the positions on them (`assumed_routes`); inter: the neighbour lists (learned only, else
    None). prev (N, N): the previous set, with prev_t_min (N, Z) [s] relative to now and prev_nc
    (N, N), applied for the first n_keep steps. learned: the HDVs follow the driver's own command
    (`rollout_numba.commands`; compiled: a driver it `supports`) as external slots of the step; else
    the driver is IDM + rule and the step drives them itself. scenes: the slots hold several independent
    scenes, these consecutive blocks (`prediction.joined`): no vehicle sees another scene's, the deadlock
    breaker picks per scene (IDM + rule only; default: one scene)."""
    tb = step_tables(idx)
    b_n, n = cand.shape[0], state.n
    n_z = tb.own_stop.shape[1]
    valid = state.valid
    cav = state.is_cav & valid
    acc_m, gap_m = getattr(driver, "acc", None), getattr(driver, "gap", None)
    # learned HDVs take no IDM or rule value from here (they are external), only the step's bookkeeping does
    idm = acc_m.params if type(acc_m) is IDM else DEFAULT_IDM
    gap = gap_m.params if type(gap_m) is RuleGapAcceptance else DEFAULT_GAP
    ext = ~cav & valid if learned else np.zeros(n, dtype=bool)
    if scenes is None:
        vp = _vehicle_params(idx, tb, world, idm, gap, cav, route, state.length, ext)
    else:
        if learned:
            raise ValueError("rollout_step joins scenes with the IDM + rule driver only")
        vp = _batched_params([_vehicle_params(idx, tb, world, idm, gap, cav[b], route[b], state.length[b], ext[b])
                              for b in scenes])
    lrn = _learned_hdvs(idx, state, inter, driver if learned else None, ext, compiled)
    consts = step_consts(world, dt, v_floor=gap.v_floor_major)
    period = max(int(round(world.perception_period / dt)), 1)
    s0 = np.where(valid, np.where(cav, state.s, s0_route), 0.0).astype(np.float64)
    v0 = np.where(valid, state.v, 0.0).astype(np.float64)
    a0 = np.where(cav, state.a, 0.0).astype(np.float64)
    nc = state.nc if prev_nc is None else np.asarray(prev_nc, dtype=bool)
    tm_prev = np.full((n, n_z), -np.inf) if prev_t_min is None else np.ascontiguousarray(prev_t_min, dtype=np.float64)
    bb, ii, jj, _, zz = pair_rows(idx, state, cand)  # by world (bb ascending)
    hl = 0.5 * state.length
    shift = -hl.astype(np.float64)
    t = np.arange(n_t + 1) * dt
    cand = np.ascontiguousarray(cand)
    t_slow = np.ascontiguousarray(state.t_slow, dtype=np.float64)
    prev = np.ascontiguousarray(prev)
    valid = np.ascontiguousarray(valid, dtype=bool)
    if compiled:
        s_b, v_b, vm_b, a_b, t_used = fixed_point(
            tb, vp, consts, lrn, int(stops.EARLY_STOP_MIN), n_keep, n_t, period, max_passes, s0, v0, a0, valid, t_slow,
            prev, cand, np.ascontiguousarray(nc, dtype=bool), np.ascontiguousarray(state.nc, dtype=bool), tm_prev, bb,
            ii, jj, zz, idx.rz_valid, idx.rz_zone, idx.rz_target, np.ascontiguousarray(route, dtype=np.intp), shift, t)
    else:
        line = exit_lines(idx, route, valid, n_z)
        s_b, v_b, vm_b, a_b, t_used = _fixed_point_numpy(tb, vp, consts, lrn, n_keep, n_t, period, max_passes, s0, v0,
                                                         a0, valid, t_slow, prev, cand, nc, state.nc, tm_prev, bb, ii,
                                                         jj, zz, line, shift, t)
    # (T(+1), N, B), the layout of `predict`, as views of the (B, N, T(+1)) records (Prediction's)
    s_o, v_o, a_o, vm_o = (x.transpose(2, 1, 0) for x in (s_b, v_b, a_b, vm_b))
    return s_o, v_o, vm_o, a_o, t_used


def _fixed_point(tb: StepTables, vp: VehicleParams, c: StepConsts, lrn: LearnedHDVs, min_slots: int, n_keep: int,
                 n_t: int, period: int, max_passes: int, s0: np.ndarray, v0: np.ndarray, a0: np.ndarray,
                 valid: np.ndarray, t_slow: np.ndarray, prev: np.ndarray, cand: np.ndarray, nc_prev: np.ndarray,
                 nc: np.ndarray, tm_prev: np.ndarray, bb: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray,
                 rz_valid: np.ndarray, rz_zone: np.ndarray, rz_target: np.ndarray, route: np.ndarray, shift: np.ndarray,
                 t: np.ndarray) -> tuple[np.ndarray, ...]:
    """The passes of `rollout_step` (numba-compiled below: one call per prediction, the records made
    inside; `_fixed_point_numpy` is the same loop with the numpy roll): s, v, v_max (B, N, T+1), a
    (B, N, T) of the candidates cand (B, N, N) and the t_min (B, N, Z) [s] they honoured. The scene
    s0, v0, a0, t_slow, valid (N,); the previous maneuver prev, nc_prev (N, N), tm_prev (N, Z) [s];
    the candidates' NC lists nc (N, N); their pair rows bb (ascending), ii, jj, zz (R,) (`pair_rows`);
    the map's rz_valid, rz_zone, rz_target and the routes route (N,) (`exit_lines`), whose lines the
    exits cross at shift (N,) [m]; sample times t (T+1,) [s]; min_slots: `early_stop`'s limit."""
    b_n, n = cand.shape[0], cand.shape[1]
    n_z = tm_prev.shape[1]
    line = _exit_lines(rz_valid, rz_zone, rz_target, route, valid, max(n_z, 1))
    es_all = stop_record(max_passes > 1, b_n, bb, ii, jj, zz, line, shift, t, c.a_max_cav, n_t, min_slots)
    # first guess: where a yielding CAV keeps exactly its partners of the previous set in a zone, the
    # t_min it honours now (the previous prediction's exit times); elsewhere held until the partner left
    row_off, watched, entry, lo, hi, thr, halt, t_in, dyn, held = first_rows(bb, ii, jj, zz, prev, tm_prev, b_n, n_t)
    # the records of every pass: the worlds are the B candidates, each pass rolls (and overwrites) some of them
    s_b = np.empty((b_n, n, n_t + 1))
    v_b = np.empty((b_n, n, n_t + 1))
    vm_b = np.empty((b_n, n, n_t + 1))
    a_b = np.empty((b_n, n, n_t))
    priority = np.empty((b_n + 1, n, n), dtype=np.bool_)
    priority[0] = prev
    priority[1:] = cand
    m_nc = np.empty((b_n + 1, n, n), dtype=np.bool_)
    m_nc[0] = nc_prev
    m_nc[1:] = nc
    t_min = np.full((b_n + 1, n, n_z), -np.inf)
    t_min[0] = tm_prev
    man = Maneuver(priority, m_nc, t_min)
    watch = TMinWatch(True, watched, lo, hi, entry, thr, halt)
    mk = marks(max_passes > 1, b_n, n, n_keep, n_t)
    k_last = np.full(b_n, n_t, dtype=np.intp)  # the last sample each candidate's last pass recorded
    w = world_copies(b_n, s0, v0, a0, valid, 1, t_slow)  # the worlds of every pass (`passes.begin_pass`)
    w0 = world_copies(1, s0, v0, a0, valid, 1, t_slow)  # their state before a pass after the first
    on = np.empty(b_n, dtype=np.intp)
    no_dyn = np.zeros((0, 4), dtype=np.intp)
    not_held = np.zeros(b_n, dtype=np.bool_)
    t_used = np.empty_like(t_in)
    sel = np.arange(b_n)
    for p in range(1, max(max_passes, 1) + 1):
        # pass p rolls candidates sel (ascending): pass 1 every one from 0 with the rows dyn held until
        # the partner has left; a further pass with no rows held, each from the mark where it can first
        # differ from its pass before (`restart`); a pass not the last stops a candidate whose next pass
        # is certain (`early_stop`)
        first = p == 1
        p_dyn = dyn if first else no_dyn
        p_held = held if first else not_held
        n_rows = begin_pass(w, w0, not first, man, t_in, on, sel, not first and mk.on, watch, mk.k0, mk.every, k_last,
                            es_all, p_held, row_off)
        es = for_pass(es_all, p >= max_passes, len(sel), n, n_rows)
        roll(tb, vp, c, w, man, n_keep, n_t, period, p_dyn, lrn, watch, es, on, mk, s_b, v_b, a_b, vm_b)
        k_last[sel] = es.k_stop[sel]
        # t_in becomes the t_next of each candidate's pass, t_used the t_min it used (a candidate whose
        # decisions t_next leaves as they were is done: the next pass would roll out the same and find the
        # same exits; it converged, with t_next as the t_min used)
        sel = settle(s_b, sel, line, shift, t, row_off, ii, jj, zz, watch, p < max_passes, p_held, t_in, t_used)
        if not len(sel):
            break
    return s_b, v_b, vm_b, a_b, t_used


fixed_point = njit(cache=True)(_fixed_point)


def _fixed_point_numpy(tb: StepTables, vp: VehicleParams, c: StepConsts, lrn: LearnedHDVs, n_keep: int, n_t: int,
                       period: int, max_passes: int, s0: np.ndarray, v0: np.ndarray, a0: np.ndarray, valid: np.ndarray,
                       t_slow: np.ndarray, prev: np.ndarray, cand: np.ndarray, nc_prev: np.ndarray, nc: np.ndarray,
                       tm_prev: np.ndarray, bb: np.ndarray, ii: np.ndarray, jj: np.ndarray, zz: np.ndarray,
                       line: np.ndarray, shift: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """`fixed_point` with the numpy roll and reference tables (no watch, marks or early stop: every
    pass rolls its candidates from 0 to the end)."""
    b_n, n = cand.shape[0], cand.shape[1]
    n_z = tm_prev.shape[1]
    row_off, watched, entry, lo, hi, thr, halt, t_in, dyn, held = first_rows_numpy(bb, ii, jj, zz, prev, tm_prev,
                                                                                   b_n, n_t)
    s_b, v_b, vm_b = (np.empty((b_n, n, n_t + 1)) for _ in range(3))
    a_b = np.empty((b_n, n, n_t))
    man = Maneuver(priority=np.concatenate([prev[None], cand]), nc=np.empty((b_n + 1, n, n), dtype=bool),
                   t_min=np.full((b_n + 1, n, n_z), -np.inf))
    man.nc[0] = nc_prev
    man.nc[1:] = nc
    man.t_min[0] = tm_prev
    watch = TMinWatch(on=False, watched=watched, lo=lo, hi=hi, entry=entry, thr=thr, halt=halt)
    mk = marks(False, b_n, n, n_keep, n_t)
    es_all = early_stop(False, b_n, bb, ii, jj, zz, line, shift, t, c.a_max_cav, n_t)
    k_last = np.full(b_n, n_t, dtype=np.intp)
    w = new_world(b_n, s0, v0, a0, valid, 1, t_slow)
    w0 = new_world(1, s0, v0, a0, valid, 1, t_slow)
    on = np.empty(b_n, dtype=np.intp)
    no_dyn = np.zeros((0, 4), dtype=np.intp)
    not_held = np.zeros(b_n, dtype=bool)
    t_used = np.empty_like(t_in)
    sel = np.arange(b_n)
    for p in range(1, max(max_passes, 1) + 1):
        first = p == 1
        p_dyn = dyn if first else no_dyn
        p_held = held if first else not_held
        begin_pass(w, w0, not first, man, t_in, on, sel, False, watch, mk.k0, mk.every, k_last, es_all, p_held, row_off)
        roll_numpy(tb, vp, c, w, man, n_keep, n_t, period, p_dyn, lrn, watch, es_all, on, mk, s_b, v_b, a_b, vm_b)
        sel = settle_numpy(s_b, sel, line, shift, t, row_off, ii, jj, zz, watch, p < max_passes, p_held, t_in, t_used)
        if not len(sel):
            break
    return s_b, v_b, vm_b, a_b, t_used


DEFAULT_IDM = IDM().params  # the step's values for HDVs a learned driver moves (unused but for bookkeeping)
DEFAULT_GAP = RuleGapAcceptance().params
# vehicle parameter records remembered (oldest dropped first): a batch of runs (`simulate_runs`) predicts
# its runs' scenes in turn, each for as long as no vehicle enters or leaves it
VP_CACHE = 64
_VP: dict[tuple, tuple[StepTables, VehicleParams]] = {}


def _vehicle_params(idx: SceneIndex, tb: StepTables, world: WorldModel, idm: IDMParams, gap: GapAcceptanceParams,
                    cav: np.ndarray, route: np.ndarray, length: np.ndarray, ext: np.ndarray) -> VehicleParams:
    """`vehicle_params` of a prediction on map idx (tables tb) with the HDVs' idm and gap values (no
    reaction lag, leaving world.exit_margin past the exit), read-only. The planner predicts scenes
    whose kinds, routes and lengths change only when a vehicle enters, so the record (its neighbour
    lists above all) is remembered for the last few, keyed on the values it is built from."""
    arrays = (cav, route, length, ext)
    key = (world.cav, world.exit_margin, idm, gap) + tuple(a.dtype.char for a in arrays) + tuple(a.tobytes() for a in arrays)
    hit = _VP.get(key)
    if hit is None or hit[0] is not tb:
        if len(_VP) >= VP_CACHE:
            _VP.pop(next(iter(_VP)))
        hdv = HDVValues(a=idm.a, b=idm.b, T=idm.T, s0=idm.s0, b_max=idm.b_max, stop_margin=idm.stop_margin,
                        speed_factor=1.0, t_c=gap.critical_gap, t_f=gap.follow_up, a_reach=gap.a_reach)
        s_leave = leave_lines(idx, world.exit_margin)[route]
        hit = (tb, vehicle_params(cav, world.cav, hdv, route, length, np.zeros(len(route), dtype=np.intp), s_leave, tb,
                                  external=ext))
        _VP[key] = hit
    return hit[1]


_JOINED: dict[tuple[int, ...], tuple[tuple[VehicleParams, ...], VehicleParams]] = {}


def _batched_params(vps: list[VehicleParams]) -> VehicleParams:
    """`batched_params` of the records vps (`_vehicle_params`' read-only records), the last few joins
    remembered: the joined runs' records stay the same objects for as long as no vehicle enters or
    leaves their scenes (about half of a batch's joined asks join what the ask before joined)."""
    key = tuple(id(vp) for vp in vps)
    hit = _JOINED.get(key)
    if hit is None or any(a is not b for a, b in zip(hit[0], vps)):
        if len(_JOINED) >= VP_CACHE:
            _JOINED.pop(next(iter(_JOINED)))
        hit = (tuple(vps), batched_params(vps))  # (the records kept: their ids stay theirs)
        _JOINED[key] = hit
    return hit[1]


def _learned_hdvs(idx: SceneIndex, state: SceneState, inter: Interactions | None, driver: DriverModel | None,
                  ext: np.ndarray, compiled: bool) -> LearnedHDVs:
    """The record of the HDVs driver moves (ext (N,)); driver None: off (the compiled roll still takes
    records of one type: those of the IDM + rule driver, unused; built once per map)."""
    if driver is None:
        return idx.derived("_learned_off_compiled" if compiled else "_learned_off_numpy",
                           lambda: _learned_record(idx, state, build_interactions(idx, state), None, ext, compiled))
    return _learned_record(idx, state, inter, driver, ext, compiled)


def _learned_record(idx: SceneIndex, state: SceneState, inter: Interactions, driver: DriverModel | None,
                    ext: np.ndarray, compiled: bool) -> LearnedHDVs:
    n = state.n
    hl = (0.5 * state.length).astype(np.float32)
    front_shift = np.rint(hl / idx.ds).astype(np.intp)
    ask = np.ascontiguousarray((inter.c_j_prio & ~inter.c_nc).reshape(-1, n, 1))
    held = np.zeros_like(ask)
    f32 = np.zeros(n, dtype=np.float32)
    if compiled:
        scene = rollout_numba.learned_scene(idx, inter, hl, state.length.astype(np.float32), state.valid, front_shift)
        drv = rollout_numba.learned_driver(driver if driver is not None else Driver(IDM(), RuleGapAcceptance()))
        work = rollout_numba.scratch(drv, scene.l_j.shape[0])
    else:
        from coopcli.prediction.rollout import NumpyCommands

        scene = drv = None
        work = NumpyCommands(idx, inter, driver, hl, state.length.astype(np.float32), state.valid, front_shift) \
            if driver is not None else None
    reads = np.concatenate([np.arange(n)[None], inter.l_j.reshape(-1, n), inter.c_j.reshape(-1, n)]).astype(np.intp)
    i32 = np.zeros(n, dtype=np.int32)
    return LearnedHDVs(on=driver is not None and bool(ext.any()), ext=ext, scene=scene, driver=drv, work=work,
                       held=held, ask=ask, s32=f32, v32=f32.copy(), a32=f32.copy(), vm32=f32.copy(),
                       reads=np.ascontiguousarray(reads), seen_s=i32, seen_v=i32.copy(), seen=np.zeros(1, dtype=bool),
                       moved=np.zeros(n, dtype=bool), todo=np.zeros(n, dtype=bool))


def exit_lines(idx: SceneIndex, route: np.ndarray, valid: np.ndarray, n_z: int) -> np.ndarray:
    """(N, Z) [m] the line each vehicle's rear passes to leave each zone of its route: the next value
    past the target line (inf: not on its route), for the exit times of the fixed point (`passes.settle`)."""
    return _exit_lines(idx.rz_valid, idx.rz_zone, idx.rz_target, np.ascontiguousarray(route, dtype=np.intp),
                       np.ascontiguousarray(valid, dtype=bool), max(n_z, 1))


@njit(cache=True)
def _exit_lines(rz_valid: np.ndarray, rz_zone: np.ndarray, rz_target: np.ndarray, route: np.ndarray, valid: np.ndarray,
                n_zp: int) -> np.ndarray:
    out = np.full((len(route), n_zp), np.inf)
    for i in range(len(route)):
        if valid[i]:
            r = route[i]
            for k in range(rz_valid.shape[1]):  # a zone twice on a route: its last entry's line
                if rz_valid[r, k]:
                    out[i, rz_zone[r, k]] = np.nextafter(np.float64(rz_target[r, k]), np.inf)
    return out


def exit_lines_numpy(idx: SceneIndex, route: np.ndarray, valid: np.ndarray, n_z: int) -> np.ndarray:
    """`exit_lines` as array expressions (the reference)."""
    zr_valid = idx.rz_valid[route] & valid[:, None]
    out = np.full((len(route), max(n_z, 1)), np.inf)
    ii = np.nonzero(zr_valid)[0]  # the vehicle of each valid (vehicle, zone) entry, row-major
    out[ii, idx.rz_zone[route][zr_valid]] = np.nextafter(idx.rz_target[route].astype(np.float64), np.inf)[zr_valid]
    return out
