"""The rollout's time loop compiled with numba (`predict(..., engine="numba")`).

Why: the numpy time loop costs ~110 small array operations per step, ~16 ms of fixed overhead per
12 s rollout, and misses the speed targets (docs/prediction.md, Performance). Here one nopython
kernel loops over batch elements, time steps and vehicles; everything static (interactions,
padded lists, the applied sets per entry, model weights) is computed by `predict` before and
passed in as plain arrays. The numpy path stays the reference (tests compare the two).

Supported drivers: `Driver(acc, gap)` with acc `IDM` or `MLPAcc` and gap `RuleGapAcceptance` or
`MLPGap` (MLPs with two hidden layers, any widths); `supports(driver)` tells.

The vehicle formulas are THE ones of the scene layer and the models, compiled here as `scene.step`
compiles them: IDM (`models.idm.idm_acceleration`), the leader candidates' gaps
(`scene.features.lead_gap`), the ballistic integration (`scene.kinematics.ballistic`, in float32
as numpy runs it), the MLPs' forward pass (`models.mlp_forward.forward`, which `MLP.__call__` runs
too). The rest mirrors the numpy path operation by operation in float32 (and in float64 where
numpy promotes, e.g. the rule's time terms); IDM runs in float64 (numpy: float32 up to its
1 / (2 sqrt(a b)) factor), so rollouts agree to float rounding, not to the bit.

The kernel is compiled once per process on first use (`cache=True`: later processes load the
machine code from the cache folder of `coopcli.compiled`); every argument has one fixed dtype, layout and rank, so there is
exactly one specialization.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from coopcli.compiled import njit

from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM, idm_acceleration
from coopcli.models.mlp import MLP, MLPAcc, MLPGap
from coopcli.models.mlp_forward import forward as _forward
from coopcli.models.protocol import D_CAP, Driver
from coopcli.scene.features import _BIG, lead_gap
from coopcli.scene.interactions import Interactions
from coopcli.scene.index import GRID_PAD, SceneIndex
from coopcli.scene.kinematics import ballistic

_F32 = np.float32
ACC_IDM, ACC_MLP = 0, 1
GAP_RULE, GAP_MLP = 0, 1

_idm = njit(cache=True, inline="always")(idm_acceleration)
_lead_gap = njit(cache=True, inline="always")(lead_gap)
_ballistic = njit(cache=True, inline="always")(ballistic)


def supports(driver: object) -> bool:
    """The driver is one the kernel implements (exact types: a subclass may change behaviour)."""
    if type(driver) is not Driver:
        return False
    acc, gap = driver.acc, driver.gap
    if type(acc) is MLPAcc:
        ok_acc = _two_hidden(acc.net)
    else:
        ok_acc = type(acc) is IDM
    if type(gap) is MLPGap:
        ok_gap = _two_hidden(gap.net)
    else:
        ok_gap = type(gap) is RuleGapAcceptance
    return ok_acc and ok_gap


def _two_hidden(net: MLP) -> bool:
    return type(net) is MLP and len(net._w) == 3  # type: ignore[attr-defined]


def _net_arrays(net: MLP | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The network as `mlp_forward.forward` takes it (`MLP.packed`); a dummy for None."""
    if net is None:
        return np.zeros((1, 1, 1), _F32), np.zeros((1, 1), _F32), np.ones(2, np.int64)
    return net.packed


def _kn(a: np.ndarray, dtype) -> np.ndarray:
    """(K, N, 1) or (K, N) -> (K, N) contiguous of dtype."""
    if a.ndim == 3:
        a = a[..., 0]
    return np.ascontiguousarray(a, dtype=dtype)


class LearnedScene(NamedTuple):
    """What a learned driver's command reads of one scene (the tables of `Interactions`, `SceneIndex`).

    Per vehicle (N,): route (int), hl, length [m] float32, valid, front_shift (grid samples from
    centre to front). Grids (flattened route-major, M samples per route): vmax_tab float32 [m/s],
    dh_tab [rad], nz_stop_tab / nz_target_tab float32 [m] / nz_valid_tab: the next zone ahead;
    m (samples per route), grid_max (last usable sample), inv_ds [1/m], ds_weak (s / ds rounds in
    float32, as numpy does for a Python float). Conflict entries (C, N): c_j, c_stop_i, c_target_i,
    c_hold_i, c_stop_j_c, c_pass_j, c_chain_gap, has_chain. Leader candidates (L, N): l_j, l_lo,
    l_hi, l_off, l_half_sum."""

    route: np.ndarray
    hl: np.ndarray
    length: np.ndarray
    valid: np.ndarray
    front_shift: np.ndarray
    vmax_tab: np.ndarray
    dh_tab: np.ndarray
    nz_stop_tab: np.ndarray
    nz_target_tab: np.ndarray
    nz_valid_tab: np.ndarray
    m: int
    grid_max: int
    inv_ds: float
    ds_weak: bool
    c_j: np.ndarray
    c_stop_i: np.ndarray
    c_target_i: np.ndarray
    c_hold_i: np.ndarray
    c_stop_j_c: np.ndarray
    c_pass_j: np.ndarray
    c_chain_gap: np.ndarray
    has_chain: bool
    l_j: np.ndarray
    l_lo: np.ndarray
    l_hi: np.ndarray
    l_off: np.ndarray
    l_half_sum: np.ndarray


class LearnedDriver(NamedTuple):
    """The driver as the kernel runs it: acc_mode (ACC_IDM | ACC_MLP) with acc_p (IDM: a, b, T, s0,
    delta, b_max, stop_margin; MLP_acc: out_scale, a_max, b_max) and the packed net acc_w, acc_b,
    acc_n (`MLP.packed`; a dummy for IDM); gap_mode (GAP_RULE | GAP_MLP) with gap_p (rule:
    critical_gap, follow_up, v_floor_major, a_reach) and gap_w, gap_b, gap_n."""

    acc_mode: int
    acc_p: np.ndarray
    acc_w: np.ndarray
    acc_b: np.ndarray
    acc_n: np.ndarray
    gap_mode: int
    gap_p: np.ndarray
    gap_w: np.ndarray
    gap_b: np.ndarray
    gap_n: np.ndarray


class Scratch(NamedTuple):
    """Work arrays of `commands` (allocated once per rollout): xa (9,), xg (4 or 5,) the models'
    inputs, buf (2, width) and y (1,) the forward pass's, gl (L,) the leader candidates' gaps."""

    xa: np.ndarray
    xg: np.ndarray
    buf: np.ndarray
    y: np.ndarray
    gl: np.ndarray


def learned_scene(idx: SceneIndex, inter: Interactions, hl: np.ndarray, length: np.ndarray, valid: np.ndarray,
                  front_shift: np.ndarray) -> LearnedScene:
    """The record of one scene (hl, length float32 (N,), valid (N,), front_shift (N,) int)."""
    n = len(hl)
    m = idx.grid_xy.shape[1]
    inv_ds = 1.0 / idx.ds
    i64 = np.int64
    return LearnedScene(
        route=np.ascontiguousarray(inter.route, dtype=i64), hl=np.ascontiguousarray(hl, dtype=_F32),
        length=np.ascontiguousarray(length, dtype=_F32), valid=np.ascontiguousarray(valid, dtype=np.bool_),
        front_shift=np.ascontiguousarray(front_shift, dtype=i64).reshape(n),
        vmax_tab=np.ascontiguousarray(idx.grid_vmax32, dtype=_F32).reshape(-1),
        dh_tab=np.ascontiguousarray(idx.grid_dheading, dtype=np.float64).reshape(-1),
        nz_stop_tab=np.ascontiguousarray(idx.nz_stop, dtype=_F32).reshape(-1),
        nz_target_tab=np.ascontiguousarray(idx.nz_target, dtype=_F32).reshape(-1),
        nz_valid_tab=np.ascontiguousarray(idx.nz_valid, dtype=np.bool_).reshape(-1),
        # grid_pos computes s * (1 / ds) in float32 when 1 / ds is a Python float (weak scalar), else in float64
        m=int(m), grid_max=int(m - 1 - GRID_PAD), inv_ds=float(inv_ds), ds_weak=type(inv_ds) is float,
        c_j=_kn(inter.c_j, i64), c_stop_i=_kn(inter.c_stop_i, _F32), c_target_i=_kn(inter.c_target_i, _F32),
        c_hold_i=_kn(inter.c_hold_i, _F32), c_stop_j_c=_kn(inter.c_stop_j_c, _F32), c_pass_j=_kn(inter.c_pass_j, _F32),
        c_chain_gap=_kn(inter.c_chain_gap, _F32), has_chain=bool(inter.has_chain),
        l_j=_kn(inter.l_j, i64), l_lo=_kn(inter.l_lo, _F32), l_hi=_kn(inter.l_hi, _F32), l_off=_kn(inter.l_off, _F32),
        l_half_sum=_kn(inter.l_half_sum, _F32))


def learned_driver(driver: Driver) -> LearnedDriver:
    """The record of a supported driver (`supports`)."""
    acc, gap = driver.acc, driver.gap
    if type(acc) is IDM:
        p = acc.params
        acc_mode, acc_p, acc_net = ACC_IDM, [p.a, p.b, p.T, p.s0, p.delta, p.b_max, p.stop_margin], _net_arrays(None)
    else:
        acc_mode, acc_p, acc_net = ACC_MLP, [acc.out_scale, acc.a_max, acc.b_max, 0.0, 0.0, 0.0, 0.0], _net_arrays(acc.net)
    if type(gap) is RuleGapAcceptance:
        q = gap.params
        gap_mode, gap_p, gap_net = GAP_RULE, [q.critical_gap, q.follow_up, q.v_floor_major, q.a_reach], _net_arrays(None)
    else:
        gap_mode, gap_p, gap_net = GAP_MLP, [0.0] * 4, _net_arrays(gap.net)
    return LearnedDriver(int(acc_mode), np.array(acc_p, dtype=np.float64), *acc_net,
                         int(gap_mode), np.array(gap_p, dtype=np.float64), *gap_net)


def scratch(dr: LearnedDriver, n_l: int) -> Scratch:
    """The work arrays of `command` for driver dr and n_l leader candidates."""
    return Scratch(xa=np.empty(9, dtype=_F32), xg=np.empty(dr.gap_n[0] if dr.gap_mode == GAP_MLP else 4, dtype=_F32),
                   buf=np.empty((2, max(dr.acc_w.shape[1], dr.gap_w.shape[1])), dtype=_F32),
                   y=np.empty(1, dtype=_F32), gl=np.empty(n_l, dtype=_F32))


def rollout(
    idx: SceneIndex,
    inter: Interactions,
    driver: Driver,
    s0: np.ndarray,
    v0: np.ndarray,
    hl: np.ndarray,
    length: np.ndarray,
    valid: np.ndarray,
    front_shift: np.ndarray,
    held_cand: np.ndarray,
    ask_cand: np.ndarray,
    held_prev: np.ndarray,
    ask_prev: np.ndarray,
    n_t: int,
    n_keep: int,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """s, v, v_max (T+1, N, B) and a (T, N, B) float32, as the numpy time loop of `predict`.

    s0, v0, hl, length (N,) float32; valid (N,) bool; front_shift (N,) int; held/ask_cand
    (Cm, N, B) bool; held/ask_prev (Cm, N, 1) bool; n_keep steps use the previous set.
    """
    n = len(s0)
    b_n = held_cand.shape[2]
    sc = learned_scene(idx, inter, hl, length, valid, front_shift)
    dr = learned_driver(driver)
    s_out = np.empty((n_t + 1, n, b_n), dtype=_F32)
    v_out = np.empty((n_t + 1, n, b_n), dtype=_F32)
    vmax_out = np.empty((n_t + 1, n, b_n), dtype=_F32)
    a_out = np.empty((n_t, n, b_n), dtype=_F32)
    _kernel(sc, dr, scratch(dr, sc.l_j.shape[0]), np.ascontiguousarray(s0, dtype=_F32),
            np.ascontiguousarray(v0, dtype=_F32),
            np.ascontiguousarray(held_cand, dtype=np.bool_), np.ascontiguousarray(ask_cand, dtype=np.bool_),
            np.ascontiguousarray(held_prev, dtype=np.bool_).reshape(held_prev.shape[0], n, 1),
            np.ascontiguousarray(ask_prev, dtype=np.bool_).reshape(ask_prev.shape[0], n, 1),
            np.int64(n_t), np.int64(n_keep), float(dt), s_out, v_out, vmax_out, a_out)
    return s_out, v_out, vmax_out, a_out


@njit(cache=True, error_model="numpy", inline="always")
def _grid_flat(s_i, route_i, m, grid_max, inv_ds, ds_weak):
    """`grid_flat` of one vehicle: route * M + nearest grid sample of s (float32)."""
    if ds_weak:
        x = s_i * _F32(inv_ds) + _F32(0.5)
        g = np.int64(x)
    else:
        g = np.int64(np.float64(s_i) * inv_ds + 0.5)
    if g > grid_max:
        g = grid_max
    return g + route_i * m


@njit(cache=True, error_model="numpy", inline="always")
def commands(sc, dr, w, s, v, held, ask, col, which, acc, vmax):
    """acc (acceleration [m/s^2]) and vmax (v_max [m/s]) (N,) float32 of the vehicles which (N,) bool
    (the others' are left as they are): the driver's command in the scene s, v (N,) float32 (as
    `features` + the driver model compute it), held / ask (C, N, K) bool the applied set's entries of
    column col. sc: LearnedScene, dr: LearnedDriver, w: Scratch. One call for all vehicles: the
    records' arrays are bound once (bound per vehicle, their reference counting cost ~40 % of a
    learned rollout)."""
    big = _F32(_BIG)
    half_big = _F32(0.5 * _BIG)
    zero = _F32(0.0)
    cap = _F32(D_CAP)
    n_c = sc.c_j.shape[0]
    n_l = sc.l_j.shape[0]
    gap_mode = dr.gap_mode
    gap_p = dr.gap_p
    acc_p = dr.acc_p
    xa, xg, gl = w.xa, w.xg, w.gl
    c_j, c_stop_i, c_target_i, c_stop_j_c, c_pass_j = sc.c_j, sc.c_stop_i, sc.c_target_i, sc.c_stop_j_c, sc.c_pass_j
    dr_acc_b = dr.acc_b
    dr_acc_mode = dr.acc_mode
    dr_acc_n = dr.acc_n
    dr_acc_w = dr.acc_w
    dr_gap_b = dr.gap_b
    dr_gap_n = dr.gap_n
    dr_gap_w = dr.gap_w
    sc_c_chain_gap = sc.c_chain_gap
    sc_c_hold_i = sc.c_hold_i
    sc_dh_tab = sc.dh_tab
    sc_ds_weak = sc.ds_weak
    sc_front_shift = sc.front_shift
    sc_grid_max = sc.grid_max
    sc_has_chain = sc.has_chain
    sc_hl = sc.hl
    sc_inv_ds = sc.inv_ds
    sc_l_half_sum = sc.l_half_sum
    sc_l_hi = sc.l_hi
    sc_l_j = sc.l_j
    sc_l_lo = sc.l_lo
    sc_l_off = sc.l_off
    sc_length = sc.length
    sc_m = sc.m
    sc_nz_stop_tab = sc.nz_stop_tab
    sc_nz_target_tab = sc.nz_target_tab
    sc_nz_valid_tab = sc.nz_valid_tab
    sc_route = sc.route
    sc_valid = sc.valid
    sc_vmax_tab = sc.vmax_tab
    w_buf = w.buf
    w_y = w.y
    for i in range(s.shape[0]):
        if not which[i]:
            continue
        s_i = s[i]
        v_i = v[i]
        front = s_i + sc_hl[i]
        flat = _grid_flat(s_i, sc_route[i], sc_m, sc_grid_max, sc_inv_ds, sc_ds_weak)
        vmax_i = sc_vmax_tab[flat]
        # leader: the nearest candidate on i's path ahead (features.leaders)
        gap = zero
        for ll in range(n_l):
            g = _lead_gap(s_i, s[sc_l_j[ll, i]], sc_l_lo[ll, i], sc_l_hi[ll, i], sc_l_off[ll, i], sc_l_half_sum[ll, i])
            gl[ll] = g
            if ll == 0 or g < gap:
                gap = g
        v_lead = zero
        for ll in range(n_l):
            vj = v[sc_l_j[ll, i]]
            if gl[ll] == gap and vj > v_lead:
                v_lead = vj
        has_lead = gap < half_big
        # next zone ahead of the front bumper (features.next_zone)
        flat_f = flat + sc_front_shift[i]
        row_end = (sc_route[i] + 1) * sc_m - 1
        if flat_f > row_end:
            flat_f = row_end
        nz_s = sc_nz_stop_tab[flat_f]
        nz_t = sc_nz_target_tab[flat_f]
        has_next = sc_nz_valid_tab[flat_f]
        # follow-up: the leader occupies i's next zone (features.follow_up)
        rear = front + gap
        fu = (rear <= nz_t) and (rear >= nz_s - sc_length[i])
        if gap_mode == GAP_RULE:
            # t_need - v / a_reach (float64 as in numpy: the bool follow-up promotes it)
            t_need = gap_p[0] - (gap_p[0] - gap_p[1]) * (1.0 if fu else 0.0)
            c_rule = t_need - np.float64(v_i * _F32(1.0 / gap_p[3]))
        else:
            c_rule = 0.0
        # conflict entries: halt decision (rollout) and the closest conflicting vehicle (acc_features)
        d_h = zero
        d_conf = zero
        v_conf = zero
        for c in range(n_c):
            j = c_j[c, i]
            sj = s[j]
            d_stop_i = c_stop_i[c, i] - front
            d_stop_j = c_stop_j_c[c, i] - sj
            not_passed = sj <= c_pass_j[c, i]
            open_i = (d_stop_i > zero) and not_passed
            # halt distance (features.halt_distance)
            if sc_has_chain:
                d_hold = sc_c_hold_i[c, i] - front
                if d_hold <= zero:
                    d_hold = d_hold + sc_c_chain_gap[c, i]
            else:
                d_hold = d_stop_i
            stop = False
            if open_i:
                inside_j = (d_stop_j <= zero) and not_passed
                stop = inside_j or held[c, i, col]
                # the gap decision only where it can set the nearest halt line: a halt at or before this
                # one (d_h <= d_hold) leaves d_h as it is either way
                if not stop and ask[c, i, col] and (c == 0 or d_hold < d_h):
                    if gap_mode == GAP_RULE:
                        q = (d_stop_i if d_stop_i > zero else zero) * _F32(2.0 * gap_p[3])
                        q = q + v_i * v_i
                        q = _F32(np.sqrt(q))
                        q = q * _F32(1.0 / gap_p[3])
                        q = _F32(np.float64(q) + c_rule)
                        vj = v[j]
                        vf = _F32(gap_p[2])
                        q = q * (vj if vj > vf else vf)
                        accept = d_stop_j >= q
                    else:
                        xg[0] = c_target_i[c, i] - front
                        xg[1] = v_i
                        xg[2] = d_stop_j if d_stop_j < cap else cap
                        xg[3] = v[j]
                        if xg.shape[0] > 4:  # the follow-up input (GAP_INPUT_SETS["follow-up"])
                            xg[4] = _F32(1.0) if fu else zero
                        _forward(xg, dr_gap_w, dr_gap_b, dr_gap_n, w_buf, w_y)
                        logit = w_y[0]
                        accept = (logit > zero) and (d_stop_j > zero)
                    stop = not accept
            if not stop:
                d_hold = d_hold + big
            if c == 0 or d_hold < d_h:
                d_h = d_hold
            if dr_acc_mode == ACC_MLP:
                live = (c_target_i[c, i] > front) and not_passed
                if live:
                    dj = d_stop_j if d_stop_j > zero else zero
                else:
                    dj = big
                if c == 0 or dj < d_conf:
                    d_conf = dj
        if dr_acc_mode == ACC_IDM:
            d_line = d_h + _F32(acc_p[3] - acc_p[6])
            gg = d_line if d_line < gap else gap
            vl = v_lead if gap <= d_line else zero
            a = _F32(_idm(v_i, vmax_i, gg, vl, acc_p[0], acc_p[1], acc_p[2], acc_p[3], acc_p[5], acc_p[4]))
        else:
            has_conf = d_conf < half_big
            if has_conf:
                for c in range(n_c):
                    sj = s[c_j[c, i]]
                    if (c_target_i[c, i] > front) and (sj <= c_pass_j[c, i]):
                        d_stop_j = c_stop_j_c[c, i] - sj
                        dj = d_stop_j if d_stop_j > zero else zero
                    else:
                        dj = big
                    if dj == d_conf and v[c_j[c, i]] > v_conf:
                        v_conf = v[c_j[c, i]]
            else:
                d_conf = zero
            must = d_h < half_big
            d_next = nz_s - front
            ahead = has_next and (d_next > zero)
            if must:
                d_stop = d_h
            else:
                d_stop = d_next
            xa[0] = (d_stop if d_stop < cap else cap) if (must or ahead) else cap
            xa[1] = v_i
            xa[2] = vmax_i
            xa[3] = _F32(sc_dh_tab[flat])
            xa[4] = (gap if gap < cap else cap) if has_lead else cap
            xa[5] = v_lead if has_lead else vmax_i
            xa[6] = _F32(1.0) if must else zero
            xa[7] = v_conf
            xa[8] = (d_conf if d_conf < cap else cap) if has_conf else cap
            _forward(xa, dr_acc_w, dr_acc_b, dr_acc_n, w_buf, w_y)
            a = w_y[0]
            if acc_p[0] != 1.0:
                a = a * _F32(acc_p[0])
            a_hi = _F32(acc_p[1])
            a_lo = _F32(-acc_p[2])
            a = a if a < a_hi else a_hi
            a = a if a > a_lo else a_lo
        if not sc_valid[i]:
            a = a * zero
        acc[i] = a
        vmax[i] = vmax_i


@njit(cache=True, error_model="numpy")
def _kernel(sc, dr, w, s0, v0, held_c, ask_c, held_p, ask_p, n_t, n_keep, dt, s_out, v_out, vmax_out, a_out):
    """The time loop of `predict`. Segment 0: the first n_keep steps once with the previous set
    (all candidates drive alike; written to every column); segment 1 + b: the remaining steps of
    candidate b from that state. Per step: every vehicle's command (`commands`) from the state, then
    the ballistic update of all."""
    n = s0.shape[0]
    b_n = held_c.shape[2]
    dt32 = _F32(dt)
    s = s0.copy()
    v = v0.copy()
    s_keep = s0.copy()
    v_keep = v0.copy()
    acc = np.empty(n, dtype=np.float32)
    vmax = np.empty(n, dtype=np.float32)
    everyone = np.ones(n, dtype=np.bool_)
    k_shared = min(n_keep, n_t)
    for seg in range(b_n + 1):
        if seg == 0:
            held, ask, col, k_lo, k_hi = held_p, ask_p, 0, 0, k_shared
        else:
            held, ask, col, k_lo, k_hi = held_c, ask_c, seg - 1, k_shared, n_t
            s[:] = s_keep
            v[:] = v_keep
        for k in range(k_lo, k_hi):
            commands(sc, dr, w, s, v, held, ask, col, everyone, acc, vmax)
            # outputs at sample k (segment 0: for every candidate)
            b_lo, b_hi = (0, b_n) if seg == 0 else (col, col + 1)
            for i in range(n):
                for b in range(b_lo, b_hi):
                    s_out[k, i, b] = s[i]
                    v_out[k, i, b] = v[i]
                    vmax_out[k, i, b] = vmax[i]
                    a_out[k, i, b] = acc[i]
            # ballistic update (float32), exact when the vehicle halts within the step
            for i in range(n):
                d_s, v_new = _ballistic(v[i], acc[i], dt32)
                s[i] = s[i] + d_s
                v[i] = v_new
        if seg == 0:
            s_keep[:] = s
            v_keep[:] = v
        else:
            for i in range(n):
                s_out[n_t, i, col] = s[i]
                v_out[n_t, i, col] = v[i]
                vmax_out[n_t, i, col] = sc.vmax_tab[_grid_flat(s[i], sc.route[i], sc.m, sc.grid_max, sc.inv_ds, sc.ds_weak)]
