"""Gap-acceptance and acceleration samples, with the predictor's own feature extraction.

Observed frames are turned into `SceneState`s and passed through `coopcli.scene.features`
(the functions the rollout uses), so a trained model sees in prediction exactly the inputs it
was trained on. Frames are taken every `sample_dt` = 0.2 s (the planner's and rollout's step;
neighbouring 25 Hz frames are nearly identical samples) and processed in windows of
`window` = 10 s: the vehicles present in a window form one scene (their observed routes, known:
every vehicle is a "CAV" with its own route, no NC lists), the window's frames its batch axis B.
A vehicle absent from a frame is placed far past the end of its route (it then neither leads
nor conflicts).

Observed gap decision (the `stop_entry` input of `acc_features`, "must stop"): vehicle i halts
for a conflict entry (j, zone) while it has not entered and j has not passed, and either j is
inside the zone or the map gives j right of way and j entered the zone before i did.

Gap samples: at each sampled frame, for each vehicle i without right of way toward a
conflicting vehicle j that has it (the zone's priority pair), when
* i approaches: its front is 0 < d_stop_i <= `approach_distance` = 50 m before its stop line
  (about 3.6 s at 50 km/h, where drivers start to adapt to the crossing traffic, and the radius
  of the paper's ~100 m scenes);
* j approaches or occupies the zone: d_stop_j <= `approach_distance_j` = 100 m (D_CAP, the
  distance the networks see at most; a nearer limit would leave almost only "i yields" samples
  at main roads, where side-road drivers go when j is still far) and its rear has not passed
  the target line;
* i faces the gap itself (`first_in_line`): it has no leader, or its leader's front has reached the
  stop line (the leader enters the zone: i may follow it into the same gap, `follow_up`). A vehicle
  queued behind one that has not reached the line does not choose a gap, its leader does, and its
  order follows its leader's; field studies of gap acceptance likewise observe the first vehicle of
  the queue and the follow-ups (Brilon, Koenig & Troutbeck 1999). MLP_gap sees d_targ_i, not
  d_stop_i, so a queued vehicle looks like one standing at the line of a longer zone. On synthetic
  main-road recordings 20 % of the former samples were such queued frames;
* the order of their entries is observed (so the label is known): both entries, or one vehicle
  had not entered when last seen while the other had entered before (`events.observed_first`;
  e.g. i waits at the stop line until the recording ends while j passes: i let j go first).
Features (d_targ_i, v_i, d_stop_j, v_j) from `gap_features`; label `i_first`: i entered first.

Acceleration samples: every present vehicle at every sampled frame: the MLP_acc features
(`acc_features`, then `AccFeatures.matrix()` with its documented fill values) and the observed
acceleration `a` (derivative of the smoothed speed, `tracks.py`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from coopcli.labels.events import observed_first, route_candidates
from coopcli.models.protocol import ACC_FEATURE_NAMES, ALL_ACC_INPUTS, ALL_GAP_INPUTS, GAP_FEATURE_NAMES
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
from coopcli.scene.interactions import build_interactions
from coopcli.scene.index import SceneIndex
from coopcli.scene.state import make_state

ABSENT_S = 1e6  # [m] where a vehicle absent from a frame is put: past every line, on no path


@dataclass(frozen=True)
class SampleParams:
    sample_dt: float = 0.2  # [s] frame step of the samples
    window: float = 10.0  # [s] frames processed as one batch
    approach_distance: float = 50.0  # [m] d_stop_i limit of gap samples
    approach_distance_j: float = 100.0  # [m] d_stop_j limit of gap samples (D_CAP)
    first_in_line: bool = True  # gap samples only of a vehicle that faces the gap itself (module docstring)

    def __post_init__(self) -> None:
        if not (self.sample_dt > 0 and self.window > 0 and self.approach_distance > 0 and self.approach_distance_j > 0):
            raise ValueError("sample_dt, window and approach distances must be > 0")


def entry_times(events: pd.DataFrame, rec: str, tracks: np.ndarray, zone_ids: tuple[str, ...]) -> np.ndarray:
    """te (N, Z) [s]: entry time of each track into each zone; -inf before its track started, +inf
    never observed (or not on its route)."""
    te = np.full((len(tracks), max(len(zone_ids), 1)), np.inf)
    ev = events[events["recording_id"] == rec]
    if ev.empty:
        return te
    ti = {t: i for i, t in enumerate(tracks)}
    zi = {z: k for k, z in enumerate(zone_ids)}
    i = ev["track_id"].map(ti)
    ok = i.notna().to_numpy()
    ev, i = ev[ok], i[ok].astype(int).to_numpy()
    k = ev["zone_id"].map(zi).astype(int).to_numpy()
    val = np.where(ev["entry_before_start"].to_numpy(), -np.inf, ev["entry_t"].fillna(np.inf).to_numpy())
    te[i, k] = val
    return te


def recording_samples(tr: pd.DataFrame, events: pd.DataFrame, idx: SceneIndex, p: SampleParams,
                      div: np.ndarray | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Gap and acceleration samples of one recording's prepared tracks. div: `events.route_divergence`
    of the map (None: only orders with both entries observed)."""
    rec = str(tr["recording_id"].iat[0])
    t_all = np.unique(tr["t"].to_numpy())
    dt_frame = float(np.median(np.diff(t_all))) if len(t_all) > 1 else p.sample_dt
    step = max(int(round(p.sample_dt / max(dt_frame, 1e-6))), 1)
    t_s = t_all[::step]
    sub = tr[tr["t"].isin(t_s)]
    tracks = np.array(sorted(sub["track_id"].unique()))
    if not len(tracks):
        return _empty_gap(), _empty_acc()
    meta = sub.groupby("track_id").agg(route=("route", "first"), length=("length", "median"),
                                       width=("width", "median")).loc[tracks]
    ti = pd.Index(tracks).get_indexer(sub["track_id"])
    fi = np.searchsorted(t_s, sub["t"].to_numpy())
    n_all, n_t = len(tracks), len(t_s)
    s_all = np.full((n_all, n_t), np.nan)
    v_all = np.zeros((n_all, n_t))
    a_all = np.zeros((n_all, n_t))
    s_all[ti, fi] = sub["s_f"].to_numpy()
    v_all[ti, fi] = sub["v_f"].to_numpy()
    a_all[ti, fi] = sub["a_f"].to_numpy()
    te_all = entry_times(events, rec, tracks, idx.zone_ids)
    last = tr.groupby("track_id").agg(t_last=("t", "max"), s_last=("s_f", "last")).loc[tracks]
    t_last = last["t_last"].to_numpy(float)
    if div is None:
        cand = np.zeros((len(tracks), idx.n_routes), dtype=bool)
        t_last = np.full(len(tracks), -np.inf)  # no right-censored order
    else:
        cand = route_candidates(meta["route"].to_numpy(np.intp), last["s_last"].to_numpy(float), div)
    per_win = max(int(round(p.window / p.sample_dt)), 1)
    gaps, accs = [], []
    for w0 in range(0, n_t, per_win):
        cols = slice(w0, min(w0 + per_win, n_t))
        present = np.isfinite(s_all[:, cols])
        veh = np.nonzero(present.any(axis=1))[0]
        if not len(veh):
            continue
        g, a = _window(idx, p, rec, tracks[veh], meta.iloc[veh], t_s[cols], s_all[veh, cols], v_all[veh, cols],
                       a_all[veh, cols], present[veh], te_all[veh], t_last[veh], cand[veh])
        gaps.append(g)
        accs.append(a)
    return (pd.concat(gaps, ignore_index=True) if gaps else _empty_gap(),
            pd.concat(accs, ignore_index=True) if accs else _empty_acc())


@dataclass(frozen=True)
class ObservedFeatures:
    """The predictor's feature extraction on given states (N, B) of one window's scene: positions s
    (absent vehicles at ABSENT_S), speeds v, fronts, next zones, leaders, conflict view, the MLP_acc
    features `acc` with the observed gap decision, and the entry times te_i, te_j (C, N) [s] of each
    conflict entry's two vehicles."""

    s: np.ndarray
    v: np.ndarray
    front: np.ndarray
    nz: tuple
    lead: object
    view: object
    acc: object
    te_i: np.ndarray
    te_j: np.ndarray


def window_interactions(idx: SceneIndex, route: np.ndarray, length: np.ndarray, width: np.ndarray, s_obs: np.ndarray):
    """The `Interactions` of a window's vehicles (N,) on their observed routes; s_obs (N, B) [m],
    NaN where absent: entries of zones a vehicle left before the window are not listed."""
    s0 = np.nanmin(s_obs, axis=1)
    st = make_state(route, s0, 0.0, idx.n_routes, length=length, width=width)
    return build_interactions(idx, st)


def observed_features(idx: SceneIndex, inter, length: np.ndarray, te: np.ndarray, s_obs: np.ndarray,
                      v_obs: np.ndarray, present: np.ndarray) -> ObservedFeatures:
    """Features of the vehicles (N,) at states s_obs, v_obs (N, B) [m, m/s] (present (N, B) bool),
    with the observed gap decision (module docstring) from the entry times te (N, Z) [s]. Used by
    the label extraction on observed frames and by the rollout training of MLP_acc on rolled-out
    states (`coopcli.training.rollout_acc`)."""
    route = inter.route
    s = np.where(present, s_obs, ABSENT_S)
    v = np.where(present, v_obs, 0.0)
    front = s + (0.5 * length)[:, None]
    flat = grid_flat(idx, route, np.where(present, s, 0.0))
    nz = next_zone(idx, route, np.where(present, front, 0.0))
    lead = leaders(inter, s, v)
    view = conflict_view(inter, s, v, front)
    # the observed decision per entry: j_first[c, i] (j entered the zone before i)
    zone = inter.c_zone
    te_i = te[np.arange(len(length))[None, :], zone]
    te_j = te[inter.c_j, zone]
    j_first = (te_j < te_i) & inter.c_valid[..., 0]
    stop_entry = view.open_i & (view.inside_j | (inter.c_j_prio & j_first[..., None]))
    d_hold = halt_distance(inter, view, front)
    f = acc_features(idx, inter, s, v, front, lead, view, d_hold, stop_entry, nz, ALL_ACC_INPUTS, flat)
    return ObservedFeatures(s, v, front, nz, lead, view, f, te_i, te_j)


def _window(idx: SceneIndex, p: SampleParams, rec: str, tracks: np.ndarray, meta: pd.DataFrame, t: np.ndarray,
            s_obs: np.ndarray, v_obs: np.ndarray, a_obs: np.ndarray, present: np.ndarray, te: np.ndarray,
            t_last: np.ndarray, cand: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Samples of one window: N vehicles (present somewhere in it) x B frames."""
    route = meta["route"].to_numpy().astype(np.intp)
    length = meta["length"].to_numpy().astype(float)
    inter = window_interactions(idx, route, length, meta["width"].to_numpy().astype(float), s_obs)
    ob = observed_features(idx, inter, length, te, s_obs, v_obs, present)
    s, v, front, nz, lead, view, f = ob.s, ob.v, ob.front, ob.nz, ob.lead, ob.view, ob.acc
    zone = inter.c_zone
    te_i, te_j, cv = ob.te_i, ob.te_j, inter.c_valid[..., 0]
    fu = follow_up(lead, front, nz, length)
    # ask[c, i, b]: a gap sample of i toward prioritized j at frame b
    pj = present[inter.c_j]
    d = p.approach_distance
    # the order is observed: both entered, or one waited (not entered when last seen) while the other
    # entered, and every route the waiting one could still be on conflicts with the other's
    rj = route[inter.c_j]  # (C, N)
    conf_any = idx.conflict.any(axis=0)  # (R, R)
    j_over = (idx.conflict & idx.prio).any(axis=0)  # j_over[r_j, r]: j has way over r somewhere
    ok_i = np.all(~cand[None, :, :] | j_over[rj], axis=-1)  # i waits for j
    ok_j = np.all(~cand[inter.c_j] | conf_any[route[None, :].repeat(len(rj), 0)], axis=-1)  # j waits for i
    known_o, _ = observed_first(te_i, te_j, t_last[None, :], t_last[inter.c_j], ok_i, ok_j)
    known = (cv & known_o)[..., None]
    ask = (inter.c_j_prio & known & present[None] & pj & (view.d_stop_i > 0) & (view.d_stop_i <= d)
           & (view.d_stop_j <= p.approach_distance_j) & view.not_passed_j)
    if p.first_in_line:
        # no leader whose front is still before i's stop line (the follow_up test's rear bound)
        ask &= ~lead.has_lead[None] | (lead.gap[None] >= view.d_stop_i - length[None, :, None])
    gf = gap_features(inter, view, v, front, fu, ask, ALL_GAP_INPUTS)
    c_k, i_k, b_k = np.nonzero(ask)
    gx = gf.matrix(ask)
    gap = pd.DataFrame(gx.astype(float), columns=list(GAP_FEATURE_NAMES))
    j_k = inter.c_j[c_k, i_k]
    z_k = zone[c_k, i_k]
    gap.insert(0, "recording_id", rec)
    gap.insert(1, "t", t[b_k])
    gap.insert(2, "track_i", tracks[i_k])
    gap.insert(3, "track_j", tracks[j_k])
    gap.insert(4, "zone_id", np.asarray(idx.zone_ids, dtype=object)[z_k] if len(z_k) else np.array([], dtype=object))
    gap["d_stop_i"] = np.asarray(view.d_stop_i, dtype=float)[c_k, i_k, b_k]
    gap["follow_up"] = np.broadcast_to(fu, s.shape)[i_k, b_k]
    gap["i_first"] = te_i[c_k, i_k] < te_j[c_k, i_k]
    # acceleration samples of every present vehicle at every frame
    i_a, b_a = np.nonzero(present)
    x = f.matrix()[i_a, b_a].astype(float)
    acc = pd.DataFrame(x, columns=list(ACC_FEATURE_NAMES))
    acc.insert(0, "recording_id", rec)
    acc.insert(1, "t", t[b_a])
    acc.insert(2, "track_id", tracks[i_a])
    acc["has_stop"] = f.has_stop[i_a, b_a]
    acc["has_lead"] = f.has_lead[i_a, b_a]
    acc["has_conf"] = f.has_conf[i_a, b_a]
    acc["a"] = a_obs[i_a, b_a]
    return gap, acc


def _empty_gap() -> pd.DataFrame:
    cols = {"recording_id": object, "t": float, "track_i": object, "track_j": object, "zone_id": object,
            **{n: float for n in GAP_FEATURE_NAMES}, "d_stop_i": float, "follow_up": bool, "i_first": bool}
    return pd.DataFrame({c: pd.Series(dtype=d) for c, d in cols.items()})


def _empty_acc() -> pd.DataFrame:
    cols = {"recording_id": object, "t": float, "track_id": object, **{n: float for n in ACC_FEATURE_NAMES},
            "has_stop": bool, "has_lead": bool, "has_conf": bool, "a": float}
    return pd.DataFrame({c: pd.Series(dtype=d) for c, d in cols.items()})
