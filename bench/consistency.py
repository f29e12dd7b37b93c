"""Does the planner predict what the vehicles do? Prediction of the chosen plan vs the simulation.

    .venv/bin/python bench/consistency.py [--seeds 2] [--maps 'maps/*.json'] [--hold 4]

For every shipped map and seed: simulate `--hold` seconds under the planner (a scene in progress),
take the plan the planner chose at that cycle, predict it over 12 s exactly as the planner did,
and simulate the same 12 s with that plan held (re-sent every cycle; a reinserted slot is dropped
from it). Compared per vehicle (while it is on the same trip in the simulation): the 2D position
error at 2 / 5 / 12 s (median, p95, max) and the crossing order per zone (agreement: the same
vehicles entering the zone within the horizon, in the same order, wherever two or more
enter in either). Settings:

* cav_only: 100 % CAVs, latency 0 (the CAV-exact target: max <= 0.05 m at 5 s, <= 0.5 m at 12 s,
  order agreement 100 %);
* cav_only_latency: 100 % CAVs, latency 0.1 s;
* mixed40: 40 % CAVs, latency 0 (CAV and HDV errors apart; HDVs are another model on purpose);
* cav_only_learned, mixed40_learned: the same with the learned prediction models (`--prediction-models`,
  default the shipped models/: MLP_acc + MLP_gap): the CAVs must stay exact, the MLPs drive only HDVs.

Also, per planner (fifo, heur, opt; cav_only scenes), the predicted time loss of the chosen set
against the realised time loss of the same vehicles over the same 12 s (bias = mean(predicted -
realised) [s], Pearson correlation over scenes).

Prints a table and, as the LAST line, one JSON object
{"consistency": {"cav_only": {"p95_m_5s", "max_m_12s", "order_agreement"}, "cav_only_latency": {...},
"mixed40": {"cav_p95_m_5s", "hdv_p95_m_5s"}, "cav_only_learned": {...}, "mixed40_learned": {...}, "cost_vs_realised": {PLANNER: {"bias_s", "corr"}}}}.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import glob  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopcli.map.scenario_io import load_scenario  # noqa: E402
from coopcli.planning.planners import make_planner, predict_plan  # noqa: E402
from coopcli.planning.held import HoldPlanner  # noqa: E402
from coopcli.prediction.cost import time_loss  # noqa: E402
from coopcli.simulation.config import SimConfig  # noqa: E402
from coopcli.simulation.simulate import planner_config, scene_index, simulate_run  # noqa: E402

HORIZON = 12.0  # [s]
AT = (2.0, 5.0, 12.0)  # [s] error sample times


def held_prediction(planner: HoldPlanner):
    """The planner's prediction of the set it chose at t_hold (same inputs as inside the planner)."""
    return predict_plan(planner.problem, planner.held.priority, planner.config)


def one_scene(m, planner_name: str, share: float, seed: int, latency: float, hold: float, driver=None) -> dict | None:
    # no new vehicles after the hold: the prediction cannot know them
    cfg = SimConfig(duration=hold + HORIZON, latency=latency, reinsert_until=hold)
    if driver is not None:  # the planner predicts with this driver model
        cfg = replace(cfg, prediction_driver=driver)
    hp = HoldPlanner(make_planner(planner_name, planner_config(cfg)), hold)
    run = simulate_run(m, hp, share, seed, cfg)
    pred = held_prediction(hp)
    idx = scene_index(m)
    st = hp.problem.state
    k0 = int(round(hold / cfg.dt))
    trip0 = run.trip[k0]
    out = {"err": {}, "cav": st.is_cav & st.valid, "orders": [], "loss": None}
    pdt = pred.t[1] - pred.t[0]
    for tau in AT:
        ks, kp = k0 + int(round(tau / cfg.dt)), int(round(tau / pdt))
        same = st.valid & (run.trip[ks] == trip0) & (trip0 >= 0)
        x, y, _ = idx.pose_xyh(pred.route, pred.s[0, :, kp])
        err = np.hypot(run.x[ks] - x, run.y[ks] - y)
        out["err"][tau] = np.where(same, err, np.nan)
    # crossing order per zone: the vehicles entering within the horizon, in order, in both
    t0, t1 = run.t[k0], run.t[k0] + HORIZON
    for z in range(idx.n_zones):
        sim_t = np.full(st.n, np.inf)
        for k in range(st.n):
            if trip0[k] < 0 or not st.valid[k]:
                continue
            rows = np.nonzero((run.pass_trip == trip0[k]) & (run.pass_zone == z))[0]
            for r in rows:
                te = run.pass_t_enter[r]
                if np.isfinite(te) and t0 < te <= t1:
                    sim_t[k] = te - t0
        pr_t = np.where(pred.zone_entry_t[0, :, z] > 0, pred.zone_entry_t[0, :, z], np.inf)
        either = (np.isfinite(sim_t) | np.isfinite(pr_t)) & st.valid
        if either.sum() < 2:
            continue  # an order needs two vehicles
        ids_s = np.nonzero(np.isfinite(sim_t) & st.valid)[0]
        ids_p = np.nonzero(np.isfinite(pr_t) & st.valid)[0]
        out["orders"].append(bool(np.array_equal(ids_s[np.argsort(sim_t[ids_s], kind="stable")],
                                                 ids_p[np.argsort(pr_t[ids_p], kind="stable")])))
    # predicted vs realised time loss of the same vehicles over the same samples
    n_t = int(round(HORIZON / pdt))
    step = int(round(pdt / cfg.dt))
    ks = k0 + np.arange(n_t + 1) * step
    same = (run.trip[ks] == trip0[None, :]) & st.valid[None, :]  # (T+1, N)
    vmax_sim = idx.grid_vmax[run.route[ks], np.clip(np.rint(run.s[ks] / idx.ds), 0, idx.grid_vmax.shape[1] - 1).astype(int)]
    w = pred.weights
    keep = same.all(axis=0)  # vehicles on the same trip through the whole horizon
    real = time_loss(run.v[ks].T[None], vmax_sim.T[None], w, pdt, keep)[0]
    predicted = time_loss(pred.v[:1], pred.v_max[:1], w, pdt, keep)[0]
    out["loss"] = (float(predicted), float(real))
    return out


def stats(errs: list[np.ndarray]) -> dict[str, float]:
    e = np.concatenate([x[np.isfinite(x)] for x in errs]) if errs else np.zeros(0)
    if not len(e):
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan"), "n": 0}
    return {"median": float(np.median(e)), "p95": float(np.percentile(e, 95)), "max": float(e.max()), "n": int(len(e))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--maps", default=str(ROOT / "maps" / "*.json"))
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--hold", type=float, default=4.0, help="[s] simulated before the plan is held")
    ap.add_argument("--planner", default="opt", help="planner whose plans give the error tables")
    ap.add_argument("--prediction-models", default=str(ROOT / "models"), help="folder with acc/ and gap/ (learned rows)")
    args = ap.parse_args()
    maps = [load_scenario(p) for p in sorted(glob.glob(args.maps))]
    from coopcli.models.model_files import load_model
    from coopcli.models.protocol import Driver

    pm = Path(args.prediction_models)
    learned = Driver(load_model(pm / "acc").model, load_model(pm / "gap").model)
    settings = {"cav_only": (1.0, 0.0, None), "cav_only_latency": (1.0, 0.1, None), "mixed40": (0.4, 0.0, None),
                "cav_only_learned": (1.0, 0.0, learned), "mixed40_learned": (0.4, 0.0, learned)}
    res: dict[str, dict] = {}
    losses: dict[str, list[tuple[float, float]]] = {}
    print(f"{len(maps)} maps x {args.seeds} seeds, hold at {args.hold} s, horizon {HORIZON} s")
    print(f"{'setting':18s} {'who':4s} {'t':>5s} {'median m':>9s} {'p95 m':>8s} {'max m':>8s} {'n':>5s}  order")
    for name, (share, lat, drv) in settings.items():
        planners = ("fifo", "heur", "opt") if name == "cav_only" else (args.planner,)
        errs = {"cav": {t: [] for t in AT}, "hdv": {t: [] for t in AT}}
        orders: list[bool] = []
        for pn in planners:
            for m in maps:
                for seed in range(args.seeds):
                    o = one_scene(m, pn, share, seed, lat, args.hold, drv)
                    if o is None:
                        continue
                    losses.setdefault(pn, []).append(o["loss"]) if name == "cav_only" else None
                    if pn != args.planner:
                        continue
                    orders += o["orders"]
                    for t in AT:
                        errs["cav"][t].append(o["err"][t][o["cav"]])
                        errs["hdv"][t].append(o["err"][t][~o["cav"]])
        agree = float(np.mean(orders)) if orders else float("nan")
        res[name] = {"errs": {w: {t: stats(errs[w][t]) for t in AT} for w in errs}, "order": agree,
                     "n_orders": len(orders)}
        for w in ("cav", "hdv"):
            for t in AT:
                s = res[name]["errs"][w][t]
                if s["n"]:
                    print(f"{name:18s} {w:4s} {t:5.1f} {s['median']:9.3f} {s['p95']:8.3f} {s['max']:8.3f} {s['n']:5d}"
                          + (f"  {agree:.3f} ({len(orders)} zone scenes)" if (w, t) == ("cav", 12.0) else ""))
    cost = {}
    print(f"{'planner':8s} {'scenes':>6s} {'bias s':>8s} {'corr':>6s}  (predicted - realised time loss, 12 s)")
    for pn, pairs in losses.items():
        a = np.array(pairs)
        bias = float(np.mean(a[:, 0] - a[:, 1]))
        corr = float(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) if len(a) > 2 and a[:, 1].std() > 0 else float("nan")
        cost[pn] = {"bias_s": round(bias, 3), "corr": round(corr, 3) if np.isfinite(corr) else None}
        print(f"{pn:8s} {len(a):6d} {bias:8.3f} {corr:6.3f}")

    def r(x: float) -> float | None:
        return round(x, 4) if np.isfinite(x) else None

    co, cl, mx, col, mxl = (res[k] for k in ("cav_only", "cav_only_latency", "mixed40", "cav_only_learned", "mixed40_learned"))
    print(json.dumps({"consistency": {
        "cav_only": {"p95_m_5s": r(co["errs"]["cav"][5.0]["p95"]), "max_m_12s": r(co["errs"]["cav"][12.0]["max"]),
                     "order_agreement": r(co["order"])},
        "cav_only_latency": {"p95_m_5s": r(cl["errs"]["cav"][5.0]["p95"]), "max_m_12s": r(cl["errs"]["cav"][12.0]["max"]),
                             "order_agreement": r(cl["order"])},
        "mixed40": {"cav_p95_m_5s": r(mx["errs"]["cav"][5.0]["p95"]), "hdv_p95_m_5s": r(mx["errs"]["hdv"][5.0]["p95"])},
        "cav_only_learned": {"p95_m_5s": r(col["errs"]["cav"][5.0]["p95"]), "max_m_12s": r(col["errs"]["cav"][12.0]["max"]),
                             "order_agreement": r(col["order"])},
        "mixed40_learned": {"cav_p95_m_5s": r(mxl["errs"]["cav"][5.0]["p95"]),
                            "hdv_p95_m_5s": r(mxl["errs"]["hdv"][5.0]["p95"])},
        "cost_vs_realised": cost}}))


if __name__ == "__main__":
    main()
