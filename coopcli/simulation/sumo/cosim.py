"""`simulate_run_sumo`: the native run's loop with SUMO moving the vehicles -> the same `SimRun`.

Human drivers (HDVs) are SUMO's (Krauss car following, SUMO junction model, lane changes) with
each slot's drawn speed factor and time headway. CAVs are driven by coop's CAV motion planner
(THE step of `coopcli.scene.step`, as in the native simulator: constraints, conservative gap
acceptance, NC lists, jerk limit) through libsumo: each step the CAV's commanded speed
v + a dt is set with `setSpeed` under speed mode `CAV_SPEED_MODE` = 33: SUMO keeps the safe speed
to the vehicle ahead (bit 0, so it stays collision-free behind HDVs) but disregards right of way
at junctions (bit 3 off: approaching foes, bit 5 on: foes inside) and red lights (bit 4 off), so
coop's constraints and gap acceptance decide where a CAV goes. Two SUMO-specific guards: the
shield (shield.py) caps every CAV's command so it can stop before any other vehicle's present
footprint (SUMO HDVs stand where coop's HDV model never would, e.g. at SUMO's internal left-turn
stop inside a coop zone), and coop's guess that an HDV yields is not used (SUMO decides that). A
CAV commanded to stand for GRIDLOCK_WAIT is handed to SUMO's rules for GRIDLOCK_HAND, still
under the shield's cap (docs/sumo.md). The edge server
(planner) sees the scene as SUMO reports it: positions (projected onto the coop routes), speeds
and accelerations. Traffic is the native scenario sampling (same seed -> same routes, spawns,
drivers and CAV ranking), spawned and reinserted through `vehicle.add` at the mapped SUMO lane
positions. Zone passages, trips, collisions (2D rectangles of the SUMO poses) and t_min
violations are recorded as in the native simulator, so `coopcli.metrics` is unchanged. The rules
both loops share are the native functions, not copies: receiving a plan (`receive_plan`: rejection,
a rejected plan keeps the maneuver in force), the trip end (`leave_lines`), reinsertion
(`reinsert_position`, `reinsert_speed`) and entry at insertion (`entered_at_insertion`). SUMO's
own addition: a vehicle SUMO ends at its route's end has left the scene (its trip ends).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from coopcli.map.scenario import ScenarioMap
from coopcli.planning.planners import make_planner
from coopcli.planning.problem import Plan, PlanningProblem, default_prediction_driver
from coopcli.scene.perception import map_tables, step_tables
from coopcli.scene.state import SLOW_SPEED
from coopcli.scene.step import V_STAND, new_world, refresh_regions, step
from coopcli.scene.world import clear_slot, empty_maneuver
from coopcli.simulation.config import SimConfig
from coopcli.simulation.run import SimRun
from coopcli.simulation.scenario_sampling import SimScenario, reinsert_position, reinsert_speed, sample_scenario
from coopcli.simulation.simulate import (
    entered_at_insertion,
    leave_lines,
    observed_state,
    plan_cycle,
    receive_plan,
    record_collisions,
    run_meta,
    RunLog,
    planner_config,
    route_exits,
    scene_index,
    sim_step_consts,
    sim_vehicle_params,
    world_model,
)
from coopcli.simulation.sumo.env import binary, sumo_version, traci_module
from coopcli.simulation.sumo.network import SumoNet, scene_net
from coopcli.simulation.sumo.shield import shield_speed

CAV_SPEED_MODE = 33  # bit 0: safe speed to the leader; bit 5: disregard right of way in junctions; bits 1-4 off
SUMO_SPEED_MODE = 31  # SUMO's default (full junction logic): a CAV handed to SUMO by the gridlock fallback
GRIDLOCK_WAIT = 10.0  # [s] a CAV commanded to stand this long is driven by SUMO for GRIDLOCK_HAND s
GRIDLOCK_HAND = 5.0  # [s]
HDV_MODEL_NAME = "SUMO Krauss + SUMO junction model (coopcli.simulation.sumo)"
PROJECT_BACK = 3.0  # [m] a vehicle's new arc length is searched in [s_prev - this, s_prev + v dt + PROJECT_AHEAD]
PROJECT_AHEAD = 6.0  # [m]
EMERGENCY_EXTRA = 2.0  # [m/s^2] a CAV's emergency deceleration in SUMO: b_max + this
ARRIVE_SLACK = 2.0  # [m] SUMO's route end may lie this much before coop's (route mapping deviation <= 1.5 m)

_NETS: dict[tuple[int, str], tuple[ScenarioMap, SumoNet]] = {}


def sumo_net(m: ScenarioMap, map_path: Path | None = None) -> SumoNet:
    """The scene's SUMO net and route mapping, built once per map object."""
    key = (id(m), str(map_path))
    hit = _NETS.get(key)
    if hit is None or hit[0] is not m:
        hit = (m, scene_net(m, map_path))
        _NETS[key] = hit
    return hit[1]


class SumoSession:
    """One SUMO instance (libsumo is one per process): vehicles, routes, and the coop <-> SUMO frames."""

    def __init__(self, net: SumoNet, idx, dt: float, seed: int, cfg: SimConfig, sc: SimScenario, cav: np.ndarray):
        self.tc = traci_module()
        self.net, self.idx, self.dt = net, idx, dt
        args = [str(binary("sumo")), "-n", str(net.net_file), "--step-length", str(dt), "--step-method.ballistic", "true",
                "--seed", str(int(seed) % (2**31)), "--no-step-log", "true", "--no-warnings", "true",
                "--time-to-teleport", "-1", "--collision.action", "warn", "--collision.check-junctions", "true",
                "--default.speeddev", "0", "--no-duration-log", "true", "--error-log", os.devnull, "--ignore-route-errors", "true", "--begin", "0"]
        try:
            self.tc.close()
        except Exception:  # noqa: BLE001 - nothing was running
            pass
        self.tc.start(args)
        cp, hp = cfg.cav, cfg.hdv
        vt = self.tc.vehicletype
        vt.copy("DEFAULT_VEHTYPE", "hdv")
        vt.copy("DEFAULT_VEHTYPE", "cav")
        for t in ("hdv", "cav"):
            vt.setLength(t, float(sc.length[0]))
            vt.setWidth(t, float(sc.width[0]))
        vt.setMinGap("hdv", hp.s0)
        vt.setMinGap("cav", cp.s0)
        vt.setAccel("cav", cp.a_max)
        vt.setDecel("cav", cp.b_max)
        vt.setEmergencyDecel("cav", cp.b_max + EMERGENCY_EXTRA)
        vt.setImperfection("cav", 0.0)
        vt.setTau("cav", cp.T)
        self.routes_added: set[str] = set()
        self.pending: dict[str, tuple] = {}
        self.n_slowed = 0  # departures repeated at a lower speed
        self.normal_lanes = [[lid for lid, ln in net.lanes.items() if ln[0] in rm.edges] for rm in net.routes]

    def close(self) -> None:
        self.tc.close()

    def add(self, vid: str, r: int, s_centre: float, v: float, hl: float, is_cav: bool, speed_factor: float,
            tau: float) -> None:
        """Insert a vehicle of route r with its centre at coop arc length s_centre [m] (SUMO: front position).
        SUMO refuses a departure it finds unsafe (e.g. too fast before a junction it must yield at): each
        step it is still waiting, `retry_pending` asks again at half the speed (0 below 0.5 m/s)."""
        self.pending[vid] = (r, s_centre, v, hl, is_cav, speed_factor, tau)
        x, y, _ = self.idx.pose_xyh(np.array([r]), np.array([s_centre + hl]))
        p = self.net.to_sumo(np.array([x[0], y[0]]))
        lid = min(self.normal_lanes[r], key=lambda k: nearest_offset(p, self.net.lanes[k][3][:, :2])[0])
        edge, lane_index, lane_len, shape = self.net.lanes[lid]
        pos = nearest_offset(p, shape[:, :2])[1]
        pos = float(np.clip(pos, 2 * hl + 0.1, lane_len - 0.1))
        edges = self.net.routes[r].edges
        k = edges.index(edge)
        rid = f"r{r}_{k}"
        if rid not in self.routes_added:
            self.tc.route.add(rid, list(edges[k:]))
            self.routes_added.add(rid)
        self.tc.vehicle.add(vid, rid, typeID="cav" if is_cav else "hdv", depart="now",
                            departLane=str(lane_index), departPos=f"{pos:.3f}", departSpeed=f"{max(v, 0.0):.3f}")
        if is_cav:
            self.tc.vehicle.setSpeedMode(vid, CAV_SPEED_MODE)
        else:
            self.tc.vehicle.setSpeedFactor(vid, float(speed_factor))
            self.tc.vehicle.setTau(vid, float(tau))

    def retry_pending(self, live: set[str]) -> None:
        for vid, args in list(self.pending.items()):
            if vid in live:
                del self.pending[vid]
                continue
            try:
                self.tc.vehicle.remove(vid)
            except Exception:  # noqa: BLE001 - SUMO dropped it already
                pass
            r, s_c, v, hl, is_cav, f, tau = args
            self.n_slowed += 1
            self.add(vid, r, s_c, 0.0 if v < 0.5 else 0.5 * v, hl, is_cav, f, tau)

    def state(self, vids: list[str | None]) -> tuple[np.ndarray, ...]:
        """present (N,) bool and front x, y [m] (map frame), heading [rad], speed [m/s], accel [m/s^2]."""
        n = len(vids)
        present = np.zeros(n, dtype=bool)
        out = np.zeros((5, n))
        live = set(self.tc.vehicle.getIDList())
        self.retry_pending(live)
        for i, vid in enumerate(vids):
            if vid is None or vid not in live:
                continue
            present[i] = True
            px, py = self.tc.vehicle.getPosition(vid)
            out[0, i], out[1, i] = px - self.net.offset[0], py - self.net.offset[1]
            out[2, i] = math.pi / 2 - math.radians(self.tc.vehicle.getAngle(vid))
            out[3, i] = self.tc.vehicle.getSpeed(vid)
            out[4, i] = self.tc.vehicle.getAcceleration(vid)
        return present, *out


def nearest_offset(p: np.ndarray, shape: np.ndarray) -> tuple[float, float]:
    """(distance [m], offset along the polyline [m]) of the point of `shape` (K, 2) nearest to p (2,)."""
    a, b = shape[:-1], shape[1:]
    d = b - a
    seg = np.hypot(d[:, 0], d[:, 1])
    u = np.clip(((p - a) * d).sum(axis=1) / np.maximum(seg * seg, 1e-12), 0.0, 1.0)
    dist = np.hypot(*(a + u[:, None] * d - p).T)
    k = int(np.argmin(dist))
    return float(dist[k]), float(np.sum(seg[:k]) + u[k] * seg[k])


def project(idx, route: np.ndarray, xy: np.ndarray, s_prev: np.ndarray, ahead: np.ndarray) -> np.ndarray:
    """(N,) [m] arc length on `route` of the points xy (N, 2), searched near s_prev (N,) [m]: the
    nearest grid sample in [s_prev - PROJECT_BACK, s_prev + ahead], refined along its heading."""
    m = idx.grid_xy.shape[1]
    k = np.arange(m)
    lo = np.floor((s_prev - PROJECT_BACK) / idx.ds)[:, None]
    hi = np.ceil((s_prev + ahead) / idx.ds)[:, None]
    g = idx.grid_xy[route]  # (N, M, 2)
    d2 = ((g - xy[:, None, :]) ** 2).sum(axis=-1)
    d2 = np.where((k[None] >= lo) & (k[None] <= hi), d2, np.inf)
    j = np.argmin(d2, axis=1)
    ar = np.arange(len(route))
    h = idx.grid_heading[route, j]
    along = (xy[:, 0] - g[ar, j, 0]) * np.cos(h) + (xy[:, 1] - g[ar, j, 1]) * np.sin(h)
    return j * idx.ds + along


def simulate_run_sumo(scenario: ScenarioMap, planner: str, cav_share: float, seed: int,
                      config: SimConfig = SimConfig(), *, on_cycle: Callable[[dict], None] | None = None,
                      sim_scenario: SimScenario | None = None, map_path: Path | None = None) -> SimRun:
    """Simulate `config.duration` seconds of `scenario` in SUMO; the arguments are those of `simulate_run`
    (map_path: the scenario JSON, to find its OpenDRIVE file next to it)."""
    cfg = config
    idx = scene_index(scenario)
    mt = map_tables(idx)
    net = sumo_net(scenario, map_path)
    sc = sim_scenario if sim_scenario is not None else sample_scenario(idx, route_exits(scenario), seed, cfg.n_vehicles, cfg.hdv)
    pl = make_planner(planner, planner_config(cfg))
    tb = step_tables(idx)
    driver = cfg.prediction_driver if cfg.prediction_driver is not None else default_prediction_driver()
    n = sc.n
    n_z = mt.own_stop.shape[1]
    dt = cfg.dt
    n_steps = int(round(cfg.duration / dt))
    period = int(round(cfg.planner_period / dt))
    cav = sc.cav_mask(cav_share)
    cp, hp = cfg.cav, cfg.hdv
    length, width = sc.length.copy(), sc.width.copy()
    hl = 0.5 * length
    dr = sc.drivers
    pf = np.ones((1, n))
    s_entry = np.array([r.s_entry for r in scenario.routes])
    s_exit = np.array([r.s_exit for r in scenario.routes])

    route = sc.route.copy()
    # THE step drives the CAVs (SUMO the HDVs: their own decisions are not used, nor known to the
    # deadlock breaker); no reaction lag, desired speed = the limit (the HDVs' outputs are discarded)
    vp = sim_vehicle_params(cav, cfg, dr, route, length, leave_lines(idx, cfg.exit_margin)[route], tb)
    vp = vp._replace(lag=np.zeros(n, dtype=np.intp), speed_factor=np.ones(n), known=cav.copy())
    consts = sim_step_consts(cfg)
    mrow = np.zeros(1, dtype=np.intp)
    i_stop, i_target = mt.own_stop[route], mt.own_target[route]
    s = sc.s.copy()
    v = sc.v.copy()
    a = np.zeros(n)
    a_cmd = np.zeros(n)  # CAVs: last commanded acceleration (the jerk limit's reference)
    valid = np.zeros(n, dtype=bool)
    t_slow = np.zeros(n)
    vids: list[str | None] = [None] * n
    pending_s = s.copy()  # arc length where a not-yet-inserted vehicle was placed

    T1 = n_steps + 1
    log = RunLog.empty(T1, n, n_z)
    rec, rec_route, rec_trip, trip, pass_of = log.rec, log.rec_route, log.rec_trip, log.trip, log.pass_of
    trips, passes, colls, cycles, seen_pairs = log.trips, log.passes, log.colls, log.cycles, log.seen_pairs
    n_aborts = n_violations = n_deadlocks = n_insert_wait = n_handed = n_shield = 0
    pose = {"x": np.zeros(n), "y": np.zeros(n), "h": np.zeros(n)}  # centre poses SUMO reported last
    t_cav_stand = np.zeros(n)  # [s] how long each CAV has been commanded to stand
    handed = np.zeros(n)  # [s] a CAV is driven by SUMO until this time (gridlock fallback)
    nofalse = np.zeros((n, n), dtype=bool)
    man = empty_maneuver(1, n, n_z)
    wc = new_world(1, s, v, a, valid)  # the CAV controller's world: SUMO's state written in each step
    pending: list[tuple[float, Plan, np.ndarray]] = []
    previous: Plan | None = None

    def start_trip(k: int, t: float, s_k: float) -> None:
        """A new trip of slot k at t [s], inserted at centre s_k [m] (SUMO reports its s after the step)."""
        log.start_trip(k, t, int(route[k]), bool(cav[k]), entered_at_insertion(t, s_k, float(s_entry[route[k]])),
                       mt.on_zone[route[k]])

    sim = SumoSession(net, idx, dt, seed, cfg, sc, cav)
    try:
        for k in range(n):
            start_trip(k, 0.0, float(s[k]))
            vids[k] = f"v{k}.{trip[k]}"
            sim.add(vids[k], int(route[k]), float(s[k]), float(v[k]), float(hl[k]), bool(cav[k]),
                    float(dr.speed_factor[k]), float(dr.T[k]))
        sim.tc.simulationStep()  # inserts the vehicles at their spawns: SUMO time dt is our t = 0

        def read(t_now: float, step: int) -> None:
            """SUMO's state -> s, v, a, valid (and the record of `step`, collisions)."""
            nonlocal s, v, a, valid, n_insert_wait
            present, fx, fy, h, sv, sa = sim.state(vids)
            new = present & ~valid
            cx, cy = fx - hl * np.cos(h), fy - hl * np.sin(h)
            s_prev = np.where(valid, s, pending_s)
            ahead = np.where(new, 40.0, np.maximum(v, sv) * dt + PROJECT_AHEAD)
            s_new = project(idx, route, np.stack([cx, cy], axis=1), s_prev, ahead)
            s = np.where(present, s_new, s)
            v = np.where(present, sv, 0.0)
            a = np.where(present, sa, 0.0)
            n_insert_wait += int(np.sum(~present & (np.array([x is not None for x in vids]))))
            valid = present
            rec["s"][step], rec["v"][step], rec["a"][step] = s, v, a
            rec["x"][step], rec["y"][step], rec["heading"][step] = cx, cy, h
            pose["x"], pose["y"], pose["h"] = cx, cy, h
            rec_route[step] = route
            rec_trip[step] = np.where(valid, trip, -1)
            record_collisions(cx, cy, h, length, width, valid, trip, cav, t_now, seen_pairs, colls)

        read(0.0, 0)
        wc.s[0], wc.valid[0] = s, valid
        refresh_regions(tb, vp, wc, 0)
        for step_k in range(n_steps):
            t = step_k * dt
            if step_k % period == 0:
                wc.s[0], wc.valid[0] = s, valid
                refresh_regions(tb, vp, wc, 0)
                st = observed_state(idx, mt, route, s, v, a, length, width, cav, valid, t_slow, nofalse)
                previous = plan_cycle(pl, PlanningProblem(index=idx, state=st, t=t, previous=previous, driver=driver,
                                                          world=world_model(cfg)),
                                      cfg, trip, cav & valid, cycles, pending, on_cycle)
            while pending and pending[0][0] <= t + 1e-9:
                _, plan, trips_then = pending.pop(0)
                # the native rule (simulate.receive_plan): a rejected plan keeps the maneuver in force
                received = receive_plan(cp, mt, man, plan, trips_then, t, trip, valid, cav, route, s, v, hl)
                if received is None:
                    n_aborts += 1
                    previous = None
                else:
                    man = received

            # coop's CAV motion planner on SUMO's state: THE step on a copy (SUMO moves the vehicles)
            wc.s[0], wc.v[0], wc.a[0], wc.valid[0] = s, v, np.where(cav, a_cmd, a), valid
            step(tb, vp, consts, wc, man, mrow, pf, t, step_k)
            v_cmd = np.where(valid, wc.v[0], v)
            a_out = wc.a[0].copy()
            # the shield: a CAV can always stop before every other vehicle's present footprint (shield.py)
            cap = shield_speed(idx, route, s, v, pose["x"], pose["y"], pose["h"], length, width, valid, cav,
                               cp.b_max, cp.b_max + EMERGENCY_EXTRA, dt)
            capped = cav & valid & (cap < v_cmd - 1e-6)
            n_shield += int(capped.sum())
            v_cmd = np.where(capped, cap, v_cmd)
            a_out = np.where(capped, (v_cmd - v) / dt, a_out)
            a_cmd = np.where(cav, a_out, 0.0)
            # gridlock fallback: SUMO's HDVs do not know coop's zones and can stand inside them, and a CAV
            # never enters an occupied zone; a CAV told to stand for GRIDLOCK_WAIT goes under SUMO's rules
            t_cav_stand = np.where(cav & valid & (v < V_STAND) & (v_cmd < V_STAND), t_cav_stand + dt, 0.0)
            # only a true gridlock with HDVs in it: everybody stands (at 100 % CAVs coop's deadlock breaker acts)
            gridlock = bool(np.any(valid & ~cav)) and bool(np.all(v[valid] < V_STAND))
            for i in np.nonzero(cav & valid & (t_cav_stand > GRIDLOCK_WAIT) & ~(handed > t) & gridlock)[0]:
                handed[i] = t + GRIDLOCK_HAND
                n_handed += 1
                sim.tc.vehicle.setSpeedMode(vids[i], SUMO_SPEED_MODE)
            for i in np.nonzero(cav & valid)[0]:
                if handed[i] > t:
                    # SUMO drives (-1), within the shield's cap where something stands in the way
                    sim.tc.vehicle.setSpeed(vids[i], float(cap[i]) if np.isfinite(cap[i]) else -1.0)
                    continue
                if handed[i] > 0:
                    handed[i] = 0.0
                    sim.tc.vehicle.setSpeedMode(vids[i], CAV_SPEED_MODE)
                sim.tc.vehicle.setSpeed(vids[i], float(v_cmd[i]))

            sim.tc.simulationStep()
            t1 = (step_k + 1) * dt
            s_old, valid_old = s.copy(), valid.copy()
            front_old, rear_old = s_old + hl, s_old - hl
            read(t1, step_k + 1)
            both = valid & valid_old
            t_slow = np.where(valid & (v < SLOW_SPEED), t_slow + dt, 0.0)
            front, rear = s + hl, s - hl
            # events of the step, as in the native loop
            ent = both[:, None] & (front_old[:, None] < i_stop) & (front[:, None] >= i_stop) & (pass_of >= 0)
            ext = both[:, None] & (rear_old[:, None] <= i_target) & (rear[:, None] > i_target) & (pass_of >= 0)
            se, sx = s_entry[route], s_exit[route]
            for i, z in zip(*np.nonzero(ent)):
                tc = t + dt * (i_stop[i, z] - front_old[i]) / max(front[i] - front_old[i], 1e-9)
                passes["t_enter"][pass_of[i, z]] = tc
                if cav[i] and man.t_min[0, i, z] > tc + 1e-6:
                    n_violations += 1
            for i, z in zip(*np.nonzero(ext)):
                passes["t_exit"][pass_of[i, z]] = t + dt * (i_target[i, z] - rear_old[i]) / max(rear[i] - rear_old[i], 1e-9)
            for i in np.nonzero(both & (s_old < se) & (s >= se))[0]:
                trips["entered"][trip[i]] = True
            for i in np.nonzero(both & (s_old < sx) & (s >= sx))[0]:
                trips["t_end"][trip[i]] = t + dt * (sx[i] - s_old[i]) / max(s[i] - s_old[i], 1e-9)
            # trip ends (past the exit margin, or arrived at the end of the SUMO route) and reinsertion
            gone = valid & (s > leave_lines(idx, cfg.exit_margin)[route])
            arrived = valid_old & ~valid & np.array([x is not None for x in vids])
            # SUMO ends a route when the front reaches its end: on a route ending at its exit border the
            # centre never got past the border (leave_at), yet the vehicle left the scene there. Its trip
            # ends when the centre would have crossed the border at its last speed, at the latest at t1.
            v_last = rec["v"][step_k]
            for i in np.nonzero(arrived & (s_old + hl + v_last * dt >= sx - ARRIVE_SLACK))[0]:
                if np.isnan(trips["t_end"][trip[i]]):
                    t_cross = t + max(sx[i] - s_old[i], 0.0) / max(v_last[i], 1e-6)
                    trips["t_end"][trip[i]] = min(t_cross, t1)
            changed = False
            for i in np.nonzero(gone | arrived)[0]:
                if gone[i]:
                    sim.tc.vehicle.remove(vids[i])
                vids[i] = None
                valid[i] = False
                v[i] = min(v[i], cfg.reinsert_v_cap) if gone[i] else min(v_old_of(i, rec, step_k), cfg.reinsert_v_cap)
                changed = True
            for i in np.nonzero(~valid & np.array([x is None for x in vids]))[0]:
                others = valid.copy()
                pos_i = reinsert_position(idx, int(route[i]), float(v[i]), float(hl[i]), cfg.reinsert_before,
                                          route[others], s[others], v[others], hl[others])
                if pos_i is None:
                    continue
                # capped so that it can stop before its first zone (binds where the route starts close to it)
                v[i] = reinsert_speed(idx, int(route[i]), pos_i, float(hl[i]), float(v[i]))
                start_trip(int(i), t1, pos_i)
                vids[i] = f"v{i}.{trip[i]}"
                pending_s[i] = pos_i
                sim.add(vids[i], int(route[i]), pos_i, float(v[i]), float(hl[i]), bool(cav[i]),
                        float(dr.speed_factor[i]), float(dr.T[i]))
                a_cmd[i] = 0.0
                t_slow[i] = 0.0
                t_cav_stand[i] = handed[i] = 0.0
                clear_slot(man, 0, int(i))
                changed = True
            if changed or not np.array_equal(valid, valid_old):
                wc.s[0], wc.valid[0] = s, valid
                refresh_regions(tb, vp, wc, 0)
    finally:
        sim.close()

    meta = run_meta(scenario, planner, cav_share, seed, cfg, driver, n, "sumo", HDV_MODEL_NAME,
                    "constraint-honouring IDM (coopcli.scene.cav) via libsumo setSpeed")
    meta["sumo"] = {"version": _version(), "api": traci_module().__name__, "cav_speed_mode": CAV_SPEED_MODE,
                    "max_route_dev_m": max(r.max_dev for r in net.routes), "insert_wait_steps": n_insert_wait,
                    "gridlock_handovers": n_handed, "departures_slowed": sim.n_slowed, "shield_steps": n_shield}
    return log.to_run(dt, cav, length, width, meta, n_aborts, n_violations, n_deadlocks + int(wc.n_deadlocks[0].sum()))


_VERSION: list[str] = []


def _version() -> str:
    if not _VERSION:
        _VERSION.append(sumo_version())
    return _VERSION[0]


def v_old_of(i: int, rec: dict, step: int) -> float:
    """Speed of slot i at the last recorded step before it left SUMO."""
    return float(rec["v"][step, i])
