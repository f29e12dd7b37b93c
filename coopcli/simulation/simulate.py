"""`simulate_run`: one mixed-traffic run of a scenario map under a planner -> SimRun.

Fixed step `dt`; each step: (planner cycle every `planner_period`: snapshot -> plan, received by
the CAVs `latency` later), accelerations of all vehicles as one array expression, ballistic
integration, zone passages, trip ends and reinsertion, 2D rectangle collisions. Loops run over
time only (and over the rare events of a step). Deterministic: all randomness comes from
generators seeded by the scenario seed (the HDV noise has its own stream, so every planner sees the
same noise); only the measured planner run times (cycle_ms, cycle_overrun) differ between runs.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from coopcli.map.scenario import ScenarioMap
from coopcli.planning.planners import make_planner
from coopcli.planning.together import plan_together
from coopcli.planning.problem import Constraints, Plan, Planner, PlannerConfig, PlanningProblem, default_prediction_driver
from coopcli.scene.cav import CAVParams, rejects, revokes_commitment
from coopcli.scene.index import SceneIndex, build_scene_index
from coopcli.scene.perception import MapTables, StepTables, map_tables, step_tables
from coopcli.scene.state import SceneState
from coopcli.scene.step import Maneuver, StepConsts, VehicleParams, new_world, refresh_slots
from coopcli.scene.step import step as step_kernel
from coopcli.scene.step_numpy import refresh_numpy, step_numpy
from coopcli.scene.world import (
    HDVValues,
    WorldModel,
    clear_slot,
    empty_maneuver,
    batched_params,
    leave_lines,
    step_consts,
    t_min_table,
    vehicle_params,
)
from coopcli.simulation.config import SimConfig
from coopcli.simulation.hdv import PerceptionNoise
from coopcli.simulation.kernels import collide, events, events_numpy, pose
from coopcli.simulation.run import CollisionKind, SimRun
from coopcli.simulation.scenario_sampling import (SimScenario, next_reinsertion, next_reinsertion_numpy, reinsert_speed,
                                                 sample_scenario)

BIG = 1e9  # [m] "no obstacle" in masked minima
HDV_MODEL_NAME = "idm+stochastic-gap (coopcli.simulation.hdv)"


def receive_plan(cp: CAVParams, mt: MapTables, man: Maneuver, plan: Plan, trips_then: np.ndarray, t: float,
                 trip: np.ndarray, valid: np.ndarray, cav: np.ndarray, route: np.ndarray, s: np.ndarray, v: np.ndarray,
                 hl: np.ndarray) -> Maneuver | None:
    """The maneuver (one row) the CAVs act on after receiving `plan` at t [s] (computed for the trips
    `trips_then`), or None if a CAV rejects it: a constraint it cannot meet (cav.rejects) or a
    priority taken away that it can no longer give up (cav.revokes_commitment). On None the
    maneuver in force stays (emptying it took priority away from CAVs that could no longer stop)
    and the caller counts an abort. An empty plan received while nothing is in force returns man itself.
    s, v, hl (N,) [m, m/s, m]; shared by the native and SUMO loops."""
    if sends_nothing(plan) and not (man.priority[0].any() or man.nc[0].any()) and bool(np.all(man.t_min[0] == -np.inf)):
        return man  # nothing sent, nothing in force (planners without CAV pairs, every cycle): it stays so
    same = (trips_then == trip) & valid & cav
    c = plan.constraints
    keep = same[c.vehicle] & same[c.partner]
    if not keep.all():  # rows of vehicles that left or were reinserted since the snapshot drop out
        c = Constraints(c.vehicle[keep], c.zone[keep], c.partner[keep], c.s[keep], c.t_min[keep], c.t_max[keep])
    front, rear = s + hl, s - hl
    if len(c) and np.any(rejects(cp, t, front, rear, v, mt.v_cap[route], c.vehicle, c.s, c.t_min, c.t_max, hl)):
        return None
    ok_pair = same[:, None] & same[None, :]
    old, new = man.priority[0], plan.priority & ok_pair
    if (old & ~new).any():  # only a pair in force that the plan drops can be taken away
        # cz[i, j, z]: the true routes of i and j conflict in zone z (both in the scene)
        cz = mt.conflict[:, route][:, :, route].transpose(1, 2, 0) & valid[:, None, None] & valid[None, :, None]
        if np.any(revokes_commitment(cp, front, rear, v, mt.own_stop[route], mt.own_target[route], cz, old, new)):
            return None
    n, n_z = man.t_min.shape[1:]
    tm = t_min_table(c.vehicle, c.zone, c.t_min, n, n_z)
    return Maneuver(priority=new[None], nc=(plan.nc & ok_pair)[None], t_min=tm[None])


def world_model(cfg: SimConfig) -> WorldModel:
    """What the planner must know of the simulated world to predict its CAVs exactly."""
    return WorldModel(cav=cfg.cav, deadlock_wait=cfg.deadlock_wait, deadlock_line=cfg.deadlock_line,
                      deadlock_release=cfg.deadlock_release, perception_period=cfg.planner_period,
                      exit_margin=cfg.exit_margin)


def planner_config(cfg: SimConfig) -> PlannerConfig:
    """The planner's config in this simulation: it predicts at the simulator's step dt and applies the
    previous maneuver until its plan is received (the latency), as the CAVs do."""
    return replace(cfg.planner, dt=cfg.dt, keep_previous_for=cfg.latency)


def sim_vehicle_params(cav: np.ndarray, cfg: SimConfig, drivers, route: np.ndarray, length: np.ndarray,
                       s_leave: np.ndarray, tb: StepTables) -> VehicleParams:
    """The step's per-slot parameters of a simulated run: CAVs by their controller, HDVs by their drawn
    drivers (speed factor, headway, critical gap, reaction time) and the shared HDV constants."""
    hp, dr = cfg.hdv, drivers
    hdv = HDVValues(a=hp.a, b=hp.b, T=dr.T, s0=hp.s0, b_max=hp.b_max, stop_margin=hp.stop_margin,
                    speed_factor=dr.speed_factor, t_c=dr.t_c, t_f=dr.t_f, a_reach=hp.a_reach)
    return vehicle_params(cav, cfg.cav, hdv, route, length, np.rint(dr.reaction / cfg.dt).astype(np.intp), s_leave, tb)


def sim_step_consts(cfg: SimConfig) -> StepConsts:
    hp = cfg.hdv
    return step_consts(world_model(cfg), cfg.dt, v_floor=hp.v_floor_major, impatience=hp.impatience,
                       gap_weight=hp.gap_distance_weight, v_ref=hp.gap_reference_speed)


def entered_at_insertion(t: float, s: float, s_entry: float) -> bool:
    """A vehicle (re)inserted at t [s] > 0 at centre s [m] at or past its route's entry border s_entry
    (a real map drawn only up to the junction: the route starts inside the scene) has entered the
    scene at its insertion."""
    return t > 0 and s >= s_entry


_INDEX: dict[int, tuple[ScenarioMap, SceneIndex]] = {}


def scene_index(m: ScenarioMap) -> SceneIndex:
    """The map's SceneIndex, built once per map object (not per step or run)."""
    hit = _INDEX.get(id(m))
    if hit is None or hit[0] is not m:
        if len(_INDEX) > 32:
            _INDEX.clear()
        hit = (m, build_scene_index(m))
        _INDEX[id(m)] = hit
    return hit[1]


def route_exits(m: ScenarioMap) -> np.ndarray:
    """(R,) [m] arc length where each route leaves the scene."""
    return np.array([r.s_exit for r in m.routes])


def model_digest(obj: object) -> str:
    return hashlib.sha256(repr(obj).encode()).hexdigest()[:16]


def simulate_run(scenario: ScenarioMap, planner: str | Planner, cav_share: float, seed: int,
                 config: SimConfig = SimConfig(), *, on_cycle: Callable[[dict], None] | None = None,
                 sim_scenario: SimScenario | None = None, reference: bool = False) -> SimRun:
    """Simulate `config.duration` seconds of `scenario` with `planner` at `cav_share` CAVs.

    planner: a registered planner's name, or a Planner object (benches: a held plan).
    on_cycle: called with every cycle's plan-log record (see `coopcli.simulation.io`).
    sim_scenario: the traffic (default: `sample_scenario(index, route_exits(m), seed, n_vehicles, hdv)`).
    reference: step with the numpy reference functions instead of the compiled kernels (tests: same run).
    """
    spec = RunSpec(planner, cav_share, seed, sim_scenario, on_cycle)
    return simulate_runs(scenario, [spec], config, reference=reference)[0]


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch (`simulate_runs`): planner (a name or a Planner object), CAV share, seed,
    the traffic (None: sampled from the seed) and a plan-log callback (None: none)."""

    planner: str | Planner
    cav_share: float
    seed: int
    sim_scenario: SimScenario | None = None
    on_cycle: Callable[[dict], None] | None = None


class _Run:
    """The per-run part of a batch: its slots blk of the shared world, its planner and plan queue,
    its records (views of the batch's, `RunLog.block`) and counters."""

    def __init__(self, spec: RunSpec, sc: SimScenario, cfg: SimConfig, blk: slice, log: RunLog) -> None:
        self.spec, self.sc, self.blk = spec, sc, blk
        self.pl = spec.planner if isinstance(spec.planner, Planner) else make_planner(spec.planner, planner_config(cfg))
        self.name = self.pl.name if isinstance(spec.planner, Planner) else spec.planner  # a name keeps its flags
        self.cav = sc.cav_mask(spec.cav_share)
        self.noise = PerceptionNoise(np.random.default_rng(np.random.SeedSequence([int(sc.seed), 0xD71E])), sc.n, cfg.dt,
                                     cfg.hdv.noise_correlation, int(round(cfg.duration / cfg.dt)))
        self.log = log
        self.pending: list[tuple[float, Plan, np.ndarray]] = []  # (receive time, plan, trips at snapshot)
        self.previous: Plan | None = None
        self.n_aborts = 0
        self.n_violations = 0
        self.quiet = False  # known: nothing is in force (no pair, NC entry or t_min); reinsertion only clears


def run_state(seen: SceneState, b: slice) -> SceneState:
    """The scene of one run: its slots b of the batch's observed state, with empty NC lists."""
    n = b.stop - b.start
    return SceneState(route=seen.route[b], s=seen.s[b], v=seen.v[b], a=seen.a[b], length=seen.length[b],
                      width=seen.width[b], is_cav=seen.is_cav[b], t_slow=seen.t_slow[b],
                      candidate_routes=seen.candidate_routes[b], nc=np.zeros((n, n), dtype=bool), valid=seen.valid[b])


def simulate_runs(scenario: ScenarioMap, specs: Sequence[RunSpec], config: SimConfig = SimConfig(), *,
                  reference: bool = False, joined: bool = True) -> list[SimRun]:
    """`simulate_run` of several independent runs of one map, stepped together: their vehicles are
    the slots of ONE world (`scene.world.batched_params`: no vehicle sees another run's), so the
    step's and the loop's Python cost is paid once per time step for all runs. Each run keeps its own
    traffic, noise stream, planner, plan queue and records: every run is what `simulate_run` gives
    alone, bit for bit (tests/simulation/test_batch.py). joined: the runs' planner cycles run side by
    side, predictions joined (`planning.together`; not in realtime mode, where a cycle's own run time
    decides an overrun); False: each run plans alone (the same plans)."""
    step_fn = step_numpy if reference else step_kernel
    refresh = refresh_numpy if reference else refresh_slots
    events_fn = events_numpy if reference else events
    reinsert_fn = next_reinsertion_numpy if reference else next_reinsertion
    cfg = config
    idx = scene_index(scenario)
    mt = map_tables(idx)
    tb = step_tables(idx)
    driver = cfg.prediction_driver if cfg.prediction_driver is not None else default_prediction_driver()
    n_z = mt.own_stop.shape[1]
    dt = cfg.dt
    n_steps = int(round(cfg.duration / dt))
    period = int(round(cfg.planner_period / dt))
    cp, hp = cfg.cav, cfg.hdv
    s_entry = np.array([r.s_entry for r in scenario.routes])
    s_exit = np.array([r.s_exit for r in scenario.routes])
    drawn: dict[int, SimScenario] = {}  # a seed's scenario, drawn once for all its runs (planners x shares)

    def scenario_of(sp: RunSpec) -> SimScenario:
        if sp.sim_scenario is not None:
            return sp.sim_scenario
        if sp.seed not in drawn:
            drawn[sp.seed] = sample_scenario(idx, route_exits(scenario), sp.seed, cfg.n_vehicles, hp)
        return drawn[sp.seed]

    scs = [scenario_of(sp) for sp in specs]
    T1 = n_steps + 1
    n = sum(sc.n for sc in scs)
    glog = RunLog.empty(T1, n, n_z)  # the batch's records; each run's RunLog holds views of its slots
    runs, vps, lo = [], [], 0
    for sp, sc in zip(specs, scs):
        blk = slice(lo, lo + sc.n)
        run = _Run(sp, sc, cfg, blk, glog.block(blk))
        runs.append(run)
        vps.append(sim_vehicle_params(run.cav, cfg, sc.drivers, sc.route, sc.length,
                                      leave_lines(idx, cfg.exit_margin)[sc.route], tb))
        lo += sc.n
    vp = batched_params(vps)
    run_of = vp.group  # the run of each slot
    cav = np.concatenate([r.cav for r in runs])
    length = np.concatenate([r.sc.length for r in runs])
    width = np.concatenate([r.sc.width for r in runs])
    route = np.concatenate([r.sc.route for r in runs])
    hl = 0.5 * length
    sx_slot = s_exit[route]
    se_slot = s_entry[route]  # (a slot keeps its route: reinsertion starts it on it again)
    consts = sim_step_consts(cfg)
    n_buf = int(vp.lag.max()) + 1
    v_noise = np.where(cav, 0.0, np.concatenate([r.sc.drivers.noise for r in runs]))
    noise = PerceptionNoise.joined([r.noise for r in runs])

    w = new_world(1, np.concatenate([r.sc.s for r in runs]), np.concatenate([r.sc.v for r in runs]), np.zeros(n),
                  np.ones(n, dtype=bool), n_buf)
    s, v, a, valid = w.s[0], w.v[0], w.a[0], w.valid[0]  # views: the step updates them in place
    trip, pass_of = glog.trip, glog.pass_of
    i_stop, i_target = mt.own_stop[route], mt.own_target[route]

    def start_trip(k: int, t: float) -> None:
        runs[run_of[k]].log.start_trip(k - runs[run_of[k]].blk.start, t, int(route[k]), bool(cav[k]),
                                       entered_at_insertion(t, float(s[k]), float(s_entry[route[k]])), mt.on_zone[route[k]])

    for k in range(n):
        start_trip(k, 0.0)

    gx, gy = np.ascontiguousarray(idx.grid_xy[..., 0]), np.ascontiguousarray(idx.grid_xy[..., 1])
    gh = idx.grid_heading
    rec, rec_route, rec_trip = glog.rec, glog.rec_route, glog.rec_trip

    def record(step: int, t_now: float) -> None:
        """Store the state of `step` and record new collisions (one pose evaluation for both)."""
        if reference:
            x, y, h = idx.pose_xyh(route, s)
        else:
            x, y, h, beyond = pose(gx, gy, gh, idx.length, idx.ds, route, s)
            if (beyond > 0).any():  # beyond the route's end the last piece goes on straight
                x += beyond * np.cos(h)
                y += beyond * np.sin(h)
        rec["s"][step], rec["v"][step], rec["a"][step] = s, v, a
        rec["x"][step], rec["y"][step], rec["heading"][step] = x, y, h
        rec_route[step] = route
        rec_trip[step] = np.where(valid, trip, -1)
        for ia, ib in collide(x, y, np.cos(h), np.sin(h), length, width, valid, vp.group):
            log = runs[run_of[ia]].log
            note_collision(int(trip[ia]), int(trip[ib]), bool(cav[ia]), bool(cav[ib]), t_now, log.seen_pairs, log.colls)

    man = empty_maneuver(1, n, n_z)
    mrow = np.zeros(1, dtype=np.intp)
    refresh(tb, vp, w, 0, 0, n)
    record(0, 0.0)
    wm = world_model(cfg)

    for step in range(n_steps):
        t = step * dt
        # --- planner cycle (the perception regions are refreshed at every cycle)
        if step % period == 0:
            refresh(tb, vp, w, 0, 0, n)
            seen = observed_state(idx, mt, route, s, v, a, length, width, cav, valid, w.t_slow[0], np.zeros((0, 0), dtype=bool),
                                  cfg.hdv_routes_known)
            problems = [PlanningProblem(idx, run_state(seen, r.blk), t, r.previous, driver, wm) for r in runs]
            # the runs' cycles side by side, their predictions joined (each plan is the one made alone)
            # (realtime: an overrun decides, so every cycle is timed alone)
            plans = plan_together([r.pl for r in runs], problems) if joined and not cfg.realtime and len(runs) > 1 \
                else [r.pl.plan(pb) for r, pb in zip(runs, problems)]
            for r, pb, plan in zip(runs, problems, plans):
                b = r.blk
                r.previous = record_cycle(plan, pb, cfg, trip[b], cav[b] & valid[b], r.log.cycles, r.pending,
                                          r.spec.on_cycle)
        # --- CAVs receive plans
        for r in runs:
            b = r.blk
            while r.pending and r.pending[0][0] <= t + 1e-9:
                _, plan, trips_then = r.pending.pop(0)
                if r.quiet and sends_nothing(plan):
                    continue  # nothing sent, nothing in force: what receive_plan returns is the maneuver as it is
                in_force = Maneuver(priority=man.priority[:, b, b], nc=man.nc[:, b, b], t_min=man.t_min[:, b])
                received = receive_plan(cp, mt, in_force, plan, trips_then, t, trip[b], valid[b], cav[b], route[b], s[b],
                                        v[b], hl[b])
                if received is None:
                    r.n_aborts += 1
                    r.previous = None
                elif received is in_force:  # (receive_plan's "nothing sent, nothing in force")
                    r.quiet = True
                else:
                    man.priority[:, b, b], man.nc[:, b, b], man.t_min[:, b] = received
                    r.quiet = False

        # --- THE step (coopcli.scene.step): decisions, deadlock breaker, accelerations, integration
        s_old = s.copy()
        valid_old = valid.copy()
        pf = np.exp(v_noise * noise.step())[None]  # perceived / true distance
        step_fn(tb, vp, consts, w, man, mrow, pf, t, step)
        # events of the step: front over a stop line, rear over a target line, scene entry / exit
        enter, t_enter, leave, t_exit, entered, ended, t_end = events_fn(s_old, s, valid_old, hl, i_stop, i_target,
                                                                         pass_of, se_slot, sx_slot, t, dt)
        for (i, z), tc in zip(enter.tolist(), t_enter.tolist()):
            r = runs[run_of[i]]
            r.log.passes["t_enter"][pass_of[i, z]] = tc
            if cav[i] and man.t_min[0, i, z] > tc + 1e-6:
                r.n_violations += 1
        for (i, z), tc in zip(leave.tolist(), t_exit.tolist()):
            runs[run_of[i]].log.passes["t_exit"][pass_of[i, z]] = tc
        for i in entered.tolist():
            runs[run_of[i]].log.trips["entered"][trip[i]] = True
        for i, tc in zip(ended.tolist(), t_end.tolist()):
            runs[run_of[i]].log.trips["t_end"][trip[i]] = tc
        # trip ends and reinsertion (each run's slots see only their own run)
        t1 = (step + 1) * dt
        gone = valid & (s > vp.s_leave)
        changed = np.zeros(len(runs), dtype=bool)
        if gone.any():
            valid &= ~gone
            v[:] = np.where(gone, np.minimum(v, cfg.reinsert_v_cap), v)
            changed[run_of[gone]] = True
        i = 0 if t1 <= cfg.reinsert_until else n
        while i < n:  # the waiting slots in order, each placed among its run's vehicles as they are by then
            i, pos_i = reinsert_fn(idx, i, valid, run_of, route, s, v, hl, cfg.reinsert_before)
            if i < 0:
                break
            s[i], valid[i], a[i], w.t_slow[0, i] = pos_i, True, 0.0, 0.0
            v[i] = reinsert_speed(idx, int(route[i]), pos_i, float(hl[i]), float(v[i]))
            w.a_buf[0, :, i] = 0.0
            start_trip(int(i), t1)
            clear_slot(man, 0, int(i))
            changed[run_of[i]] = True
            i += 1
        for k in np.nonzero(changed)[0]:
            refresh(tb, vp, w, 0, runs[k].blk.start, runs[k].blk.stop)
        record(step + 1, t1)

    out = []
    for r in runs:
        b = r.blk
        meta = run_meta(scenario, r.name, r.spec.cav_share, r.spec.seed, cfg, driver, r.sc.n, "native", HDV_MODEL_NAME,
                        "constraint-honouring IDM (coopcli.scene.cav)")
        out.append(r.log.to_run(dt, r.cav, length[b].copy(), width[b].copy(), meta, r.n_aborts, r.n_violations,
                              int(w.n_deadlocks[0, b].sum())))
    return out


@dataclass
class RunLog:
    """What a run records, kept alike by the native and the SUMO loop: per step (T1, N) the state
    of every slot and its trip id (-1: no trip), and rows of trips, zone passages, collisions and
    planner cycles (column lists, turned into `SimRun` arrays at the end)."""

    rec: dict[str, np.ndarray]  # s, v, a, x, y, heading: (T1, N) [m, m/s, m/s^2, m, m, rad]
    rec_route: np.ndarray  # (T1, N)
    rec_trip: np.ndarray  # (T1, N)
    trip: np.ndarray  # (N,) current trip of each slot
    pass_of: np.ndarray  # (N, Z) passage row of the slot's current trip at each zone, -1: not on its route
    trips: dict[str, list]
    passes: dict[str, list]
    colls: dict[str, list]
    cycles: dict[str, list]
    seen_pairs: set[tuple[int, int]]

    @classmethod
    def empty(cls, n_samples: int, n: int, n_zones: int) -> RunLog:
        return cls(
            rec={k: np.zeros((n_samples, n)) for k in ("s", "v", "a", "x", "y", "heading")},
            rec_route=np.zeros((n_samples, n), dtype=np.intp), rec_trip=np.full((n_samples, n), -1, dtype=np.intp),
            trip=np.full(n, -1, dtype=np.intp), pass_of=np.full((n, n_zones), -1, dtype=np.intp),
            trips={k: [] for k in ("slot", "route", "cav", "t_start", "t_end", "entered")},
            passes={k: [] for k in ("trip", "zone", "t_enter", "t_exit")},
            colls={k: [] for k in ("t", "a", "b", "kind")},
            cycles={k: [] for k in ("t", "ms", "overrun", "fallback")}, seen_pairs=set())

    def block(self, blk: slice) -> RunLog:
        """The log of the slots blk (one run of a batch): views of these records, rows of its own."""
        return RunLog(rec={k: a[:, blk] for k, a in self.rec.items()}, rec_route=self.rec_route[:, blk],
                      rec_trip=self.rec_trip[:, blk], trip=self.trip[blk], pass_of=self.pass_of[blk],
                      trips={k: [] for k in self.trips}, passes={k: [] for k in self.passes},
                      colls={k: [] for k in self.colls}, cycles={k: [] for k in self.cycles}, seen_pairs=set())

    def start_trip(self, k: int, t: float, route: int, is_cav: bool, entered: bool, on_zone: np.ndarray) -> None:
        """Slot k starts a new trip at t [s] on `route`; on_zone (Z,) bool: the route's zones (one passage row each)."""
        self.trip[k] = len(self.trips["slot"])
        for key, val in (("slot", k), ("route", route), ("cav", is_cav), ("t_start", t), ("t_end", np.nan),
                         ("entered", entered)):
            self.trips[key].append(val)
        self.pass_of[k] = -1
        for z in np.nonzero(on_zone)[0]:
            self.pass_of[k, z] = len(self.passes["trip"])
            self.passes["trip"].append(int(self.trip[k]))
            self.passes["zone"].append(int(z))
            self.passes["t_enter"].append(np.nan)
            self.passes["t_exit"].append(np.nan)

    def to_run(self, dt: float, cav: np.ndarray, length: np.ndarray, width: np.ndarray, meta: dict,
               n_aborts: int, n_violations: int, n_deadlocks: int) -> SimRun:
        def arr(x, dtype=float):
            return np.asarray(x, dtype=dtype)

        trips, passes, colls, cycles = self.trips, self.passes, self.colls, self.cycles
        rec = {k: np.ascontiguousarray(x) for k, x in self.rec.items()}  # a block's views become its own arrays
        return SimRun(
            t=np.arange(len(self.rec_route)) * dt, route=np.ascontiguousarray(self.rec_route),
            trip=np.ascontiguousarray(self.rec_trip), s=rec["s"], v=rec["v"], a=rec["a"], x=rec["x"], y=rec["y"],
            heading=rec["heading"],
            slot_is_cav=cav.copy(), length=length, width=width,
            trip_slot=arr(trips["slot"], np.intp), trip_route=arr(trips["route"], np.intp),
            trip_is_cav=arr(trips["cav"], bool), trip_t_start=arr(trips["t_start"]), trip_t_end=arr(trips["t_end"]),
            trip_entered_scene=arr(trips["entered"], bool),
            pass_trip=arr(passes["trip"], np.intp), pass_zone=arr(passes["zone"], np.intp),
            pass_t_enter=arr(passes["t_enter"]), pass_t_exit=arr(passes["t_exit"]),
            coll_t=arr(colls["t"]), coll_trip_a=arr(colls["a"], np.intp), coll_trip_b=arr(colls["b"], np.intp),
            coll_kind=np.asarray(colls["kind"], dtype=object),
            cycle_ms=arr(cycles["ms"]), cycle_overrun=arr(cycles["overrun"], bool), meta=meta,
            cycle_t=arr(cycles["t"]), cycle_fallback=arr(cycles["fallback"], bool), n_aborts=n_aborts,
            tmin_violations=n_violations, n_deadlocks=n_deadlocks,
        )


def run_meta(scenario: ScenarioMap, planner: str, cav_share: float, seed: int, cfg: SimConfig, driver, n: int,
             simulator: str, hdv_model: str, cav_model: str) -> dict:
    """The run's `meta` common to both simulators (models by name and digest)."""
    return {
        "map": scenario.name, "scene_kind": scenario.kind.value, "planner": planner, "cav_share": float(cav_share),
        "seed": int(seed), "dt": cfg.dt, "duration": float(cfg.duration), "n_vehicles": n,
        "latency": cfg.latency, "realtime": cfg.realtime, "simulator": simulator,
        "hdv_model": {"name": hdv_model, "hash": cfg.hdv.digest()},
        "cav_model": {"name": cav_model, "hash": model_digest(cfg.cav)},
        "prediction_model": {"name": type(driver).__name__ + _driver_parts(driver), "hash": model_digest(driver)},
        "planner_config": model_digest(cfg.planner),
    }


def record_collisions(x: np.ndarray, y: np.ndarray, h: np.ndarray, length: np.ndarray, width: np.ndarray,
                      valid: np.ndarray, trip: np.ndarray, cav: np.ndarray, t_now: float,
                      seen_pairs: set[tuple[int, int]], colls: dict[str, list]) -> None:
    """Append every new pair of trips whose rectangles overlap now (once per pair of trips)."""
    # collide: pairs i < j whose rectangles overlap (bounding-circle prefilter, then SAT)
    for ia, ib in collide(x, y, np.cos(h), np.sin(h), length, width, valid, np.zeros(len(x), dtype=np.intp)):
        note_collision(int(trip[ia]), int(trip[ib]), bool(cav[ia]), bool(cav[ib]), t_now, seen_pairs, colls)


def note_collision(ta: int, tb: int, ca: bool, cb: bool, t_now: float, seen_pairs: set[tuple[int, int]],
                   colls: dict[str, list]) -> None:
    """Append the collision of trips ta, tb (CAVs: ca, cb) at t_now [s] unless the pair has one already."""
    key = (min(ta, tb), max(ta, tb))
    if key in seen_pairs:
        return
    seen_pairs.add(key)
    kind = CollisionKind.CAV_CAV if ca and cb else CollisionKind.HDV_HDV if not (ca or cb) else CollisionKind.CAV_HDV
    colls["t"].append(t_now)
    colls["a"].append(key[0])
    colls["b"].append(key[1])
    colls["kind"].append(kind.value)


def sends_nothing(plan: Plan) -> bool:
    """The plan holds no constraint, priority pair or NC entry."""
    return not (len(plan.constraints) or plan.priority.any() or plan.nc.any())


def observed_state(idx: SceneIndex, mt, route: np.ndarray, s: np.ndarray, v: np.ndarray, a: np.ndarray,
                   length: np.ndarray, width: np.ndarray, cav: np.ndarray, valid: np.ndarray,
                   t_slow: np.ndarray, nc: np.ndarray, hdv_routes_known: bool = False) -> SceneState:
    """The scene as the edge server sees it: CAVs with their routes, HDVs with every route of their
    entry (hdv_routes_known, a diagnostic: with their true routes too)."""
    own = np.eye(idx.n_routes, dtype=bool)[route]
    cand_routes = own if hdv_routes_known else np.where(cav[:, None], own, mt.same_entry[route])
    return SceneState(route=np.where(valid, route, 0), s=np.where(valid, s, 0.0), v=np.where(valid, v, 0.0),
                      a=np.where(valid, a, 0.0), length=length, width=width, is_cav=cav & valid,
                      t_slow=np.where(valid, t_slow, 0.0), candidate_routes=cand_routes, nc=nc, valid=valid.copy())


def plan_cycle(pl, problem: PlanningProblem, cfg: SimConfig, trip: np.ndarray, cav_valid: np.ndarray,
               cycles: dict[str, list], pending: list, on_cycle: Callable[[dict], None] | None) -> Plan | None:
    """One planner cycle: plan, then `record_cycle`."""
    return record_cycle(pl.plan(problem), problem, cfg, trip, cav_valid, cycles, pending, on_cycle)


def record_cycle(plan: Plan, problem: PlanningProblem, cfg: SimConfig, trip: np.ndarray, cav_valid: np.ndarray,
                 cycles: dict[str, list], pending: list, on_cycle: Callable[[dict], None] | None) -> Plan | None:
    """Record a cycle's plan and run time, queue the plan for the CAVs after the V2X latency (realtime
    mode: an overrun keeps the previous maneuver); returns the new previous plan."""
    overrun = plan.run_ms > cfg.budget * 1e3
    cycles["t"].append(problem.t)
    cycles["ms"].append(plan.run_ms)
    cycles["overrun"].append(overrun)
    cycles["fallback"].append(plan.fallback)
    previous = problem.previous
    if not (cfg.realtime and overrun):
        pending.append((problem.t + cfg.latency, plan, trip.copy()))
        previous = plan
    if on_cycle is not None:
        on_cycle(_log_record(plan, trip, cav_valid, overrun and cfg.realtime))
    return previous


def _driver_parts(driver: object) -> str:
    parts = [type(getattr(driver, k)).__name__ for k in ("acc", "gap") if hasattr(driver, k)]
    return f"({'+'.join(parts)})" if parts else ""


def _log_record(plan: Plan, trip: np.ndarray, cav: np.ndarray, dropped: bool) -> dict:
    """One plan-log line: time, run time, and per CAV its constraints (s, t_min, t_max; None for
    unbounded) and NC list (slot indices)."""
    c: Constraints = plan.constraints

    def num(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    man = []
    for i in np.nonzero(cav)[0]:
        rows = np.nonzero(c.vehicle == i)[0]
        man.append({
            "cav": int(i), "trip": int(trip[i]),
            "constraints": [[float(c.s[r]), num(c.t_min[r]), num(c.t_max[r])] for r in rows],
            "zones": [int(c.zone[r]) for r in rows],
            "nc": [int(j) for j in np.nonzero(plan.nc[i])[0]],
        })
    return {"t": float(plan.t), "run_ms": float(plan.run_ms), "fallback": bool(plan.fallback),
            "dropped": bool(dropped), "priority": [[int(i), int(j)] for i, j in zip(*np.nonzero(plan.priority))],
            "maneuvers": man}
