"""`predict`: roll out B candidate priority sets of one scene at once (loop over time only).

The driver model picks the engine through `DRIVER_ENGINES`. IDM + rule gap acceptance: the step
engine (`prediction.exact`): THE step of the simulator, CAVs by their controller with the
constraints the candidate sends (docs/prediction.md). Learned models: the features engine below
(`rollout_numba` compiled, `_rollout_numpy` the reference), whose rules are:

Right of way in every step, per conflict entry (vehicle i, vehicle j, zone):
* nobody enters a zone that a conflicting vehicle occupies (also toward NC-listed CAVs);
* a pair <j, i> of the applied priority set holds i at its halt line until j's rear has passed
  j's target line, and i does not yield to j when <i, j> is in the set (the set overrides the
  map's rule for that pair);
* otherwise, where the map gives j right of way over i (and j is not on i's NC list), i halts
  unless the driver model accepts the gap in front of j.
During the first `keep_previous_for` seconds the previous best set applies instead of the candidate.
A vehicle halts at the nearest halt line of the entries that stop it; the driver model gives the
acceleration (IDM: the line is a standing leader). Integration is ballistic (Treiber & Kanagaraj
2015): v' = max(v + a dt, 0), s' = s + (v + v') / 2 dt, exact when a vehicle stops within a step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopcli.geometry.rectangles import chunk_boxes, hits_by_batch, pair_overlap_blocks, rollout_overlaps
from coopcli.models.gap_acceptance import RuleGapAcceptance
from coopcli.models.idm import IDM
from coopcli.models.mlp import MLPAcc, MLPGap
from coopcli.models.protocol import Driver, DriverModel
from coopcli.prediction.cost import switching_cost, weighted_loss, weights
from coopcli.prediction.crossings import first_crossings
from coopcli.prediction.scores import rollout_scores
from coopcli.scene.features import (
    acc_features,
    conflict_view,
    follow_up,
    gap_features,
    grid_flat,
    halt_distance,
    leaders,
    next_zone,
)
from coopcli.models.protocol import ALL_ACC_INPUTS, ALL_GAP_INPUTS, model_inputs
from coopcli.scene.interactions import VALUE_DTYPE, Interactions, assumed_routes, build_interactions, pair_zones
from coopcli.scene.index import COLLISION_DS, SceneIndex
from coopcli.scene.kinematics import ballistic
from coopcli.scene.state import SceneState
from coopcli.scene.world import WorldModel, leave_lines


HORIZON = 12.0  # [s] prediction horizon (DESIGN.md)
DT = 0.2  # [s] default prediction step (the simulator's planners predict at its dt: docs/prediction.md)
KEEP_PREVIOUS_FOR = 1.0  # [s] the previous best set applies this long (DESIGN.md: delays)
OVERLAP_BLOCK = 8  # samples per bounding-box block of the reference collision prefilter (speed only; hits are exact)
OVERLAP_STEPS = 16  # steps of one rollout per bounding box of the compiled collision prefilter (speed only)


@dataclass(frozen=True)
class Prediction:
    """B rollouts of N vehicles on T + 1 time samples t = 0, dt, ..., horizon (index 0 = the state).

    t (T+1,) [s]; route (N,) routes predicted on (HDVs: the assumed one); s, v, v_max (B, N, T+1);
    a (B, N, T) [m/s^2] applied in each step.
    zone_entry_t / zone_exit_t (B, N, Z) [s]: when the front crosses the stop line / the rear the
    target line (linear interpolation between samples; 0 if already so at t = 0);
    zone_entered / zone_exited (B, N, Z) bool: it happens within the horizon (or before);
    on_zone (N, Z): the zone is on the vehicle's route.
    zone_rank (B, N, Z) int: crossing order per zone (0 = first to enter), valid where zone_entered.
    overlap (B, N, N): rectangles of i and j overlap at some step; zone_conflict (B, N, N): i and j,
    conflicting there, occupy one zone at the same step; collision (B,): either happens.
    unfulfilled (B, N, N): pair <i, j> of the candidate is not fulfilled (j enters a shared zone
    before i has left it, or i does not reach it within the horizon); any_unfulfilled (B,).
    order (B, N, N): i enters a zone it shares with conflicting j before j does (O(P)).
    weights (N,); time_loss, switching_cost, cost (B,) [s]; feasible (B,): no collision, all fulfilled.
    t_min (B, N, Z) [s] (step engine; None otherwise): the t_min each CAV honoured per zone in the
    rollout after the plan is received (-inf: none), the values a plan of candidate b sends.
    """

    t: np.ndarray
    route: np.ndarray
    s: np.ndarray
    v: np.ndarray
    v_max: np.ndarray
    a: np.ndarray
    zone_entry_t: np.ndarray
    zone_exit_t: np.ndarray
    zone_entered: np.ndarray
    zone_exited: np.ndarray
    on_zone: np.ndarray
    zone_rank: np.ndarray
    overlap: np.ndarray
    zone_conflict: np.ndarray
    collision: np.ndarray
    unfulfilled: np.ndarray
    any_unfulfilled: np.ndarray
    order: np.ndarray
    weights: np.ndarray
    time_loss: np.ndarray
    switching_cost: np.ndarray
    cost: np.ndarray
    feasible: np.ndarray
    t_min: np.ndarray | None = None

    def best(self) -> int | None:
        """Index of the cheapest feasible candidate, None when none is feasible."""
        if not self.feasible.any():
            return None
        return int(np.argmin(np.where(self.feasible, self.cost, np.inf)))


def predict(
    idx: SceneIndex,
    state: SceneState,
    candidate_sets: np.ndarray,
    driver: DriverModel,
    *,
    horizon: float = HORIZON,
    dt: float = DT,
    keep_previous_for: float = KEEP_PREVIOUS_FOR,
    previous_set: np.ndarray | None = None,
    previous_order: np.ndarray | None = None,
    previous_t_min: np.ndarray | None = None,
    previous_nc: np.ndarray | None = None,
    world: WorldModel | None = None,
    check_collisions: bool = True,
    engine: str = "auto",
) -> Prediction:
    """Predict the scene under each of B candidate priority sets (B, N, N) bool.

    previous_set (N, N) bool: P*_{k-1}, applied during the first keep_previous_for [s] (none: empty);
    previous_t_min (N, Z) [s] relative to now, previous_nc (N, N): the rest of that maneuver (step
    engine; default none / the state's NC lists); previous_order (N, N) bool: O(P*_{k-1}) for the
    switching cost (none: no switching cost). world: the CAVs' controller and the world's rules
    (step engine), and where vehicles leave (the collision check; default WorldModel()).
    check_collisions: also test vehicle rectangles in 2D (zone co-occupancy is always checked).
    engine: "auto" (the driver's registered engine compiled: `DRIVER_ENGINES`; an unregistered
    driver is an error), "numba" (the same; an error when the compiled kernel cannot run it),
    "numpy" (the registered engine's numpy reference; for an unregistered driver the generic loop
    over the `DriverModel` protocol).
    """
    if not (horizon > 0 and dt > 0 and keep_previous_for >= 0):
        raise ValueError("horizon and dt must be > 0, keep_previous_for >= 0")
    world = world or WorldModel()
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    cand = np.asarray(candidate_sets, dtype=bool)
    n = state.n
    if cand.ndim != 3 or cand.shape[1:] != (n, n):
        raise ValueError(f"candidate_sets must be (B, {n}, {n}), got {cand.shape}")
    b_n = cand.shape[0]
    n_t = int(round(horizon / dt))
    n_keep = int(round(keep_previous_for / dt))
    prev = np.zeros((n, n), dtype=bool) if previous_set is None else np.asarray(previous_set, dtype=bool)
    kind = driver_engine(driver, engine)
    t_min_used = None
    learned = kind == "features"
    on_step = kind == "step" or (learned and bool(np.any(state.is_cav & state.valid)))
    # the step engine reads only the routes (IDM + rule: the step drives the HDVs itself); the
    # learned drivers' command reads the neighbour lists
    inter = build_interactions(idx, state) if learned else None
    route, s0 = (inter.route, inter.s0) if inter is not None else assumed_routes(idx, state)
    pz_zone, pz_valid = (inter.pz_zone, inter.pz_valid) if inter is not None else pair_zones(idx, state, route)
    if on_step:
        from coopcli.prediction.exact import rollout_step

        # with CAVs a learned driver moves the HDVs inside THE step: the CAVs by their controller
        s_out, v_out, vmax_out, a_out, t_min_used = rollout_step(
            idx, state, route, s0, inter, driver, cand, prev, previous_t_min, previous_nc, world,
            n_t, n_keep, dt, compiled=engine != "numpy", learned=learned)
    else:
        f32 = VALUE_DTYPE
        hl = (0.5 * state.length).astype(f32)
        length = state.length.astype(f32)
        rows = np.arange(n)[None, :]
        cv = inter.c_valid
        yield_map = inter.c_j_prio & ~inter.c_nc

        def gathered(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # held[c, i, b]: <j_c, i> in set b (i waits); ask[c, i, b]: i yields to j_c by the map's rule
            # and the set does not put i first
            pt = p.transpose(1, 2, 0)  # pt[i, j, b]
            return pt[inter.c_j, rows] & cv, yield_map & ~pt[rows, inter.c_j]

        held_cand, ask_cand = gathered(cand)
        held_prev, ask_prev = gathered(prev[None])
        s0 = np.where(state.valid, inter.s0, 0.0).astype(f32)
        v0 = np.where(state.valid, state.v, 0.0).astype(f32)
        front_shift = np.rint(hl / idx.ds).astype(np.intp)[:, None]  # grid samples from centre to front
        if engine != "numpy":
            from coopcli.prediction import rollout_numba

            s_out, v_out, vmax_out, a_out = rollout_numba.rollout(
                idx, inter, driver, s0, v0, hl, length, state.valid, front_shift,
                held_cand, ask_cand, held_prev, ask_prev, n_t, n_keep, dt)
        else:
            s_out, v_out, vmax_out, a_out = _rollout_numpy(
                idx, state, inter, driver, s0, v0, hl, length, front_shift,
                held_cand, ask_cand, held_prev, ask_prev, n_t, n_keep, dt)
    return scored(idx, state, route, pz_zone, pz_valid, cand, np.arange(n_t + 1) * dt, s_out, v_out, vmax_out, a_out,
                  previous_order, t_min_used, check_collisions, world)


def scored(idx: SceneIndex, state: SceneState, route: np.ndarray, pz_zone: np.ndarray, pz_valid: np.ndarray,
           cand: np.ndarray, t: np.ndarray, s_out: np.ndarray, v_out: np.ndarray, vmax_out: np.ndarray,
           a_out: np.ndarray, previous_order: np.ndarray | None, t_min_used: np.ndarray | None,
           check_collisions: bool, world: WorldModel) -> Prediction:
    """The Prediction of rollouts s, v, v_max (T+1, N, B), a (T, N, B) of the B candidates cand (B, N, N):
    collisions (2D when check_collisions; vehicles leave at world.exit_margin), zone events, order,
    costs and feasibility."""
    b_n, n = cand.shape[0], state.n

    def bnt(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(x.transpose(2, 1, 0), dtype=np.float64)

    if check_collisions:
        overlap = _overlaps(idx, state, route, s_out, world.exit_margin)
    else:
        overlap = np.zeros((b_n, n, n), dtype=bool)
    return _evaluate(idx, state, route, pz_zone, pz_valid, cand, t, bnt(s_out), bnt(v_out), bnt(vmax_out), bnt(a_out),
                     previous_order, overlap, s_out, t_min_used)


ENGINES = ("auto", "numpy", "numba")


def _step_driver(driver: Driver) -> bool:
    return driver.acc.params.delta == 4.0  # the step's IDM has delta = 4


def _features_driver(driver: Driver) -> bool:
    from coopcli.prediction import rollout_numba

    return rollout_numba.supports(driver)


# (acceleration model type, gap model type) -> (engine, can the engine run this instance)
# "step": THE step of the simulator (scene.step; CAVs by their controller, HDVs by IDM + the rule);
# "features": the learned-model loop over the feature extraction (rollout_numba / _rollout_numpy)
DRIVER_ENGINES = {
    (IDM, RuleGapAcceptance): ("step", _step_driver),
    (IDM, MLPGap): ("features", _features_driver),
    (MLPAcc, MLPGap): ("features", _features_driver),
    (MLPAcc, RuleGapAcceptance): ("features", _features_driver),
}


def engine_for(driver: DriverModel) -> str:
    """The `predict` engine argument for a caller that accepts any DriverModel: "auto" when an engine
    is registered for the driver, else "numpy" (the generic protocol loop, opted into explicitly)."""
    try:
        driver_engine(driver, "auto")
    except ValueError:
        return "numpy"
    return "auto"


def driver_engine(driver: DriverModel, engine: str = "auto") -> str:
    """The engine ("step" | "features") that predicts with `driver` (exact types, through
    DRIVER_ENGINES): ValueError for a driver no engine is registered for or cannot run, except with
    engine="numpy", which runs any `DriverModel` in the generic features loop."""
    key = (type(driver.acc), type(driver.gap)) if type(driver) is Driver else None
    hit = DRIVER_ENGINES.get(key) if key is not None else None
    if hit is not None and hit[0] == "step" and not hit[1](driver):
        hit = ("features", _features_driver)  # IDM with delta != 4: the features loop implements it
    if hit is None:
        if engine == "numpy":
            return "features"
        name = type(driver).__name__ + (f"({key[0].__name__}, {key[1].__name__})" if key else "")
        known = ", ".join(f"{a.__name__}+{g.__name__}" for a, g in DRIVER_ENGINES)
        raise ValueError(f"the driver {name} is not supported by a prediction engine (registered: {known}); "
                         'engine="numpy" runs any DriverModel in the generic loop')
    kind, can_run = hit
    if kind == "features" and engine != "numpy" and can_run is not None and not can_run(driver):
        raise ValueError(f"the driver {type(driver).__name__} is not supported by the compiled kernel "
                         '(two hidden layers only); engine="numpy" runs it')
    return kind


class NumpyCommands:
    """The learned driver's command in numpy (the reference of `rollout_numba.commands`): the
    accelerations and v_max (N, B) float32 of all vehicles of B scenes s, v (N, B) float32 under the
    applied set's entries held / ask (C, N, B or 1) bool (as `features` + the driver model)."""

    def __init__(self, idx: SceneIndex, inter: Interactions, driver: DriverModel, hl: np.ndarray,
                 length: np.ndarray, valid: np.ndarray, front_shift: np.ndarray) -> None:
        self.idx, self.inter, self.driver = idx, inter, driver
        self.hl_c, self.length, self.front_shift = hl[:, None], length, np.reshape(front_shift, (-1, 1))
        self.valid_c = valid[:, None]
        self.all_valid = bool(valid.all())
        self.acc_in = getattr(driver, "acc_inputs", None) or model_inputs(driver, ALL_ACC_INPUTS)
        self.gap_in = getattr(driver, "gap_inputs", None) or model_inputs(driver, ALL_GAP_INPUTS)
        self.need_mask = "valid" in self.gap_in  # the gap model skips entries not asked for (MLP_gap)

    def __call__(self, s: np.ndarray, v: np.ndarray, held: np.ndarray, ask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx, inter, driver = self.idx, self.inter, self.driver
        route = inter.route
        front = s + self.hl_c
        flat = grid_flat(idx, route, s)
        lead = leaders(inter, s, v)
        view = conflict_view(inter, s, v, front)
        n_grid = idx.grid_xy.shape[1]
        nz = next_zone(idx, route, front, np.minimum(flat + self.front_shift, (route[:, None] + 1) * n_grid - 1))
        need = view.open_i & ask if self.need_mask else ask
        fu = follow_up(lead, front, nz, self.length)
        accept = driver.accept_gap(gap_features(inter, view, v, front, fu, need, self.gap_in))
        # stop_entry[c, i, b]: entry c makes i halt (occupied zone, held by the set, or gap refused)
        stop_entry = view.inside_j | held
        stop_entry |= ask & ~accept
        stop_entry &= view.open_i
        d_hold = halt_distance(inter, view, front)
        f = acc_features(idx, inter, s, v, front, lead, view, d_hold, stop_entry, nz, self.acc_in, flat)
        acc = driver.accel(f)
        if acc.dtype != VALUE_DTYPE:
            acc = acc.astype(VALUE_DTYPE)
        if not self.all_valid:
            acc *= self.valid_c
        return acc, f.v_max


def _rollout_numpy(idx: SceneIndex, state: SceneState, inter: Interactions, driver: DriverModel,
                   s0: np.ndarray, v0: np.ndarray, hl: np.ndarray, length: np.ndarray, front_shift: np.ndarray,
                   held_cand: np.ndarray, ask_cand: np.ndarray, held_prev: np.ndarray, ask_prev: np.ndarray,
                   n_t: int, n_keep: int, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The time loop in numpy (the reference): s, v, v_max (T+1, N, B), a (T, N, B) float32."""
    f32 = VALUE_DTYPE
    n = state.n
    b_n = held_cand.shape[2]
    # while the previous set applies, all candidates drive alike: roll out one and copy it
    s = s0[:, None]
    v = v0[:, None]
    s_out = np.empty((n_t + 1, n, b_n), dtype=f32)
    v_out = np.empty((n_t + 1, n, b_n), dtype=f32)
    vmax_out = np.empty((n_t + 1, n, b_n), dtype=f32)
    a_out = np.empty((n_t, n, b_n), dtype=f32)
    command = NumpyCommands(idx, inter, driver, hl, length, state.valid, front_shift)
    dt32 = f32(dt)
    for k in range(n_t):
        if k < n_keep:
            held, ask = held_prev, ask_prev
        else:
            held, ask = held_cand, ask_cand
            if s.shape[1] != b_n:
                s = np.repeat(s, b_n, axis=1)
                v = np.repeat(v, b_n, axis=1)
        acc, v_max = command(s, v, held, ask)
        s_out[k], v_out[k], vmax_out[k], a_out[k] = s, v, v_max, acc
        ds, v = ballistic(v, acc, dt32)  # exact when the vehicle comes to a halt within the step
        s = s + ds
    if s.shape[1] != b_n:  # keep_previous_for covered the whole horizon
        s = np.repeat(s, b_n, axis=1)
        v = np.repeat(v, b_n, axis=1)
    s_out[n_t], v_out[n_t] = s, v
    vmax_out[n_t] = idx.grid_vmax32.take(grid_flat(idx, inter.route, s))
    return s_out, v_out, vmax_out, a_out


def _overlaps(idx: SceneIndex, state: SceneState, route: np.ndarray, s_tnb: np.ndarray,
              exit_margin: float) -> np.ndarray:
    """overlap[b, i, j]: the rectangles of i and j overlap at some sample; s_tnb (T+1, N, B).

    Poses at the nearest 0.25 m sample of the route (SceneIndex.pose_nearest). A vehicle past its
    leave line (`scene.world.leave_lines` at exit_margin [m], the roll's) has left the world, as the
    simulator removes it there: its samples from then on overlap nobody. Compiled in one pass
    (`rectangles.rollout_overlaps`; `_overlaps_numpy`: the reference)."""
    x = np.ascontiguousarray(s_tnb.transpose(2, 1, 0))  # (B, N, T+1): the rollouts' own layout, no copy
    gx, gy, _ = idx.collision_grid()
    gc, gs = idx.collision_trig()
    scale, half = x.dtype.type(1.0 / COLLISION_DS), x.dtype.type(0.5)  # numpy's arithmetic: in s's dtype
    chunks = idx.derived("_collision_chunks", lambda: chunk_boxes(gx) + chunk_boxes(gy))
    leave = leave_lines(idx, exit_margin)
    return rollout_overlaps(gx, gy, gc, gs, *chunks, np.ascontiguousarray(route, dtype=np.intp), x, scale, half,
                            np.asarray(state.length, dtype=np.float64), np.asarray(state.width, dtype=np.float64),
                            np.asarray(state.valid, dtype=bool), leave[route], OVERLAP_STEPS)


def _overlaps_numpy(idx: SceneIndex, state: SceneState, route: np.ndarray, s_tnb: np.ndarray,
                    exit_margin: float) -> np.ndarray:
    """`_overlaps` as the composition of the grid poses, the prefilter and the hits (the reference)."""
    n_t1, n, b_n = s_tnb.shape
    # x, y, h (N, (T+1) * B): every vehicle at every sample of every candidate
    s_flat = s_tnb.transpose(1, 0, 2).reshape(n, -1)
    x, y, h = idx.pose_nearest(route[:, None], s_flat)
    # blocks of at least OVERLAP_BLOCK samples: the candidates of one step, or of a few steps when B is small
    block = b_n * -(-OVERLAP_BLOCK // b_n)
    p, ll, ia, ib = pair_overlap_blocks(x, y, h, state.length, state.width, state.valid, block)
    return hits_by_batch(p, ll, ia, ib, s_flat, leave_lines(idx, exit_margin)[route], b_n, n)


def _crossings(line: np.ndarray, x: np.ndarray, t: np.ndarray,
               shift: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First sample index where x + shift (x (T+1, N, B), shift (N,)) reaches line (N, Zr) (T+1 if
    never), the interpolated time and whether it happens, each (B, N, Zr) [-, s, -]
    (`crossings.first_crossings`; lines and shift in the dtype of x)."""
    return first_crossings(np.ascontiguousarray(line, dtype=x.dtype), x.transpose(2, 1, 0),
                           np.ascontiguousarray(shift, dtype=x.dtype), t)


def _zone_lines(idx: SceneIndex, dtype: np.dtype) -> tuple[np.ndarray, np.ndarray]:
    """Each route's stop lines (R, Zr) in dtype, and the next value past each target line (a rear
    is past it when it reaches that), for `crossings.zone_events` on rollouts of that dtype."""
    return idx.rz_stop.astype(dtype), np.nextafter(idx.rz_target.astype(dtype), np.float32(np.inf))


def _evaluate(idx: SceneIndex, state: SceneState, route: np.ndarray, pz: np.ndarray, pv: np.ndarray,
              cand: np.ndarray, t: np.ndarray,
              s: np.ndarray, v: np.ndarray, v_max: np.ndarray, a: np.ndarray,
              previous_order: np.ndarray | None, overlap: np.ndarray, s_tnb: np.ndarray,
              t_min: np.ndarray | None) -> Prediction:
    n_z = idx.n_zones
    valid = state.valid
    f = s_tnb.dtype
    stop, target = idx.derived(f"_zone_lines_{f.char}", lambda: _zone_lines(idx, f))
    # entry: the front reaches the stop line; exit: the rear is strictly past the target line;
    # the pair-zone step intervals [entry, exit) (pz, pv (N, N, Kp): `interactions.pair_zones`)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    # v, v_max: `scored`'s C-contiguous float64 records; their loss integrals come with the zones (`scores`)
    ev = rollout_scores(stop, target, s_tnb.transpose(2, 1, 0), (0.5 * state.length).astype(f), t, idx.rz_zone,
                        idx.rz_valid, np.ascontiguousarray(route, dtype=np.intp), valid, pz, pv, cand, overlap, n_z,
                        v, v_max, dt)
    entry_t, exit_t, entered, exited, on_zone, rank, zone_conflict, order, unfulfilled, collision, any_unf = ev[:11]
    w = weights(state.t_slow)
    loss = weighted_loss(ev[11], w, valid)
    switch = switching_cost(order, None if previous_order is None else np.asarray(previous_order, dtype=bool))
    entry_t, exit_t, entered, exited = entry_t[..., :n_z], exit_t[..., :n_z], entered[..., :n_z], exited[..., :n_z]
    on_zone = on_zone[:, :n_z]
    return Prediction(
        t=t, route=route, s=s, v=v, v_max=v_max, a=a,
        zone_entry_t=entry_t, zone_exit_t=exit_t, zone_entered=entered, zone_exited=exited, on_zone=on_zone,
        zone_rank=rank, overlap=overlap, zone_conflict=zone_conflict, collision=collision,
        unfulfilled=unfulfilled, any_unfulfilled=any_unf, order=order, weights=w,
        time_loss=loss, switching_cost=switch, cost=loss + switch, feasible=~collision & ~any_unf, t_min=t_min,
    )
