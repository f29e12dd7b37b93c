"""Prediction evaluation (DESIGN.md): one scene per second of each recording, predicted 10 s with
`predict` and compared with what was observed.

* Scene: the associated vehicles present at a frame t0 (one every `scene_every` = 1 s). HDV routes
  are unknown by default: every vehicle is an HDV whose candidates are all routes from its entry,
  and the predictor assumes its most conflicting one (`interactions.assumed_routes`);
  `known_routes=True` gives each vehicle its observed route instead. One candidate: the empty set.
* Position error: the predicted centre (route, s) -> (x, y) vs the observed (x, y), linearly
  interpolated at t0 + k dt, for every vehicle still observed then. RMSE per horizon step over
  all (scene, vehicle) samples of the data -> the curve 0..10 s.
* Crossing order: for every zone and every pair of the scene's vehicles whose observed routes
  conflict there, that had not entered it at t0 and of which at least one entered it within the
  horizon (pairs whose order is unknown because a track ends first are skipped): who entered
  first. Two figures:
  - per pair (`crossing_order_accuracy`): every (scene, zone, pair) of which BOTH vehicles were
    seen entering the zone within the horizon counts once; correct when the predicted order is the
    observed one (a vehicle predicted not to enter within the horizon counts as "after"; both
    predicted not to enter is wrong);
  - per scene (`crossing_order_scene_accuracy`, the paper's): a scene is correct when every pair
    of the scene (also those of which only one vehicle entered) is predicted in the observed
    order; the share of scenes with at least one pair that are correct. A pair "completes its crossing" within the
  horizon when its first vehicle enters the zone within it (the order is then decided).
  Predicted entry into a zone of the observed route: when the predicted front reaches that
  zone's stop line. With unknown routes the predictor drives a vehicle along its assumed route;
  where that route still shares the observed one's path at the stop line (routes of one entry
  coincide up to where they part, `labels.events.route_divergence`), the predicted progress
  along it is progress along the observed path, so the entry is the crossing of the observed
  stop line by the predicted front; where the assumed route has already left the observed path
  the vehicle is predicted not to enter (counts as "after"). Comparing `zone_entry_t` of the
  assumed route instead would count every zone of the observed route that the assumed route
  does not list as never entered, even those before the two routes part.
* Baselines: `cv` (constant velocity: from the smoothed position along the tangent of the lane
  the vehicle is on, at its smoothed speed; no route, no interaction) for the RMSE;
  `arrival_order` (each vehicle reaches each stop line at d_stop / max(v, 0.1 m/s), FIFO's
  arrival-time estimate) for the crossing order.
* Gap acceptance: the gap samples `coop extract-labels` extracts from the same tracks
  (docs/labels.md), each decision `i_first` predicted by the drivers' gap model (MLP_gap in both
  learned and idm), the majority class of these samples, and the rule-based critical gap
  (`RuleGapAcceptance`, t_c = 5 s).
* Everything per recording and overall (RMSE pooled over all samples, accuracies over all scenes
  / samples).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from coopcli.geometry.polyline import project
from coopcli.labels.events import conflict_events, route_divergence
from coopcli.labels.tracks import TracksError, prepare_tracks
from coopcli.map.scenario import ScenarioMap
from coopcli.models.protocol import DriverModel, GapFeatures
from coopcli.prediction.rollout import predict
from coopcli.scene.index import SceneIndex, build_scene_index
from coopcli.scene.state import make_state

REPORT_AT = (2.0, 4.0, 6.0, 8.0, 10.0)  # [s]
CV = "cv"
ARRIVAL = "arrival_order"
OVERALL = "all"
# The paper's figures (MLP_gap in both models): RMSE [m] at 2/4/6/8/10 s and crossing-order accuracy.
PAPER = {
    "inD": {"learned": (2.1, 6.3, 10.9, 14.5, 16.5), "idm": (3.0, 8.4, 13.3, 16.0, 17.5), "order_accuracy": 0.844},
    "openDD": {"learned": (None, None, None, None, 20.9), "idm": (None, None, None, None, 30.5), "order_accuracy": 0.778},
}


@dataclass(frozen=True)
class EvalParams:
    scene_every: float = 1.0  # [s]
    horizon: float = 10.0  # [s]
    dt: float = 0.2  # [s] the rollout step
    known_routes: bool = False
    constant_velocity: bool = True  # add the `cv` RMSE baseline and the `arrival_order` crossing baseline
    report_at: tuple[float, ...] = field(default=REPORT_AT)

    def __post_init__(self) -> None:
        if not (self.scene_every > 0 and self.horizon > 0 and 0 < self.dt <= self.horizon):
            raise ValueError("scene_every, horizon > 0 and 0 < dt <= horizon")


@dataclass(frozen=True)
class EvalResult:
    """curve: model, t [s], rmse [m], n (overall); table: one row per model (rmse_2s ... rmse_10s,
    order_accuracy (per pair), order_scene_accuracy, n_scenes, n_order_scenes, n_order_pairs;
    overall); by_recording: recording_id ("all" for the pooled rows), model, t, rmse, n; summary:
    recording_id -> model -> {crossing_order_accuracy (per pair), crossing_order_scene_accuracy,
    gap_acceptance_accuracy, scenes, order_scenes, order_pairs, gap_samples} (None where a model
    has no such prediction)."""

    curve: pd.DataFrame
    table: pd.DataFrame
    n_scenes: int
    by_recording: pd.DataFrame = field(default_factory=pd.DataFrame)
    summary: dict = field(default_factory=dict)

    def rmse_at_seconds(self, recording: str = OVERALL) -> pd.DataFrame:
        """horizon_s (1, 2, ... whole seconds), model, rmse_m."""
        c = self.by_recording[self.by_recording["recording_id"] == recording]
        sec = np.abs(c["t"] - np.round(c["t"])) < 1e-6
        c = c[sec & (c["t"] > 0.5)]
        return pd.DataFrame({"horizon_s": np.round(c["t"]).astype(int), "model": c["model"],
                             "rmse_m": c["rmse"]}).reset_index(drop=True)


def _interp(t_all: np.ndarray, a: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """a (N, F) sampled at t_all (F,), NaN where absent -> (N, Q) at tq (NaN outside / absent)."""
    i1 = np.clip(np.searchsorted(t_all, tq), 1, len(t_all) - 1)
    i0 = i1 - 1
    f = (tq - t_all[i0]) / np.maximum(t_all[i1] - t_all[i0], 1e-9)
    out = a[:, i0] * (1 - f) + a[:, i1] * f
    bad = (tq < t_all[0] - 1e-9) | (tq > t_all[-1] + 1e-9) | (f < -1e-9) | (f > 1 + 1e-9)
    out[:, bad] = np.nan
    return out


def evaluate_prediction(tracks: pd.DataFrame, scenario: ScenarioMap, drivers: Mapping[str, DriverModel],
                        params: EvalParams = EvalParams(),
                        on_scene: Callable[[int, int], None] | None = None,
                        gap_samples: pd.DataFrame | None = None, route_model=None) -> EvalResult:
    """Evaluate each driver model on every scene of the tracks (see the module docstring).
    gap_samples: the gap table of `extract_labels` for these tracks (None: extracted here).
    route_model: a `models.route_choice.RouteChoiceModel` that picks each HDV's route when the
    routes are unknown (None: the predictor's rule)."""
    if not {"x", "y"} <= set(tracks.columns):
        raise TracksError("tracks table lacks x, y (ground-truth positions)")
    tr = prepare_tracks(tracks, scenario)
    if tr.empty:
        raise TracksError("no track is associated with a route of the map (route_id all null)")
    events = conflict_events(tr, scenario)
    idx = build_scene_index(scenario)
    n_k = int(round(params.horizon / params.dt)) + 1
    models = list(drivers) + ([CV] if params.constant_velocity else [])
    order_models = list(drivers) + ([ARRIVAL] if params.constant_velocity else [])
    recs = [g for _, g in tr.groupby("recording_id", sort=True)]
    rec_ids = [str(g["recording_id"].iat[0]) for g in recs]
    sq = {(r, m): np.zeros(n_k) for r in rec_ids for m in models}
    cnt = {(r, m): np.zeros(n_k) for r in rec_ids for m in models}
    order_ok = {(r, m): 0 for r in rec_ids for m in order_models}
    pair_ok = {(r, m): 0 for r in rec_ids for m in order_models}
    n_order = {r: 0 for r in rec_ids}
    n_pairs = {r: 0 for r in rec_ids}
    n_scene = {r: 0 for r in rec_ids}
    plans = [_scene_times(g, params) for g in recs]
    total = sum(len(p) for p in plans)
    done = 0
    tk = np.arange(n_k) * params.dt
    for rid, g, t0s in zip(rec_ids, recs, plans):
        rec = _Recording(g, events, idx, scenario, route_model)
        for t0 in t0s:
            scene = rec.scene(t0, params)
            done += 1
            n_scene[rid] += 1
            if scene is not None:
                st, gt, pairs = scene
                if pairs is not None:
                    n_order[rid] += 1
                    n_pairs[rid] += int(pairs[3].sum())
                preds = {}
                for name, drv in drivers.items():
                    pr = predict(idx, st, np.zeros((1, st.n, st.n), dtype=bool), drv, horizon=params.horizon,
                                 dt=params.dt, keep_previous_for=0.0, check_collisions=False)
                    preds[name] = idx.pose(pr.route[:, None], pr.s[0])[0]
                    if pairs is not None:
                        entry = rec.entry_on_observed(t0, pr.route, pr.s[0], pr.t)
                        order_ok[rid, name] += int(_order_correct(entry, pairs, params.horizon))
                        pair_ok[rid, name] += _pairs_correct(entry, pairs, params.horizon)
                if params.constant_velocity:
                    xy0, h0 = rec.start_pose(t0)
                    v0 = rec.speed(t0)
                    # cv[i, k]: straight on along the lane tangent at constant speed
                    preds[CV] = xy0[:, None, :] + (v0[:, None] * tk[None, :])[..., None] * np.stack(
                        [np.cos(h0), np.sin(h0)], axis=-1)[:, None, :]
                    if pairs is not None:
                        arrival = rec.arrival_times(t0)
                        order_ok[rid, ARRIVAL] += int(_order_correct(arrival, pairs, params.horizon))
                        pair_ok[rid, ARRIVAL] += _pairs_correct(arrival, pairs, params.horizon)
                for name, xy in preds.items():
                    err = ((xy - gt) ** 2).sum(axis=-1)  # (N, K)
                    ok = np.isfinite(err)
                    sq[rid, name] += np.where(ok, err, 0.0).sum(axis=0)
                    cnt[rid, name] += ok.sum(axis=0)
            if on_scene:
                on_scene(done, total)
    for m in models:
        sq[OVERALL, m] = sum(sq[r, m] for r in rec_ids)
        cnt[OVERALL, m] = sum(cnt[r, m] for r in rec_ids)
    for m in order_models:
        order_ok[OVERALL, m] = sum(order_ok[r, m] for r in rec_ids)
        pair_ok[OVERALL, m] = sum(pair_ok[r, m] for r in rec_ids)
    n_order[OVERALL] = sum(n_order[r] for r in rec_ids)
    n_pairs[OVERALL] = sum(n_pairs[r] for r in rec_ids)
    n_scene[OVERALL] = done
    by_rec = pd.concat([pd.DataFrame({"recording_id": r, "model": m, "t": tk,
                                      "rmse": np.sqrt(sq[r, m] / np.maximum(cnt[r, m], 1)), "n": cnt[r, m].astype(int)})
                        for r in [*rec_ids, OVERALL] for m in models], ignore_index=True)
    by_rec.loc[by_rec["n"] == 0, "rmse"] = np.nan
    curve = by_rec[by_rec["recording_id"] == OVERALL].drop(columns="recording_id").reset_index(drop=True)
    rows = []
    for m in models:
        c = curve[curve["model"] == m]
        row = {"model": m}
        for ta in params.report_at:
            k = int(np.argmin(np.abs(c["t"].to_numpy() - ta)))
            row[f"rmse_{ta:g}s"] = float(c["rmse"].iat[k])
        n_o, n_p = n_order[OVERALL], n_pairs[OVERALL]
        row["order_accuracy"] = pair_ok[OVERALL, m] / n_p if n_p and m in drivers else float("nan")
        row["order_scene_accuracy"] = order_ok[OVERALL, m] / n_o if n_o and m in drivers else float("nan")
        row["n_scenes"] = done
        row["n_order_scenes"] = n_o
        row["n_order_pairs"] = n_p
        rows.append(row)
    if gap_samples is None:
        from coopcli.labels.extract import extract_labels

        gap_samples = extract_labels(tracks, scenario).gap
    gap_acc = gap_accuracy(gap_samples, {m: d for m, d in drivers.items()})
    summary = {}
    for r in [*rec_ids, OVERALL]:
        ga = gap_acc.get(r, {})
        n_gap = ga.pop("samples", 0) if ga else 0
        entry = {}
        baselines = [CV, ARRIVAL] if params.constant_velocity else []
        for m in [*drivers, *baselines, MAJORITY, CRITICAL_GAP]:
            o, op = order_ok.get((r, m)), pair_ok.get((r, m))
            entry[m] = {
                "crossing_order_accuracy": (op / n_pairs[r] if n_pairs[r] else None) if op is not None else None,
                "crossing_order_scene_accuracy": (o / n_order[r] if n_order[r] else None) if o is not None else None,
                "gap_acceptance_accuracy": ga.get(m),
                "scenes": n_scene[r], "order_scenes": n_order[r], "order_pairs": n_pairs[r], "gap_samples": n_gap,
            }
        summary[r] = entry
    return EvalResult(curve, pd.DataFrame(rows), done, by_rec, summary)


MAJORITY = "majority_class"
CRITICAL_GAP = "critical_gap"


def gap_accuracy(gap: pd.DataFrame, drivers: Mapping[str, DriverModel]) -> dict[str, dict]:
    """recording_id (and "all") -> {model: accuracy, majority_class, critical_gap, samples} over the
    gap samples (columns of `labels.samples`: d_targ_i, v_i, d_stop_j, v_j, d_stop_i, follow_up,
    i_first). Empty dict without samples. The majority class is that of the samples themselves."""
    if gap is None or not len(gap):
        return {}
    return gap_accuracy_of(gap, gap_decisions(gap, drivers))


def gap_table_features(gap: pd.DataFrame) -> GapFeatures:
    """`GapFeatures` (n,) of the rows of a gap-sample table (columns of `labels.samples`), every row asked."""
    return GapFeatures(*(gap[c].to_numpy(float) for c in ("d_targ_i", "v_i", "d_stop_j", "v_j", "d_stop_i")),
                       follow_up=gap["follow_up"].to_numpy(bool) if "follow_up" in gap else np.zeros(len(gap), bool),
                       valid=np.ones(len(gap), dtype=bool))


def gap_decisions(gap: pd.DataFrame, drivers: Mapping[str, DriverModel]) -> dict[str, np.ndarray]:
    """model -> (n,) bool gap decisions ("i goes first") on the gap samples, with the critical-gap rule."""
    from coopcli.models.gap_acceptance import RuleGapAcceptance

    f = gap_table_features(gap)
    pred = {m: np.asarray(d.accept_gap(f), dtype=bool) for m, d in drivers.items()}
    pred[CRITICAL_GAP] = np.asarray(RuleGapAcceptance().accept_gap(f), dtype=bool)
    return pred


def gap_accuracy_of(gap: pd.DataFrame, pred: Mapping[str, np.ndarray]) -> dict[str, dict]:
    """`gap_accuracy` of given decisions: model -> (n,) bool over the rows of `gap` (e.g. out-of-fold
    predictions of several models)."""
    y = gap["i_first"].to_numpy(bool)
    rec = gap["recording_id"].astype(str).to_numpy()
    out = {}
    for r in [*sorted(set(rec)), OVERALL]:
        sel = np.ones(len(y), bool) if r == OVERALL else rec == r
        yr = y[sel]
        d = {m: float(np.mean(np.asarray(p)[sel] == yr)) for m, p in pred.items()}
        d[MAJORITY] = float(max(yr.mean(), 1 - yr.mean()))
        d["samples"] = int(sel.sum())
        out[r] = d
    return out


def _scene_times(g: pd.DataFrame, p: EvalParams) -> np.ndarray:
    t_all = np.unique(g["t"].to_numpy())
    grid = np.arange(t_all[0], t_all[-1] - p.dt + 1e-9, p.scene_every)
    return np.unique(t_all[np.clip(np.searchsorted(t_all, grid - 1e-9), 0, len(t_all) - 1)])


class _Recording:
    """One recording's tracks as (track, frame) arrays for fast scene building."""

    def __init__(self, g: pd.DataFrame, events: pd.DataFrame, idx: SceneIndex, scenario: ScenarioMap,
                 route_model=None) -> None:
        self.idx = idx
        self.route_model = route_model
        self.t_all = np.unique(g["t"].to_numpy())
        self.tracks = np.array(sorted(g["track_id"].unique()))
        ti = pd.Index(self.tracks).get_indexer(g["track_id"])
        fi = np.searchsorted(self.t_all, g["t"].to_numpy())
        shape = (len(self.tracks), len(self.t_all))
        self.s, self.v, self.x, self.y, self.a = (np.full(shape, np.nan) for _ in range(5))
        self.s[ti, fi], self.v[ti, fi], self.a[ti, fi] = g["s_f"].to_numpy(), g["v_f"].to_numpy(), g["a_f"].to_numpy()
        self.x[ti, fi], self.y[ti, fi] = g["x"].to_numpy(float), g["y"].to_numpy(float)
        meta = g.groupby("track_id").agg(route=("route", "first"), length=("length", "median"),
                                         width=("width", "median"), t_last=("t", "max")).loc[self.tracks]
        self.route = meta["route"].to_numpy().astype(np.intp)
        self.length = meta["length"].to_numpy(float)
        self.width = meta["width"].to_numpy(float)
        self.t_last = meta["t_last"].to_numpy(float)
        self.s_stop = np.full((len(self.tracks), max(idx.n_zones, 1)), np.nan)  # [m] stop line on own route
        for r_k, r in enumerate(scenario.routes):
            for z_k, z in enumerate(idx.zone_ids):
                zone = next(zz for zz in scenario.conflict_zones if zz.id == z)
                ln = zone.lines(r.id)
                if ln:
                    self.s_stop[self.route == r_k, z_k] = ln.s_stop
        rec = str(g["recording_id"].iat[0])
        ev = events[events["recording_id"] == rec]
        zi = {z: k for k, z in enumerate(idx.zone_ids)}
        self.te = np.full((len(self.tracks), max(idx.n_zones, 1)), np.inf)  # +inf: not observed
        if len(ev):
            i = pd.Index(self.tracks).get_indexer(ev["track_id"])
            k = ev["zone_id"].map(zi).to_numpy(int)
            self.te[i, k] = np.where(ev["entry_before_start"].to_numpy(), -np.inf, ev["entry_t"].fillna(np.inf))
        self.div = route_divergence(scenario)  # (R, R) [m along the first route]
        # s_off[a, b]: arc length on route b of route a's start (routes of one entry: s_b = s_a + s_off)
        self.s_off = np.zeros((idx.n_routes, idx.n_routes))
        for a, ra in enumerate(scenario.routes):
            for b, rb in enumerate(scenario.routes):
                if a != b and ra.entry_id == rb.entry_id:
                    self.s_off[a, b] = float(project(rb.centerline, rb.s, ra.centerline[:1])[0][0])
        entries = [r.entry_id for r in scenario.routes]
        # same_entry[a, b]: routes a and b start at one entry (an HDV on a may be on b)
        self.same_entry = np.array([[ea == eb for eb in entries] for ea in entries])
        if route_model is not None:
            from coopcli.models.route_choice import RouteGeometry  # noqa: PLC0415

            self.geometry = RouteGeometry(scenario, self.div)

    def _present(self, t0: float):
        f = int(np.searchsorted(self.t_all, t0))
        return f, np.nonzero(np.isfinite(self.s[:, f]))[0]

    def start_pose(self, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) smoothed position and (N,) lane-tangent heading of the scene's vehicles at t0."""
        f, veh = self._present(t0)
        return self.idx.pose(self.route[veh], self.s[veh, f])

    def speed(self, t0: float) -> np.ndarray:
        f, veh = self._present(t0)
        return self.v[veh, f]

    def entry_on_observed(self, t0: float, pred_route: np.ndarray, s_pred: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, Z) [s after t0] predicted time the front reaches each stop line of the observed route
        (inf: beyond the horizon, no such line, or the predicted route has left the observed path
        before it). s_pred (N, T+1) along pred_route (N,)."""
        f, veh = self._present(t0)
        obs = self.route[veh]
        pred_route = np.asarray(pred_route, dtype=np.intp)
        line = self.s_stop[veh, : self.idx.n_zones] - self.s_off[pred_route, obs][:, None]  # in pred coords
        same = pred_route == obs
        on_path = same[:, None] | (line < self.div[pred_route, obs][:, None])
        front = s_pred + 0.5 * self.length[veh][:, None]  # (N, T+1), non-decreasing
        out = np.full(line.shape, np.inf)
        for i, z in zip(*np.nonzero(np.isfinite(line) & on_path)):
            k = int(np.searchsorted(front[i], line[i, z], side="left"))
            if k == 0:
                out[i, z] = 0.0
            elif k < front.shape[1]:
                d = max(front[i, k] - front[i, k - 1], 1e-9)
                out[i, z] = t[k - 1] + (line[i, z] - front[i, k - 1]) / d * (t[k] - t[k - 1])
        return out

    def arrival_times(self, t0: float) -> np.ndarray:
        """(N, Z) [s after t0] front at each own-route stop line at the current speed (inf: no line / passed)."""
        f, veh = self._present(t0)
        d = self.s_stop[veh, : self.idx.n_zones] - (self.s[veh, f] + 0.5 * self.length[veh])[:, None]
        te = d / np.maximum(self.v[veh, f], 0.1)[:, None]
        return np.where(np.isfinite(te) & (d > 0), te, np.inf)

    def scene(self, t0: float, p: EvalParams):
        f = int(np.searchsorted(self.t_all, t0))
        veh = np.nonzero(np.isfinite(self.s[:, f]))[0]
        if not len(veh):
            return None
        route = self.route[veh]
        n_r = self.idx.n_routes
        if p.known_routes:  # recorded humans on their true routes (HDVs: the driver model moves them, not the CAV controller)
            st = make_state(route, self.s[veh, f], self.v[veh, f], n_r, length=self.length[veh], width=self.width[veh],
                            is_cav=False)
        elif self.route_model is not None:
            st = self._classified_state(veh, f)
        else:
            st = make_state(route, self.s[veh, f], self.v[veh, f], n_r, length=self.length[veh], width=self.width[veh],
                            is_cav=False, candidate_routes=self.same_entry[route])
        tq = t0 + np.arange(int(round(p.horizon / p.dt)) + 1) * p.dt
        gt = np.stack([_interp(self.t_all, self.x[veh], tq), _interp(self.t_all, self.y[veh], tq)], axis=-1)
        return st, gt, self._pairs(veh, route, t0, p.horizon)

    def _classified_state(self, veh: np.ndarray, f: int):
        """The scene's state with each HDV on the route the classifier picks (`pick_routes`, the
        rule where it cannot choose), its s carried over to that route (routes of one entry share
        their start: s_b = s_a + s_off[a, b]), that route its only candidate."""
        from coopcli.models.route_choice import pick_routes  # noqa: PLC0415
        from coopcli.scene.interactions import assumed_routes  # noqa: PLC0415

        route, n_r = self.route[veh], self.idx.n_routes
        cand = self.same_entry[route]
        kw = dict(length=self.length[veh], width=self.width[veh], is_cav=False)
        rule, _ = assumed_routes(self.idx, make_state(route, self.s[veh, f], self.v[veh, f], n_r, candidate_routes=cand, **kw))
        obs = self.geometry.observe(self.t_all, self.x, self.y, self.v, self.a, self.s, self.route, veh, f)
        pick = pick_routes(self.route_model, self.geometry, obs, cand, rule)
        s = self.s[veh, f] + self.s_off[route, pick]
        return make_state(pick, s, self.v[veh, f], n_r, candidate_routes=np.eye(n_r, dtype=bool)[pick], **kw)

    def _pairs(self, veh: np.ndarray, route: np.ndarray, t0: float, horizon: float):
        """Observed order of the scene's conflicting pairs: (mask (N, N, Z), obs_ij, obs_ji (N, N, Z):
        i (j) entered first, both (N, N, Z): pairs of the mask of which both entered within the
        horizon), or None when the scene has no such pair. Entry times relative to t0."""
        n_z = self.idx.n_zones
        if not n_z:
            return None
        te = self.te[veh, :n_z] - t0
        ahead = te > 0  # not entered at t0
        te_h = np.where(te <= horizon, te, np.inf)
        # unknown: not seen entering within the horizon although the track ended before it
        known = np.isfinite(te_h) | (self.t_last[veh] >= t0 + horizon)[:, None]
        conf = self.idx.conflict[:, route[:, None], route[None, :]].transpose(1, 2, 0)  # (N, N, Z)
        m = conf & (ahead & known)[:, None, :] & (ahead & known)[None, :, :]
        m &= np.isfinite(te_h)[:, None, :] | np.isfinite(te_h)[None, :, :]
        m &= np.triu(np.ones((len(veh), len(veh)), dtype=bool), 1)[..., None]
        if not m.any():
            return None
        both = m & np.isfinite(te_h)[:, None, :] & np.isfinite(te_h)[None, :, :]
        return m, te_h[:, None, :] < te_h[None, :, :], te_h[None, :, :] < te_h[:, None, :], both


def _pair_hits(entry_t: np.ndarray, pairs, horizon: float) -> np.ndarray:
    """(N, N, Z) bool: the predicted order of (i, j) in zone z is the observed one. entry_t (N, Z)
    predicted entry times [s after t0] (beyond the horizon: not entering); pairs from `_Recording._pairs`."""
    _, obs_ij, obs_ji, _ = pairs
    tp = np.where(entry_t <= horizon, entry_t, np.inf)
    p_ij = tp[:, None, :] < tp[None, :, :]
    p_ji = tp[None, :, :] < tp[:, None, :]
    return (p_ij == obs_ij) & (p_ji == obs_ji)


def _order_correct(entry_t: np.ndarray, pairs, horizon: float) -> bool:
    """The scene is correct: every pair of its mask in the observed order."""
    return bool(np.all(_pair_hits(entry_t, pairs, horizon)[pairs[0]]))


def _pairs_correct(entry_t: np.ndarray, pairs, horizon: float) -> int:
    """How many pairs of which both vehicles entered within the horizon are in the observed order."""
    return int(_pair_hits(entry_t, pairs, horizon)[pairs[3]].sum())
