"""`run_metrics`: the metrics of one `SimRun`, counted per trip (one pass through the scene).

Rules (where the paper is silent, the choice and its reason):

- Sample duration: sample k stands for the interval to sample k+1 (`dt_k = t[k+1] - t[k]`; the last
  sample gets the last interval), so a vehicle at 0 m/s for 30 samples of 0.1 s waits 3 s.
- Counted trips (waiting time, stopped share; the default): every trip that *entered* the scene inside
  the run (`trip_entered_scene`: crossed the entry border, or was reinserted inside the scene). A trip
  still inside at the end is *right-censored*: it counts with its waiting so far and is flagged
  (`TripWaits.censored`, `trips_censored`). Dropping it would drop exactly the vehicles that starve
  until the end (a side road that never gets a gap) and bias the waiting time low, most for the
  planner with the longest queues. A trip that began inside the scene at t=0 is left out (its
  history before t=0 does not exist: it was spawned there). All of a counted trip's samples count
  (insertion to the end of the trip or of the run, including the approach where queues form).
- Completed trips (`*_completed*`, kept beside the default): counted trips that also *left* the scene
  inside the run (finite `trip_t_end`): whole passes only, the figure of before. A completed trip
  has the same waiting in both figures.
- Waiting time [s]: mean over trips of the time driven below `WAIT_SPEED` (5 km/h); pooled, and per
  vehicle kind (`_cav`, `_hdv`: the trip's kind, `trip_is_cav`).
- Stopped share: share of trips whose speed falls below `STOP_SPEED` (1 km/h) at least once; pooled
  and per kind, counted and completed trips.
- Throughput [veh/h]: trips that left the scene inside the run window, per hour of run window
  (`meta["duration"]` when the simulator states it, else `t[-1] - t[0]`). Every exit counts, also
  of trips that began inside the scene: each exit is one vehicle through the scene's exit border.
- Conflicting pairs: two passages of one zone by different trips whose routes form a priority pair
  of that zone (either orientation). Only complete passages count (finite enter and exit times).
  Every such pair inside the run counts, however far apart in time; PET of the pair =
  t_enter(second) - t_exit(first), the first being the one that leaves the zone first. Overlapping
  occupations give PET <= 0 and are critical too. Critical: PET < `CRITICAL_PET` (1 s).
- Collisions: distinct unordered trip pairs per kind (a contact lasting several steps counts once);
  `cav_cav`, and `other` = cav_hdv + hdv_hdv (also given apart).
- Planner time: max and mean cycle time [ms]; a run is over budget when any cycle is flagged as
  overrun or took longer than `CYCLE_BUDGET_MS` (200 ms).

No Python loop over samples or trips: per-trip sums are `np.bincount` over the (T, N) trip array;
pairs are built per zone (a loop over zones only) as one broadcast.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from coopcli.map.scenario import ScenarioMap
from coopcli.simulation.run import CollisionKind, SimRun

WAIT_SPEED = 5.0 / 3.6  # [m/s] below this a vehicle is waiting
STOP_SPEED = 1.0 / 3.6  # [m/s] below this a vehicle has stopped
CRITICAL_PET = 1.0  # [s] post-encroachment time below this is a critical encounter
CYCLE_BUDGET_MS = 200.0  # [ms] planner cycle budget (5 Hz)
# 2: waiting time and stopped share count right-censored trips (1: completed trips only, under the same names)
METRICS_VERSION = 2


# the planner's measured run times: wall clock, they differ between any two runs of the same scenario
WALL_CLOCK_FIELDS = frozenset({"max_cycle_ms", "mean_cycle_ms", "p50_cycle_ms", "p99_cycle_ms", "any_cycle_over_budget"})


@dataclass(frozen=True)
class TripWaits:
    """Per trip (M,): wait_s [s] time below WAIT_SPEED, stopped (fell below STOP_SPEED), is_cav;
    counted (entered the scene inside the run), completed (counted and left it inside the run),
    censored (counted and still inside at the end: its waiting so far)."""

    wait_s: np.ndarray
    stopped: np.ndarray
    is_cav: np.ndarray
    counted: np.ndarray
    completed: np.ndarray

    @property
    def censored(self) -> np.ndarray:
        return self.counted & ~self.completed


@dataclass(frozen=True)
class RunMetrics:
    """Metrics of one run. NaN where a metric has nothing to count (no trip of that kind, no pair)."""

    wait_time_s: float  # [s] mean time below 5 km/h per counted trip (censored ones with their waiting so far)
    throughput_per_h: float  # [veh/h] trips leaving the scene per hour
    stopped_share: float  # [-] share of counted trips falling below 1 km/h
    critical_pet_share: float  # [-] share of conflicting pairs with PET < 1 s
    wait_time_cav_s: float  # [s] the same over CAV trips
    wait_time_hdv_s: float  # [s] ... over HDV trips
    wait_time_completed_s: float  # [s] mean time below 5 km/h per completed trip
    wait_time_completed_cav_s: float
    wait_time_completed_hdv_s: float
    stopped_share_cav: float  # [-]
    stopped_share_hdv: float
    stopped_share_completed: float  # [-] share of completed trips falling below 1 km/h
    stopped_share_completed_cav: float
    stopped_share_completed_hdv: float
    trips_counted: int  # trips that entered the scene inside the run
    trips_censored: int  # counted trips still inside the scene at the end
    trips_completed: int  # counted trips that also left the scene inside the run
    trips_exited: int  # trips that left the scene inside the run
    conflict_pairs: int
    critical_pairs: int
    min_pet_s: float  # [s] smallest PET of any conflicting pair (NaN without pairs)
    collisions_cav_cav: int
    collisions_cav_hdv: int
    collisions_hdv_hdv: int
    collisions_other: int  # cav_hdv + hdv_hdv
    max_cycle_ms: float  # [ms] 0 when the planner ran no cycle
    mean_cycle_ms: float  # [ms] NaN when the planner ran no cycle
    p50_cycle_ms: float  # [ms] median planner cycle of the run (NaN without cycles)
    p99_cycle_ms: float  # [ms] 99th percentile of the run's planner cycles (NaN without cycles)
    n_cycles: int
    any_cycle_over_budget: bool
    window_s: float  # [s] run window used for throughput
    metrics_version: int = METRICS_VERSION  # what the waiting and stop columns mean (see METRICS_VERSION)

    def as_dict(self) -> dict:
        return asdict(self)


def run_metrics(run: SimRun, scenario: ScenarioMap) -> RunMetrics:
    """All metrics of `run` on `scenario` (route ids of trips index `scenario.routes`, zones `conflict_zones`)."""
    t = np.asarray(run.t, dtype=float)
    t_end = np.asarray(run.trip_t_end, dtype=float)
    window = float(run.meta.get("duration", run.duration)) if run.meta else run.duration

    tw = trip_waits(run)
    exited = np.isfinite(t_end) & (t_end >= t[0] - 1e-9) & (t_end <= t[0] + window + 1e-9) if len(t) else np.zeros(0, bool)
    n_exited = int(exited.sum())

    pets = _conflict_pets(run, scenario)
    n_pairs = int(len(pets))
    n_crit = int(np.count_nonzero(pets < CRITICAL_PET))

    coll = _collision_counts(run)
    cyc = np.asarray(run.cycle_ms, dtype=float)
    over = bool(np.any(np.asarray(run.cycle_overrun, dtype=bool))) or bool(np.any(cyc > CYCLE_BUDGET_MS))
    return RunMetrics(
        wait_time_s=_mean(tw.wait_s, tw.counted),
        throughput_per_h=n_exited / window * 3600.0 if window > 0 else float("nan"),
        stopped_share=_mean(tw.stopped, tw.counted),
        critical_pet_share=n_crit / n_pairs if n_pairs else float("nan"),
        wait_time_cav_s=_mean(tw.wait_s, tw.counted & tw.is_cav),
        wait_time_hdv_s=_mean(tw.wait_s, tw.counted & ~tw.is_cav),
        wait_time_completed_s=_mean(tw.wait_s, tw.completed),
        wait_time_completed_cav_s=_mean(tw.wait_s, tw.completed & tw.is_cav),
        wait_time_completed_hdv_s=_mean(tw.wait_s, tw.completed & ~tw.is_cav),
        stopped_share_cav=_mean(tw.stopped, tw.counted & tw.is_cav),
        stopped_share_hdv=_mean(tw.stopped, tw.counted & ~tw.is_cav),
        stopped_share_completed=_mean(tw.stopped, tw.completed),
        stopped_share_completed_cav=_mean(tw.stopped, tw.completed & tw.is_cav),
        stopped_share_completed_hdv=_mean(tw.stopped, tw.completed & ~tw.is_cav),
        trips_counted=int(tw.counted.sum()),
        trips_censored=int(tw.censored.sum()),
        trips_completed=int(tw.completed.sum()),
        trips_exited=n_exited,
        conflict_pairs=n_pairs,
        critical_pairs=n_crit,
        min_pet_s=float(pets.min()) if n_pairs else float("nan"),
        collisions_cav_cav=coll[CollisionKind.CAV_CAV],
        collisions_cav_hdv=coll[CollisionKind.CAV_HDV],
        collisions_hdv_hdv=coll[CollisionKind.HDV_HDV],
        collisions_other=coll[CollisionKind.CAV_HDV] + coll[CollisionKind.HDV_HDV],
        max_cycle_ms=float(cyc.max()) if len(cyc) else 0.0,
        mean_cycle_ms=float(cyc.mean()) if len(cyc) else float("nan"),
        p50_cycle_ms=float(np.percentile(cyc, 50)) if len(cyc) else float("nan"),
        p99_cycle_ms=float(np.percentile(cyc, 99)) if len(cyc) else float("nan"),
        n_cycles=int(len(cyc)),
        any_cycle_over_budget=over,
        window_s=window,
    )


def sample_durations(t: np.ndarray) -> np.ndarray:
    """(T,) [s] the interval each sample stands for: to the next sample; the last gets the last interval."""
    if len(t) < 2:
        return np.zeros(len(t))
    d = np.diff(t)
    return np.append(d, d[-1])


def trip_waits(run: SimRun) -> TripWaits:
    """Each trip's waiting, stop and which figures it counts in (see the module docstring)."""
    t = np.asarray(run.t, dtype=float)
    t_end = np.asarray(run.trip_t_end, dtype=float)
    n_trips = len(t_end)
    trip = np.asarray(run.trip).ravel()
    v = np.asarray(run.v, dtype=float).ravel()
    # dt[k, n]: the duration of sample k, for every slot n
    dt = np.broadcast_to(sample_durations(t)[:, None], np.shape(run.trip)).ravel()
    on = (trip >= 0) & (trip < n_trips) & np.isfinite(v)
    tr, vv, dd = trip[on], v[on], dt[on]
    wait = np.bincount(tr, weights=np.where(vv < WAIT_SPEED, dd, 0.0), minlength=n_trips)[:n_trips]
    stopped = np.bincount(tr, weights=(vv < STOP_SPEED).astype(float), minlength=n_trips)[:n_trips] > 0
    counted = np.asarray(run.trip_entered_scene, dtype=bool)
    return TripWaits(wait_s=wait, stopped=stopped, is_cav=np.asarray(run.trip_is_cav, dtype=bool),
                     counted=counted, completed=counted & np.isfinite(t_end))


def _mean(x: np.ndarray, sel: np.ndarray) -> float:
    """Mean of x over the selected trips; NaN when none is selected."""
    return float(np.mean(x[sel])) if sel.any() else float("nan")


def conflict_matrices(scenario: ScenarioMap) -> list[np.ndarray]:
    """Per zone: conflict[i, j] (R, R) bool, routes i and j (indices of `scenario.routes`) form a priority pair."""
    idx = scenario.route_index()
    out = []
    for z in scenario.conflict_zones:
        m = np.zeros((len(scenario.routes),) * 2, dtype=bool)
        for p in z.priority:
            if p.high in idx and p.low in idx:
                m[idx[p.high], idx[p.low]] = m[idx[p.low], idx[p.high]] = True
        out.append(m)
    return out


def _conflict_pets(run: SimRun, scenario: ScenarioMap) -> np.ndarray:
    """PET [s] of every conflicting pair of complete zone passages (P,)."""
    p_trip = np.asarray(run.pass_trip, dtype=int)
    p_zone = np.asarray(run.pass_zone, dtype=int)
    t_in = np.asarray(run.pass_t_enter, dtype=float)
    t_out = np.asarray(run.pass_t_exit, dtype=float)
    trip_route = np.asarray(run.trip_route, dtype=int)
    ok = np.isfinite(t_in) & np.isfinite(t_out) & (p_trip >= 0) & (p_trip < len(trip_route))
    ok &= (p_zone >= 0) & (p_zone < len(scenario.conflict_zones))
    if not ok.any():
        return np.zeros(0)
    p_trip, p_zone, t_in, t_out = p_trip[ok], p_zone[ok], t_in[ok], t_out[ok]
    p_route = trip_route[p_trip]
    conflict = conflict_matrices(scenario)
    order = np.argsort(p_zone, kind="stable")
    zones, starts = np.unique(p_zone[order], return_index=True)
    bounds = np.append(starts, len(order))
    pets = []
    for z, a, b in zip(zones, bounds[:-1], bounds[1:]):
        g = order[a:b]
        r, tr, ti, to = p_route[g], p_trip[g], t_in[g], t_out[g]
        # pair[i, j]: passages i < j of this zone by different trips on conflicting routes
        pair = conflict[z][r[:, None], r[None, :]] & (tr[:, None] != tr[None, :]) & np.triu(np.ones((len(g),) * 2, bool), 1)
        i, j = np.nonzero(pair)
        first_i = to[i] <= to[j]  # the first of the pair is the one leaving first
        pets.append(np.where(first_i, ti[j] - to[i], ti[i] - to[j]))
    return np.concatenate(pets) if pets else np.zeros(0)


def _collision_counts(run: SimRun) -> dict[CollisionKind, int]:
    """Distinct unordered trip pairs per collision kind."""
    kinds = np.asarray([getattr(k, "value", k) for k in np.asarray(run.coll_kind, dtype=object)], dtype=object)
    a = np.asarray(run.coll_trip_a, dtype=int)
    b = np.asarray(run.coll_trip_b, dtype=int)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    out = {}
    for kind in CollisionKind:
        sel = kinds == kind.value
        out[kind] = int(len(np.unique(np.stack([lo[sel], hi[sel]], axis=1), axis=0))) if sel.any() else 0
    return out
