"""Regenerate the shipped sample recordings (synthetic; no real recording may be redistributed).

    .venv/bin/python datasets/make_samples.py [--seed 5] [--synth]

`--synth` also rewrites the `synth-*` samples of `coop synth-dataset` (the simulator's HDV model;
two 24 s recordings each, seed 2; openDD with 5 vehicles in the scene to keep the file under 1 MB).
They are left out by default: they come from the compiled simulator, whose floating-point results
may differ in the last bits between machines, while the samples below are byte-for-byte
reproducible (tests/datasets/test_dataset_cli.py).

Vehicles drive the routes of the shipped maps with an IDM speed profile (desired speed from the
speed limit and a 2 m/s^2 lateral-acceleration curve limit, looked ahead 30 m), follow a leader on
their path, and yield at the stop line of a conflict zone to a prioritized vehicle that is in the
zone or, moving, reaches it within 4 s (right of way from the map). A few pedestrians walk straight across.
Samples are recorded inside the drone's field of view (scene radius + 30 m) and written by coop's
own writers in each layout (see datasets/README.md for the frames and offsets). Each sample holds
RECORDINGS recordings (the README's workflow trains with a split by recording), each drawn from its
own random stream (seed, sample, recording).
"""

from __future__ import annotations

import argparse
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from coopcli.datasets.canonical import AgentClass, make_tracks
from coopcli.datasets.interaction import PEDESTRIAN_ID_BASE
from coopcli.datasets.writers import write_ind, write_interaction, write_opendd
from coopcli.geometry.polyline import position_at, project
from coopcli.map.scenario import Route, ScenarioMap
from coopcli.map.scenario_io import load_scenario

HERE = Path(__file__).resolve().parent
MAPS = HERE.parent / "maps"

OPENDD_OFFSET = (603000.0, 5802000.0)  # [m] UTM 32N = roundabout-4 map + this (undo with --offset)
IND_UTM_ORIGIN = (0.0, 0.0)  # [m] xUtmOrigin/yUtmOrigin of the inD sample (the map is local)

A_MAX, B_COMF, T_HEAD, S_MIN, DELTA = 1.5, 2.0, 1.5, 2.0, 4  # IDM [m/s^2, m/s^2, s, m, -]
A_LAT = 2.0  # [m/s^2] lateral acceleration that sets the curve speed
LOOKAHEAD = 30.0  # [m] curve speed looked ahead
YIELD_TIME = 4.0  # [s] a prioritized vehicle this close to the zone is yielded to
FOV_MARGIN = 30.0  # [m] field of view = scene radius + this

# Every sample holds RECORDINGS recordings, so the README's workflow runs on it (training splits by
# recording; extract-labels takes one import with all of them). Lengths keep the files small.
RECORDINGS = 3
IND_SECONDS, IND_VEHICLES = 20.0, 10  # 25 Hz
OPENDD_SECONDS, OPENDD_VEHICLES = 15.0, 8  # 29.97 Hz
INTERACTION_SECONDS, INTERACTION_VEHICLES = 40.0, 12  # 10 Hz


@dataclass
class Vehicle:
    track_id: int
    route: Route
    v_curve: np.ndarray
    t_spawn: float
    s: float
    v: float
    length: float
    width: float
    cls: AgentClass
    phase: float
    a: float = 0.0
    active: bool = False
    done: bool = False
    rows: list = field(default_factory=list)


def curve_speed(r: Route) -> np.ndarray:
    v = np.minimum(r.speed_limit, np.sqrt(A_LAT / np.maximum(np.abs(r.curvature), 1e-4)))
    out = v.copy()
    for i in range(len(v)):
        j = np.searchsorted(r.s, r.s[i] + LOOKAHEAD)
        out[i] = v[i:j].min() if j > i else v[i]
    return out


def conflicts(m: ScenarioMap) -> dict[str, list[tuple[float, float, str, float, float]]]:
    """route -> [(s_stop, s_target, high route, its s_stop, its s_target)] where it must yield."""
    out: dict[str, list] = {r.id: [] for r in m.routes}
    for z in m.conflict_zones:
        for p in z.priority:
            lo, hi = z.lines(p.low), z.lines(p.high)
            if lo and hi:
                out[p.low].append((lo.s_stop, lo.s_target, p.high, hi.s_stop, hi.s_target))
    return out


def simulate(m: ScenarioMap, rng: np.random.Generator, *, rate: float, duration: float, n_vehicles: int) -> list[Vehicle]:
    entries = sorted({r.entry_id for r in m.routes})
    by_entry = {e: [r for r in m.routes if r.entry_id == e] for e in entries}
    yields = conflicts(m)
    curves = {r.id: curve_speed(r) for r in m.routes}
    vehicles: list[Vehicle] = []
    last_spawn = {e: -1e9 for e in entries}
    for k, t0 in enumerate(sorted(rng.uniform(-12.0, duration - 18.0, n_vehicles))):
        e = entries[int(rng.integers(len(entries)))]
        t0 = max(t0, last_spawn[e] + 3.5)
        last_spawn[e] = t0
        r = by_entry[e][int(rng.integers(len(by_entry[e])))]
        truck = rng.random() < 0.1
        s0 = max(0.0, r.s_entry - 45.0)
        vehicles.append(
            Vehicle(k + 1, r, curves[r.id], t0, s0, 0.8 * float(curves[r.id][0]), 9.0 if truck else float(rng.uniform(4.2, 4.9)),
                    2.5 if truck else 1.8, AgentClass.TRUCK if truck else AgentClass.CAR, float(rng.uniform(0, 2 * np.pi)))
        )
    dt = 1.0 / rate
    for step in range(int(np.floor(-15.0 * rate)), int(np.round(duration * rate))):
        t = step / rate
        for veh in vehicles:
            if not veh.active and not veh.done and t >= veh.t_spawn:
                veh.active = True
        act = [v for v in vehicles if v.active]
        if not act:
            continue
        xy = np.array([position_at(v.route.centerline, v.route.s, np.array(v.s)) for v in act])
        for i, ego in enumerate(act):
            r = ego.route
            v_des = float(np.interp(ego.s, r.s, ego.v_curve))
            gap, v_lead = np.inf, 0.0
            others = [j for j in range(len(act)) if j != i]
            if others:
                s_o, lat_o = project(r.centerline, r.s, xy[others])
                for j, so, lo in zip(others, s_o, lat_o):
                    d = so - ego.s
                    if abs(lo) < 1.5 and 0.0 < d < 80.0 and so < r.length - 0.5:
                        g = d - 0.5 * (ego.length + act[j].length)
                        if g < gap:
                            gap, v_lead = g, act[j].v
            for s_stop, s_target, high, h_stop, h_target in yields[r.id]:
                if ego.s > s_stop - 1.0 or s_stop - ego.s > 50.0:
                    continue
                for o in act:
                    if o.route.id != high or o is ego:
                        continue
                    in_zone = h_stop - 0.5 <= o.s <= h_target + 0.5 * o.length
                    soon = o.s < h_stop and o.v > 1.0 and (h_stop - o.s) / o.v < YIELD_TIME  # a waiting one is not
                    if in_zone or soon:
                        g = s_stop - ego.s - 0.5 * ego.length
                        if g < gap:
                            gap, v_lead = max(g, 0.1), 0.0
            s_star = S_MIN + ego.v * T_HEAD + ego.v * (ego.v - v_lead) / (2 * np.sqrt(A_MAX * B_COMF))
            acc = A_MAX * (1 - (ego.v / max(v_des, 0.1)) ** DELTA - (max(s_star, 0.0) / max(gap, 0.1)) ** 2)
            ego.a = float(np.clip(acc, -6.0, A_MAX))
        for ego in act:
            if t >= 0:
                ego.rows.append((t, ego.s, ego.v, ego.a))
            ego.v = max(0.0, ego.v + ego.a * dt)
            ego.s += ego.v * dt
            if ego.s >= ego.route.length - 1.0:
                ego.active, ego.done = False, True
    return vehicles


def vehicle_table(m: ScenarioMap, vehicles: list[Vehicle], rec_id: str, first_id: int) -> list[dict]:
    parts = []
    for k, veh in enumerate(v for v in vehicles if v.rows):
        t, s, v, a = (np.array(c) for c in zip(*veh.rows))
        r = veh.route
        xy = position_at(r.centerline, r.s, s)
        h = np.interp(s, r.s, np.unwrap(r.heading))
        lat = 0.15 * np.sin(2 * np.pi * t / 8.0 + veh.phase)  # [m] a little weaving
        xy = xy + lat[:, None] * np.column_stack([-np.sin(h), np.cos(h)])
        fov = np.hypot(xy[:, 0] - m.center[0], xy[:, 1] - m.center[1]) <= m.radius + FOV_MARGIN
        if fov.sum() < 5:
            continue
        n = int(fov.sum())
        parts.append(dict(recording_id=[rec_id] * n, track_id=np.full(n, first_id + k), t=t[fov], x=xy[fov, 0], y=xy[fov, 1],
                          heading=h[fov], v=v[fov], a=a[fov], length=np.full(n, veh.length), width=np.full(n, veh.width),
                          agent_class=[veh.cls.value] * n))
    return parts


def pedestrian_table(m: ScenarioMap, rng: np.random.Generator, rec_id: str, first_id: int, rate: float, duration: float, n: int = 2) -> list[dict]:
    parts = []
    for k in range(n):
        ang = rng.uniform(0, 2 * np.pi)
        start = np.asarray(m.center) + (m.radius + 10) * np.array([np.cos(ang), np.sin(ang)])
        h = ang + np.pi + rng.uniform(-0.4, 0.4)
        speed = rng.uniform(1.1, 1.5)
        t = np.arange(int(rng.uniform(0, 0.3 * duration) * rate), int(duration * rate)) / rate
        t = t[: int(60 * rate)]
        d = (t - t[0]) * speed
        xy = start + d[:, None] * np.array([np.cos(h), np.sin(h)])
        keep = np.hypot(xy[:, 0] - m.center[0], xy[:, 1] - m.center[1]) <= m.radius + 12
        cnt = int(keep.sum())
        parts.append(dict(recording_id=[rec_id] * cnt, track_id=np.full(cnt, first_id + k), t=t[keep], x=xy[keep, 0], y=xy[keep, 1],
                          heading=np.full(cnt, h), v=np.full(cnt, speed), a=np.zeros(cnt), length=np.full(cnt, 0.5),
                          width=np.full(cnt, 0.5), agent_class=[AgentClass.PEDESTRIAN.value] * cnt))
    return parts


def table(parts: list[dict]) -> pd.DataFrame:
    cols = {k: np.concatenate([np.asarray(p[k]) for p in parts]) for k in parts[0]}
    return make_tracks(cols)


def recording(m: ScenarioMap, rng: np.random.Generator, rec_id: str, *, rate: float, duration: float, n_vehicles: int,
              first_vehicle: int = 1, first_ped: int = 100, decimals: int | None = None) -> pd.DataFrame:
    veh = simulate(m, rng, rate=rate, duration=duration, n_vehicles=n_vehicles)
    df = table(vehicle_table(m, veh, rec_id, first_vehicle) + pedestrian_table(m, rng, rec_id, first_ped, rate, duration))
    if decimals is not None:
        for c in ("x", "y", "v", "a", "heading"):
            df[c] = df[c].round(decimals)
        df["heading"] = ((df["heading"] + np.pi) % (2 * np.pi) - np.pi)
    return df


SYNTH_SAMPLES = (  # (folder, map, format, vehicles in the scene)
    ("synth-ind-main-road", "main-road", "ind", (3, 10)),
    ("synth-opendd-roundabout-4", "roundabout-4", "opendd", (5, 5)),
    ("synth-interaction-t-junction", "t-junction", "interaction", (3, 10)),
)
SYNTH_SEED = 2
SYNTH_MINUTES, SYNTH_RECORDING_MINUTES = 0.8, 0.4  # two 24 s recordings per sample


def synth_samples(out: Path) -> None:
    """The `coop synth-dataset` samples (as `coop synth-dataset --minutes 0.8 --recording-minutes 0.4 --seed 2`)."""
    from coopcli.experiments.synth_dataset import SynthParams, write_synth_dataset

    for folder, name, fmt, (lo, hi) in SYNTH_SAMPLES:
        shutil.rmtree(out / folder, ignore_errors=True)
        params = SynthParams(minutes=SYNTH_MINUTES, recording_minutes=SYNTH_RECORDING_MINUTES, min_vehicles=lo, max_vehicles=hi, seed=SYNTH_SEED)
        for r in write_synth_dataset(load_scenario(MAPS / f"{name}.json"), fmt, out / folder, params):
            print(f"{folder}: demand {r.demand}, {r.vehicles} vehicles, longest stand {r.longest_stand:.0f} s, "
                  f"{'stall-free' if r.stall_free else 'NOT stall-free'} after {r.tries} tries")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--synth", action="store_true", help="also rewrite the synth-* samples (coop synth-dataset)")
    args = ap.parse_args()
    out: Path = args.out

    def rng(sample: int, k: int) -> np.random.Generator:
        """One stream per (sample, recording): a sample's recordings do not shift the others'."""
        return np.random.default_rng([args.seed, sample, k])

    ind_dir = out / "ind-main-road" / "data"
    shutil.rmtree(out / "ind-main-road", ignore_errors=True)
    m = load_scenario(MAPS / "main-road.json")
    for k in range(RECORDINGS):
        df = recording(m, rng(0, k), f"{k:02d}", rate=25.0, duration=IND_SECONDS, n_vehicles=IND_VEHICLES, first_vehicle=0)
        write_ind(df, ind_dir, k, frame_rate=25.0, utm_origin=IND_UTM_ORIGIN, decimals=2)

    shutil.rmtree(out / "opendd-roundabout-4", ignore_errors=True)
    m = load_scenario(MAPS / "roundabout-4.json")
    meas = {}
    for k in range(1, RECORDINGS + 1):
        df = recording(m, rng(1, k), f"rdb1_{k}", rate=29.97, duration=OPENDD_SECONDS, n_vehicles=OPENDD_VEHICLES)
        df["x"] += OPENDD_OFFSET[0]
        df["y"] += OPENDD_OFFSET[1]
        meas[f"rdb1_{k}"] = df
    write_opendd(meas, out / "opendd-roundabout-4" / "trajectories_rdb1_v3.sqlite")

    shutil.rmtree(out / "interaction-t-junction", ignore_errors=True)
    m = load_scenario(MAPS / "t-junction.json")
    for k in range(RECORDINGS):
        df = recording(m, rng(2, k), f"T_JUNCTION/{k:03d}", rate=10.0, duration=INTERACTION_SECONDS, n_vehicles=INTERACTION_VEHICLES,
                       first_ped=PEDESTRIAN_ID_BASE + 1)
        write_interaction(df, out / "interaction-t-junction" / "recorded_trackfiles" / "T_JUNCTION" / f"vehicle_tracks_{k:03d}.csv", decimals=3)
    if args.synth:
        synth_samples(out)
    for p in sorted(out.rglob("*")):
        if p.is_file() and p.suffix in (".csv", ".sqlite", ".png"):
            print(f"{p.relative_to(out)}: {p.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
