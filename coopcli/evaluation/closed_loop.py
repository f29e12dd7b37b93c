"""Closed-loop measures of driver models on the scenes of held-out recordings.

From every scene of `evaluate_prediction` (one per second, the recorded state at t0) every
vehicle is driven by the model for `horizon` seconds (the rollout: everyone reacts to everyone's
predicted motion, no ground truth after t0) and measured:
* collision rate: share of scenes whose rollout has a collision (2D overlap or two conflicting
  vehicles in one zone, `Prediction.collision`), split by kind: `zone_collision_rate` (two
  conflicting vehicles in one zone at once) and `overlap_collision_rate` (rectangles overlap
  between vehicles that do not conflict in a zone: rear-end and side-by-side). A pair already in
  collision in the recorded state at t0 (overlapping, or two conflicting vehicles in one zone: the
  recordings' HDV model and, with assumed routes, routes the vehicle does not drive give such
  pairs) is not counted for the rest of that rollout: it is no collision the model made; the
  share of scenes with such a pair is `scenes_with_collision_at_t0`;
* share of vehicle-samples outside [0, 1.1 v_max] (v_max: the speed limit at the vehicle);
* mean |v - v_max| [m/s] over vehicle-samples.
Samples count while the vehicle is on its route (s <= the route's exit).
Every vehicle drives its recorded route (`known_routes`, whatever `params` says): the measures are
about the driver model, and an assumed route the vehicle does not drive makes zone conflicts no
driver avoids (t-junction, IDM, 10 s: 10 % of scenes with assumed routes, 0.4 % with recorded ones).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np
import pandas as pd

from coopcli.evaluation.prediction_eval import EvalParams, _Recording, _scene_times
from coopcli.geometry.rectangles import pair_overlap
from coopcli.labels.tracks import prepare_tracks
from coopcli.labels.events import conflict_events
from coopcli.map.scenario import ScenarioMap
from coopcli.models.protocol import DriverModel
from coopcli.prediction.rollout import Prediction, engine_for, predict
from coopcli.scene.index import SceneIndex, build_scene_index
from coopcli.scene.state import SceneState


def collision_at_start(idx: SceneIndex, st: SceneState, pr: Prediction) -> np.ndarray:
    """(N, N) bool: vehicles i and j are in collision at t = 0 of rollout 0 (rectangles overlap,
    or both inside a zone where their routes conflict)."""
    n = st.n
    out = np.zeros((n, n), dtype=bool)
    x, y, h = idx.pose_nearest(pr.route[:, None], pr.s[0][:, :1])
    hit, ia, ib = pair_overlap(x, y, h, st.length, st.width, st.valid)
    out[ia[hit[:, 0]], ib[hit[:, 0]]] = True
    # inside[i, z] at t = 0: entered (entry time 0) and not yet left (exit time > 0)
    inside = pr.on_zone & (pr.zone_entry_t[0] == 0.0) & (pr.zone_exit_t[0] > 0.0)
    conf = idx.conflict[:, pr.route[:, None], pr.route[None, :]]  # (Z, N, N)
    out |= np.any(conf & inside.T[:, :, None] & inside.T[:, None, :], axis=0)
    return out | out.T


def closed_loop_eval(tracks: pd.DataFrame, scenario: ScenarioMap, drivers: Mapping[str, DriverModel],
                     params: EvalParams = EvalParams(), horizon: float = 20.0,
                     on_scene: Callable[[int, int], None] | None = None) -> dict[str, dict]:
    """{model: {scenes, collision_rate, zone_collision_rate, overlap_collision_rate,
    scenes_with_collision_at_t0, share_outside_speed_range, mean_abs_v_minus_vmax, horizon_s}}."""
    params = replace(params, known_routes=True)
    tr = prepare_tracks(tracks, scenario)
    events = conflict_events(tr, scenario)
    idx = build_scene_index(scenario)
    s_exit = np.array([r.s_exit for r in scenario.routes], dtype=float)
    acc = {m: {"scenes": 0, "collisions": 0, "zone": 0, "overlap": 0, "at_t0": 0, "n": 0, "out": 0, "dev": 0.0}
           for m in drivers}
    recs = [g for _, g in tr.groupby("recording_id", sort=True)]
    plans = [_scene_times(g, params) for g in recs]
    total, done = sum(len(p) for p in plans), 0
    for g, t0s in zip(recs, plans):
        rec = _Recording(g, events, idx, scenario)
        for t0 in t0s:
            done += 1
            scene = rec.scene(t0, params)
            if scene is not None:
                st = scene[0]
                for name, drv in drivers.items():
                    pr = predict(idx, st, np.zeros((1, st.n, st.n), dtype=bool), drv, horizon=horizon, dt=params.dt,
                                 keep_previous_for=0.0, check_collisions=True, engine=engine_for(drv))
                    on = pr.s[0] <= s_exit[pr.route][:, None]
                    v, vm = pr.v[0], pr.v_max[0]
                    a = acc[name]
                    a["scenes"] += 1
                    start = collision_at_start(idx, st, pr)
                    zone = pr.zone_conflict[0] & ~start
                    over = pr.overlap[0] & ~pr.zone_conflict[0] & ~start
                    a["collisions"] += int((zone | over).any())
                    a["zone"] += int(zone.any())
                    a["overlap"] += int(over.any())
                    a["at_t0"] += int(start.any())
                    a["n"] += int(on.sum())
                    a["out"] += int(np.sum(on & ((v < 0) | (v > 1.1 * vm))))
                    a["dev"] += float(np.abs(v - vm)[on].sum())
            if on_scene:
                on_scene(done, total)
    return {m: {"scenes": a["scenes"], "collision_rate": a["collisions"] / max(a["scenes"], 1),
                "zone_collision_rate": a["zone"] / max(a["scenes"], 1),
                "overlap_collision_rate": a["overlap"] / max(a["scenes"], 1),
                "scenes_with_collision_at_t0": a["at_t0"] / max(a["scenes"], 1),
                "share_outside_speed_range": a["out"] / max(a["n"], 1),
                "mean_abs_v_minus_vmax": a["dev"] / max(a["n"], 1), "horizon_s": horizon} for m, a in acc.items()}
