"""What the step needs to know about the world, as records: the CAVs' controller and the world's
rules (`WorldModel`: what the planner must know to predict the CAVs exactly), the per-slot
parameters (`vehicle_params`), the shared constants (`step_consts`) and the maneuver rows.

The simulator and the predictor build the same records from different sources: the simulator's HDVs
from their drawn drivers (per-driver speed factor, headway, critical gap, reaction time), the
predictor's HDVs from the prediction driver's IDM and gap-rule parameters (no noise, no reaction time).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopcli.compiled import njit
from coopcli.scene.cav import CAVParams
from coopcli.scene.index import SceneIndex
from coopcli.scene.perception import StepTables
from coopcli.scene.state import SLOW_SPEED
from coopcli.scene.step import Maneuver, StepConsts, VehicleParams

PLANNER_PERIOD = 0.2  # [s] planner cycle, 5 Hz (DESIGN.md); perception tables are refreshed at cycles
DEADLOCK_WAIT = 3.0  # [s] standing only for standing vehicles it yields to this long: the breaker acts
DEADLOCK_LINE = 5.0  # [m] "at its halt line": front at most this far before it
DEADLOCK_RELEASE = 10.0  # [s] the pick ignores standing vehicles until it enters a zone, at most this long
EXIT_MARGIN = 20.0  # [m] a vehicle this far past its exit border has left the scene


@dataclass(frozen=True)
class WorldModel:
    """The world the CAVs live in, as far as the predictor must know it to predict them exactly:
    their controller (CAVParams), the deadlock breaker, when perception is refreshed
    (perception_period [s], the planner period) and where vehicles leave (exit_margin [m])."""

    cav: CAVParams = CAVParams()
    deadlock_wait: float = DEADLOCK_WAIT
    deadlock_line: float = DEADLOCK_LINE
    deadlock_release: float = DEADLOCK_RELEASE
    perception_period: float = PLANNER_PERIOD
    exit_margin: float = EXIT_MARGIN

    def __post_init__(self) -> None:
        if self.deadlock_wait <= 0 or self.deadlock_line < 0 or self.deadlock_release <= 0:
            raise ValueError("deadlock_wait and deadlock_release must be > 0, deadlock_line >= 0")
        if not (self.perception_period > 0 and self.exit_margin >= 0):
            raise ValueError("perception_period must be > 0 and exit_margin >= 0")


@dataclass(frozen=True)
class HDVValues:
    """The HDV side of `VehicleParams`, scalars or (N,) arrays: IDM a, b [m/s^2], T [s], s0 [m],
    b_max [m/s^2], stop_margin [m], speed_factor [-], gap rule t_c, t_f [s], a_reach [m/s^2]."""

    a: float | np.ndarray
    b: float | np.ndarray
    T: float | np.ndarray
    s0: float | np.ndarray
    b_max: float | np.ndarray
    stop_margin: float | np.ndarray
    speed_factor: float | np.ndarray
    t_c: float | np.ndarray
    t_f: float | np.ndarray
    a_reach: float | np.ndarray


def neighbours(tb: StepTables, route: np.ndarray) -> tuple[np.ndarray, ...]:
    """The step's neighbour lists of vehicles on `route` (N,): lead_j, lead_q, lead_n, ent_j, ent_lo, ent_hi,
    asked_z, asked_n (see VehicleParams; lead_q (N, L): the stretch of lead_j's route on i's path, which
    `vehicle_params` turns into lead_lo / lead_hi / lead_off): who can lead whom (shared paths) and who can
    conflict with whom where.
    They depend on the map and the routes only: cached per (map tables, routes); read-only use."""
    key = (id(tb), route.tobytes())
    hit = _NEIGHBOURS.get(key)
    if hit is None or hit[0] is not tb:
        if len(_NEIGHBOURS) >= NEIGHBOURS_CACHE:
            _NEIGHBOURS.clear()
        hit = (tb, _neighbour_lists(tb, route))
        _NEIGHBOURS[key] = hit
    return hit[1]


NEIGHBOURS_CACHE = 256  # route vectors remembered (a run sees a few dozen; the cache is cleared when full)
_NEIGHBOURS: dict[tuple[int, bytes], tuple[StepTables, tuple[np.ndarray, ...]]] = {}


def _padded_rows(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of mask (N, M) bool the column indices of its True entries, ascending, left-aligned
    in a (N, max(count, 1)) int table padded with 0, and the counts (N,)."""
    count = mask.sum(axis=1).astype(np.intp)
    width = max(int(count.max(initial=0)), 1)
    if mask.shape[1] < width:  # no columns at all
        return np.zeros((len(mask), width), dtype=np.intp), count
    order = np.argsort(~mask, axis=1, kind="stable")[:, :width]
    keep = np.arange(width)[None, :] < count[:, None]
    return np.where(keep, order, 0).astype(np.intp), count


def _neighbour_lists(tb: StepTables, route: np.ndarray) -> tuple[np.ndarray, ...]:
    n = len(route)
    ar = np.arange(n)
    other = ar[:, None] != ar[None, :]
    n_s = tb.sh_valid.shape[2]
    can_lead = tb.sh_valid[route[:, None], route[None, :]] & other[..., None]  # (N, N, S): j leads i in stretch q
    lead, lead_n = _padded_rows(can_lead.reshape(n, n * n_s))
    lead_j, lead_q = (lead // n_s).astype(np.intp), (lead % n_s).astype(np.intp)
    n_q = tb.route_zones.shape[1]
    z = tb.route_zones[route]  # (N, Q) zone q of i's route
    on = np.arange(n_q)[None, :] < tb.n_route_zones[route][:, None]  # (N, Q)
    # ent[i, q, j]: j may conflict with i in i's q-th zone
    ent = tb.conflict_any[route[:, None, None], route[None, None, :], z[:, :, None]] & other[:, None, :] & on[..., None]
    per_q = ent.sum(axis=2).astype(np.intp)  # (N, Q)
    ent_hi = np.where(on, np.cumsum(per_q, axis=1), 0).astype(np.intp)
    ent_lo = np.where(on, ent_hi - per_q, 0).astype(np.intp)
    flat, _ = _padded_rows(ent.reshape(n, n_q * n))
    ent_j = (flat % max(n, 1)).astype(np.intp)
    asked = np.zeros((n, tb.target_u.shape[1]), dtype=bool)  # asked[j, z]: some vehicle's entries read j in z
    ii, qq, jj = np.nonzero(ent)
    asked[jj, z[ii, qq]] = True
    asked_z, asked_n = _padded_rows(asked)
    return lead_j, lead_q, lead_n, ent_j, ent_lo, ent_hi, asked_z, asked_n


def vehicle_params(cav: np.ndarray, cp: CAVParams, hdv: HDVValues, route: np.ndarray, length: np.ndarray,
                   lag: np.ndarray, s_leave: np.ndarray, tb: StepTables, known: np.ndarray | None = None,
                   external: np.ndarray | None = None) -> VehicleParams:
    """Per-slot parameters: the CAV controller's where cav (N,) is set, the HDV values elsewhere
    (known, external: see VehicleParams; default none external, all others known: an external
    vehicle's decisions are not what it does), with the neighbour lists of the routes on map tb."""
    n = len(route)
    ext = np.zeros(n, dtype=bool) if external is None else np.ascontiguousarray(external, dtype=bool)
    lead_j, lead_q, lead_n, ent_j, ent_lo, ent_hi, asked_z, asked_n = neighbours(tb, np.asarray(route, dtype=np.intp))

    def pick(c: float, h) -> np.ndarray:
        return np.where(cav, c, h).astype(np.float64, copy=False)

    route = np.ascontiguousarray(route, dtype=np.intp)
    hl = 0.5 * np.asarray(length, dtype=np.float64)
    # the leader search's bounds per (i, e) (the step computed them every step; same operations, same bits)
    r_i, r_j = route[:, None], route[lead_j]
    lead_lo = np.ascontiguousarray(tb.sh_lo[r_i, r_j, lead_q] - hl[lead_j])
    lead_hi = np.ascontiguousarray(tb.sh_hi[r_i, r_j, lead_q] + hl[lead_j])
    lead_off = np.ascontiguousarray(tb.sh_off[r_i, r_j, lead_q])
    return VehicleParams(
        route=route, hl=hl,
        length=np.asarray(length, dtype=np.float64), cav=np.ascontiguousarray(cav, dtype=bool),
        a=pick(cp.a_max, hdv.a), b=pick(cp.b, hdv.b), T=pick(cp.T, hdv.T), s0=pick(cp.s0, hdv.s0),
        b_max=pick(cp.b_max, hdv.b_max), stop_margin=pick(cp.stop_margin, hdv.stop_margin),
        speed_factor=pick(1.0, hdv.speed_factor), t_c=pick(cp.critical_gap, hdv.t_c), t_f=pick(cp.follow_up, hdv.t_f),
        a_reach=pick(cp.a_reach, hdv.a_reach), lag=np.where(cav, 0, lag).astype(np.intp),
        s_leave=np.ascontiguousarray(s_leave, dtype=np.float64),
        known=~ext if known is None else np.ascontiguousarray(known, dtype=bool), external=ext,
        lead_j=lead_j, lead_n=lead_n, lead_lo=lead_lo, lead_hi=lead_hi, lead_off=lead_off, ent_j=ent_j, ent_lo=ent_lo,
        ent_hi=ent_hi, asked_z=asked_z, asked_n=asked_n,
        group=np.zeros(n, dtype=np.intp))


_SLOT_LISTS = ("lead_j", "ent_j")  # neighbour lists that hold slots (shifted to the run's slots)
# (N, width) lists whose width differs between runs
_PADDED = ("lead_j", "lead_lo", "lead_hi", "lead_off", "ent_j", "asked_z")


def batched_params(vps: Sequence[VehicleParams]) -> VehicleParams:
    """Several independent runs' per-slot parameters as the slots of one world: run r's N_r slots
    follow the runs before it, its neighbour lists point at its own slots only, and group = r (so no
    vehicle ever sees another run's, and the deadlock breaker picks per run)."""
    offsets = np.cumsum([0] + [len(vp.route) for vp in vps])
    fields = {}
    for name in VehicleParams._fields:
        parts = [getattr(vp, name) for vp in vps]
        if name == "group":
            parts = [np.full(len(vp.route), r, dtype=np.intp) for r, vp in enumerate(vps)]
        elif name in _PADDED:
            # zero-padded to the widest run's lists (one write per run: np.pad costs ~50 us a call)
            out = np.zeros((int(offsets[-1]), max(p.shape[1] for p in parts)), dtype=np.result_type(*parts))
            for p, a, b in zip(parts, offsets[:-1], offsets[1:]):
                out[a:b, :p.shape[1]] = p + a if name in _SLOT_LISTS else p
            fields[name] = out
            continue
        fields[name] = np.ascontiguousarray(np.concatenate(parts, axis=0))
    return VehicleParams(**fields)


def step_consts(world: WorldModel, dt: float, *, v_floor: float, impatience: float = 0.0, gap_weight: float = 0.0,
                v_ref: float = 1.0) -> StepConsts:
    """The shared constants of the step: the world's, dt [s], and the human judgement of others'
    speeds (`simulation.hdv.judged_speed`: v_floor [m/s], gap_weight [-], v_ref [m/s]; impatience [s/s])."""
    cp = world.cav
    return StepConsts(dt=float(dt), slow_speed=SLOW_SPEED, a_reach_cav=cp.a_reach, a_max_cav=cp.a_max,
                      b_max_cav=cp.b_max, jerk_max=cp.jerk_max, impatience=float(impatience), v_floor=float(v_floor),
                      gap_weight=float(gap_weight), v_ref=float(v_ref), deadlock_wait=world.deadlock_wait,
                      deadlock_line=world.deadlock_line, deadlock_release=world.deadlock_release)


def leave_at(sx: np.ndarray, route_len: np.ndarray, exit_margin: float) -> np.ndarray:
    """(N,) [m] centre arc length past which a vehicle's trip is over: exit_margin past its exit
    border sx, or 0.5 m before its route's end. A route may end at its exit border (real maps drawn
    up to the scene edge): then the vehicle leaves once past the border, never before it (the trip
    would not count as completed)."""
    return np.maximum(np.minimum(sx + exit_margin, route_len - 0.5), sx)


def leave_lines(idx: SceneIndex, exit_margin: float) -> np.ndarray:
    """(R,) [m] each route's leave line (`leave_at` of its exit border, of its end where the index
    has no borders) at exit_margin [m]: where the simulator removes a vehicle, the roll lets it
    leave and the collision check stops seeing it. Cached on the index per margin; read-only."""
    return idx.derived(f"_leave_lines_{float(exit_margin).hex()}", lambda: _leave_lines(idx, float(exit_margin)))


def _leave_lines(idx: SceneIndex, exit_margin: float) -> np.ndarray:
    s_exit = idx.s_exit if idx.s_exit is not None else idx.length
    out = leave_at(s_exit, idx.length, exit_margin)
    out.flags.writeable = False  # shared by every caller of the index
    return out


def empty_maneuver(m: int, n: int, n_z: int) -> Maneuver:
    """m maneuver rows without pairs, NC lists or t_min."""
    return Maneuver(priority=np.zeros((m, n, n), dtype=bool), nc=np.zeros((m, n, n), dtype=bool),
                    t_min=np.full((m, n, n_z), -np.inf))


def clear_slot(man: Maneuver, row: int, i: int) -> None:
    """Slot i of maneuver row `row` starts a new trip: no pairs, NC entries or t_min (in place)."""
    man.t_min[row, i] = -np.inf
    man.priority[row, i, :] = man.priority[row, :, i] = False
    man.nc[row, i, :] = man.nc[row, :, i] = False


def t_min_table(vehicle: np.ndarray, zone: np.ndarray, t_min: np.ndarray, n: int, n_z: int) -> np.ndarray:
    """(N, Z) [s] the t_min each CAV honours per zone from constraint rows (the latest of its finite
    rows; -inf: none): how the CAVs read a plan and how the predictor applies one (compiled: a cycle
    reads two plans; `t_min_table_numpy`: the reference)."""
    return _t_min_table(vehicle, zone, t_min, n, n_z)


@njit(cache=True)
def _t_min_table(vehicle, zone, t_min, n, n_z):
    tm = np.full((n, n_z), -np.inf)
    for r in range(len(t_min)):
        e = t_min[r]
        if abs(e) < np.inf and e >= tm[vehicle[r], zone[r]]:  # >=: of equal rows the later, as np.maximum
            tm[vehicle[r], zone[r]] = e
    return tm


def t_min_table_numpy(vehicle: np.ndarray, zone: np.ndarray, t_min: np.ndarray, n: int, n_z: int) -> np.ndarray:
    """`t_min_table` as array expressions (the reference)."""
    tm = np.full((n, n_z), -np.inf)
    fin = np.isfinite(t_min)
    if fin.any():  # (ufunc.at costs more than the rest, even with no rows)
        np.maximum.at(tm, (vehicle[fin], zone[fin]), t_min[fin])
    return tm
