"""Wall time of `predict` per batch: B in {1, 10, 100} x N in {5, 10, 20, 40}, 12 s horizon, dt 0.2 s.

Run on one core:  taskset -c 0 .venv/bin/python bench/prediction.py
Scene: the shipped main-road intersection (maps/main-road.json; a built-in crossing if missing),
vehicles queued on all entries (40 % HDVs), B random consistent priority sets over conflicting
CAV pairs. Drivers: IDM + rule gap acceptance, and MLP_acc + MLP_gap of the paper's size (2 x 16
tanh, random weights). Every case runs with the default engine ("auto": THE step of the simulator,
the CAVs by their controller; HDVs by IDM + rule inside the step, or by the MLPs' command as external
slots of it; scenes of HDVs only would run the features kernel), and the
small ones (B * N <= 400) with engine="numpy" too; each is warmed up first, so numba's one compile
(or cache load) per process is not timed. Beside each case the floor measured in the same run: the
driver's formulas alone over the same B * N * T rows in one batched numpy call (IDM:
`models.idm.idm_acceleration`; MLPs: MLP_acc's and MLP_gap's forward pass, float32), and the ratio of
the prediction to it. Prints a table, then as its last line JSON {"batch_ms": {"idm": {"B100_N10": ms,
...}, "mlp": {...}}, "floor_ms": {...}, "ratio_to_floor": {"idm": {...}, "mlp": {...}}} (medians).

`--dt-error` instead measures the error of dt = 0.2 s against dt = 0.05 s (positions, zone
entry times, crossing order) over random scenes and prints it as JSON.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopcli.map.scenario import ScenarioMap  # noqa: E402
from coopcli.models.gap_acceptance import RuleGapAcceptance  # noqa: E402
from coopcli.models.idm import IDM, idm_acceleration  # noqa: E402
from coopcli.models.mlp import MLP, MLPAcc, MLPGap  # noqa: E402
from coopcli.models.protocol import ACC_FEATURE_NAMES, GAP_FEATURE_NAMES, Driver  # noqa: E402
from coopcli.scene.interactions import build_interactions  # noqa: E402
from coopcli.prediction.rollout import predict  # noqa: E402
from coopcli.scene.index import SceneIndex, build_scene_index  # noqa: E402
from coopcli.scene.state import SceneState, make_state  # noqa: E402


def load_map(name: str = "main-road") -> ScenarioMap:
    path = ROOT / "maps" / f"{name}.json"
    if path.exists():
        from coopcli.map.scenario_io import load_scenario

        return load_scenario(path)
    sys.path.insert(0, str(ROOT / "tests"))
    from prediction.scenes import crossing  # type: ignore[import-not-found]

    return crossing()


def queued_state(m: ScenarioMap, idx: SceneIndex, n: int, rng: np.random.Generator, spacing: float = 9.0) -> SceneState:
    """n vehicles queued on the entries in turn, 8 m/s, 40 % HDVs (candidate routes: their entry's)."""
    entries = sorted({r.entry_id for r in m.routes})
    by_entry = {e: [k for k, r in enumerate(m.routes) if r.entry_id == e] for e in entries}
    route, s = [], []
    for k in range(n):
        e = entries[k % len(entries)]
        r = int(rng.choice(by_entry[e]))
        first = min(idx.rz_stop[r][idx.rz_valid[r]], default=m.routes[r].length / 2)
        route.append(r)
        s.append(max(first - 10.0 - spacing * (k // len(entries)), 2.5))
    route = np.array(route)
    is_cav = rng.uniform(size=n) < 0.6
    cand = np.zeros((n, len(m.routes)), dtype=bool)
    cand[np.arange(n), route] = True
    for k in np.nonzero(~is_cav)[0]:
        cand[k, by_entry[m.routes[route[k]].entry_id]] = True
    return make_state(route, s, np.full(n, 8.0), len(m.routes), is_cav=is_cav, candidate_routes=cand)


def random_sets(idx: SceneIndex, st: SceneState, b: int, rng: np.random.Generator) -> np.ndarray:
    conf = build_interactions(idx, st).conflicting & st.is_cav[:, None] & st.is_cav[None, :]
    out = np.zeros((b, st.n, st.n), dtype=bool)
    for k in range(1, b):
        rank = rng.permutation(st.n)
        take = np.triu(conf & (rng.uniform(size=conf.shape) < 0.3), 1)
        take = take | take.T
        out[k] = take & (rank[:, None] < rank[None, :])
    return out


NUMPY_MAX = 400  # B * N up to which the numpy engine is timed too (median of at most 3)


def drivers(rng: np.random.Generator) -> dict[str, Driver]:
    return {
        "idm": Driver(IDM(), RuleGapAcceptance()),
        "mlp": Driver(MLPAcc(MLP.random(len(ACC_FEATURE_NAMES), 1, rng)), MLPGap(MLP.random(len(GAP_FEATURE_NAMES), 1, rng))),
    }


def _time(idx: SceneIndex, st: SceneState, sets: np.ndarray, d: Driver, engine: str, repeats: int) -> list[float]:
    predict(idx, st, sets, d, engine=engine)  # warm-up (and, once per process, numba's compile or cache load)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        predict(idx, st, sets, d, horizon=12.0, dt=0.2, engine=engine)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def floor_ms(name: str, d: Driver, rows: int, repeats: int, rng: np.random.Generator) -> float:
    """Median ms of the driver's formulas alone over `rows` rows in one batched call (see module doc)."""
    if name == "idm":
        p = d.acc.params
        v, v0, gap, vl = (rng.uniform(lo, hi, rows) for lo, hi in ((0, 14), (8, 14), (1, 80), (0, 14)))

        def run() -> None:
            idm_acceleration(v, v0, gap, vl, p.a, p.b, p.T, p.s0, p.b_max)
    else:
        x_acc = rng.normal(size=(rows, len(ACC_FEATURE_NAMES))).astype(np.float32)
        x_gap = rng.normal(size=(rows, len(GAP_FEATURE_NAMES))).astype(np.float32)

        def run() -> None:
            d.acc.net(x_acc)
            d.gap.net(x_gap)
    run()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def bench(repeats: int) -> dict:
    """Median ms per batch of the default engine ("auto"); the table also shows the numpy engine."""
    rng = np.random.default_rng(0)
    m = load_map()
    idx = build_scene_index(m)
    drv = drivers(rng)
    out: dict[str, dict[str, float]] = {k: {} for k in drv}
    floor: dict[str, dict[str, float]] = {k: {} for k in drv}
    ratio: dict[str, dict[str, float]] = {k: {} for k in drv}
    n_t = 60  # 12 s at 0.2 s
    print(f"map {m.name}: {len(m.routes)} routes, {len(m.conflict_zones)} zones; horizon 12 s, dt 0.2 s; median of {repeats}")
    print(f"{'model':5} {'B':>4} {'N':>4} {'auto ms':>10} {'min':>8} {'numpy ms':>10} {'min':>8} {'floor ms':>9} {'x floor':>8}")
    for name, d in drv.items():
        for b in (1, 10, 100):
            for n in (5, 10, 20, 40):
                st = queued_state(m, idx, n, rng)
                sets = random_sets(idx, st, b, rng)
                auto = _time(idx, st, sets, d, "auto", repeats)
                # the numpy reference of the step engine is dense (B, N, N, Z): small cases only
                ref = _time(idx, st, sets, d, "numpy", min(repeats, 3)) if b * n <= NUMPY_MAX else [float("nan")]
                med = statistics.median(auto)
                # the floor's inputs come from their own stream: the scenes stay those of earlier versions of
                # this bench, so an older tree's run of it times the same scenes
                fl = floor_ms(name, d, b * n * n_t, repeats, np.random.default_rng([b, n]))
                key = f"B{b}_N{n}"
                out[name][key] = round(med, 2)
                floor[name][key] = round(fl, 3)
                ratio[name][key] = round(med / max(fl, 1e-6), 1)
                print(f"{name:5} {b:4d} {n:4d} {med:10.2f} {min(auto):8.2f} {statistics.median(ref):10.2f} {min(ref):8.2f}"
                      f" {fl:9.3f} {ratio[name][key]:8.1f}", flush=True)
    return {"batch_ms": out, "floor_ms": floor, "ratio_to_floor": ratio}


def dt_error(n_scenes: int) -> dict:
    """dt = 0.2 s against dt = 0.05 s on the same scenes (IDM + rule gap acceptance)."""
    rng = np.random.default_rng(1)
    d = Driver(IDM(), RuleGapAcceptance())
    pos_err, pos_max, t_err, same_order, n_pairs = [], 0.0, [], 0, 0
    for name in ("main-road", "t-junction", "roundabout-4"):
        m = load_map(name)
        idx = build_scene_index(m)
        for _ in range(n_scenes):
            st = queued_state(m, idx, int(rng.integers(4, 13)), rng, spacing=float(rng.uniform(9.0, 20.0)))
            sets = random_sets(idx, st, 4, rng)
            a = predict(idx, st, sets, d, dt=0.2)
            f = predict(idx, st, sets, d, dt=0.05)
            x_a, y_a, _ = idx.pose_xyh(a.route[None, :, None], a.s)
            x_f, y_f, _ = idx.pose_xyh(f.route[None, :, None], f.s[..., ::4])
            e = np.hypot(x_a - x_f, y_a - y_f)
            pos_err.append(e)
            pos_max = max(pos_max, float(e.max()))
            both = a.zone_entered & f.zone_entered
            t_err.append(np.abs(a.zone_entry_t[both] - f.zone_entry_t[both]))
            conf = build_interactions(idx, st).conflicting
            same_order += int(np.sum((a.order == f.order) & conf[None]))
            n_pairs += int(np.sum(np.broadcast_to(conf[None], a.order.shape)))
    e = np.concatenate([x.ravel() for x in pos_err])
    per_t = np.concatenate([x.transpose(2, 0, 1).reshape(x.shape[2], -1) for x in pos_err], axis=1)  # (T+1, trajectories)
    final = per_t[-1]
    te = np.concatenate(t_err)
    return {
        "dt_error_vs_0.05s": {
            "position_rmse_m": round(float(np.sqrt(np.mean(e**2))), 3),
            "position_rmse_at_4s_8s_12s_m": [round(float(np.sqrt(np.mean(per_t[k] ** 2))), 3) for k in (20, 40, 60)],
            "position_median_at_12s_m": round(float(np.median(final)), 3),
            "position_p95_at_12s_m": round(float(np.percentile(final, 95)), 3),
            "trajectories_within_1m_at_12s": round(float(np.mean(final < 1.0)), 4),
            "position_max_m": round(pos_max, 3),
            "zone_entry_time_mae_s": round(float(te.mean()), 3),
            "zone_entry_time_median_s": round(float(np.median(te)), 3),
            "zone_entry_time_max_s": round(float(te.max()), 3),
            "crossing_order_agreement": round(same_order / max(n_pairs, 1), 4),
            "scenes": 3 * n_scenes,
            "candidates_per_scene": 4,
        }
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--dt-error", action="store_true", help="measure the dt = 0.2 s error against dt = 0.05 s")
    ap.add_argument("--scenes", type=int, default=20, help="scenes per map for --dt-error")
    args = ap.parse_args()
    if args.dt_error:
        print(json.dumps(dt_error(args.scenes)))
        return
    print(json.dumps(bench(args.repeats)))


if __name__ == "__main__":
    main()
