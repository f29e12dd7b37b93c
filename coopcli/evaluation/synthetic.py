"""Synthetic associated recordings: vehicles driven along a map's routes by the predictor itself.

For tests, default weights and demos until real recordings are imported (these are NOT real
driving data). Closed loop: every `dt` the scene is advanced one step by `predict` (one
candidate, the empty priority set; every vehicle knows its own route). Vehicles arrive at every
entry as a Poisson stream of `flow` [veh/s] at the route start (>= 80 m before the first zone)
with 60-90 % of the speed limit, when the first 25 m of the lane are free, and leave 3 m before
their route's end. The "true" drivers are IDM + the rule gap acceptance with parameters drawn
per recording (a, T, critical gap), so that default-parameter models are not the truth.
Observed s and v carry Gaussian noise (0.05 m, 0.05 m/s) like drone detections.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from coopcli.map.scenario import ScenarioMap
from coopcli.models.gap_acceptance import GapAcceptanceParams, RuleGapAcceptance
from coopcli.models.idm import IDM, IDMParams
from coopcli.models.protocol import Driver
from coopcli.prediction.rollout import predict
from coopcli.scene.index import SceneIndex, build_scene_index
from coopcli.scene.state import make_state

SPAWN_CLEAR = 25.0  # [m] lane start that must be free to insert a vehicle
NOISE_S = 0.05  # [m]
NOISE_V = 0.05  # [m/s]


def truth_driver(rng: np.random.Generator) -> Driver:
    """IDM + rule gap acceptance with randomized parameters (the synthetic recordings' drivers)."""
    idm = IDMParams(a=float(rng.uniform(0.8, 2.0)), b=float(rng.uniform(1.5, 2.5)), T=float(rng.uniform(0.8, 1.6)))
    tc = float(rng.uniform(3.5, 6.0))
    gap = GapAcceptanceParams(critical_gap=tc, follow_up=min(3.0, tc))
    return Driver(IDM(idm), RuleGapAcceptance(gap))


def synthetic_recording(scenario: ScenarioMap, recording_id: str, *, duration: float = 60.0, flow: float = 0.08,
                        dt: float = 0.1, seed: int = 0, idx: SceneIndex | None = None) -> pd.DataFrame:
    """Canonical tracks + route_id, s, lateral of one synthetic recording."""
    rng = np.random.default_rng(seed)
    idx = idx or build_scene_index(scenario)
    driver = truth_driver(rng)
    routes = scenario.routes
    entries = sorted({r.entry_id for r in routes})
    by_entry = {e: [k for k, r in enumerate(routes) if r.entry_id == e] for e in entries}
    entry_of = np.array([entries.index(r.entry_id) for r in routes])
    r_len = np.array([r.length for r in routes])
    route = np.zeros(0, dtype=np.intp)
    s = np.zeros(0)
    v = np.zeros(0)
    length = np.zeros(0)
    ids = np.zeros(0, dtype=np.int64)
    next_id = 0
    rows = []
    n_steps = int(round(duration / dt))
    pending = np.zeros(len(entries), dtype=int)
    for k in range(n_steps + 1):
        t = k * dt
        pending += rng.poisson(flow * dt, len(entries))
        for e in np.nonzero(pending)[0]:
            near = (entry_of[route] == e) & (s - 0.5 * length < SPAWN_CLEAR)
            if near.any():
                continue
            r = int(rng.choice(by_entry[entries[e]]))
            lim = float(routes[r].speed_limit[0])
            route = np.r_[route, r]
            s = np.r_[s, 3.0]
            v = np.r_[v, lim * rng.uniform(0.6, 0.9)]
            length = np.r_[length, rng.uniform(4.0, 5.2)]
            ids = np.r_[ids, next_id]
            next_id += 1
            pending[e] -= 1
        keep = s < r_len[route] - 3.0
        route, s, v, length, ids = route[keep], s[keep], v[keep], length[keep], ids[keep]
        if not len(s):
            continue
        xy, h = idx.pose(route, s)
        rows.append(pd.DataFrame({"t": t, "track_id": ids, "route": route, "s": s, "v": v, "length": length,
                                  "x": xy[:, 0], "y": xy[:, 1], "heading": h}))
        if k == n_steps:
            break
        st = make_state(route, s, v, idx.n_routes, length=length, is_cav=False)  # humans: the driver model moves them
        pr = predict(idx, st, np.zeros((1, len(s), len(s)), dtype=bool), driver, horizon=dt, dt=dt,
                     keep_previous_for=0.0, check_collisions=False)
        s, v = pr.s[0, :, 1].copy(), pr.v[0, :, 1].copy()
    df = pd.concat(rows, ignore_index=True)
    df = df.sort_values(["track_id", "t"], kind="stable").reset_index(drop=True)
    a = df.groupby("track_id")["v"].diff().fillna(0.0) / dt
    n = len(df)
    return pd.DataFrame({
        "recording_id": recording_id,
        "track_id": df["track_id"].astype(str),
        "t": df["t"].round(6),
        "x": df["x"], "y": df["y"], "heading": df["heading"],
        "v": np.maximum(df["v"] + rng.normal(0, NOISE_V, n), 0.0),
        "a": a,
        "length": df["length"], "width": 1.8,
        "agent_class": "car",
        "route_id": np.asarray([r.id for r in routes], dtype=object)[df["route"].to_numpy()],
        "s": df["s"] + rng.normal(0, NOISE_S, n),
        "lateral": 0.0,
    })


def synthetic_tracks(scenario: ScenarioMap, n_recordings: int, *, duration: float = 60.0, flow: float = 0.08,
                     seed: int = 0, prefix: str = "syn") -> pd.DataFrame:
    """Several synthetic recordings ("<prefix>00", ...) with seeds seed, seed + 1, ..."""
    idx = build_scene_index(scenario)
    return pd.concat([synthetic_recording(scenario, f"{prefix}{k:02d}", duration=duration, flow=flow, seed=seed + k,
                                          idx=idx) for k in range(n_recordings)], ignore_index=True)
