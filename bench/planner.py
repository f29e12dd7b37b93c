"""Planner cycle time: median, p99 and max per cycle of opt, heur and fifo at 5, 10, 20, 40 vehicles.

    .venv/bin/python bench/planner.py [--maps main-road,roundabout-4] [--seconds 12] [--cav-share 1.0]
                                      [--sizes 5,10,20,40] [--planners opt,heur,fifo]
                                      [--models models] [--budget K|auto]

Scenes: for every map and vehicle count, one FIFO-driven simulated run (`simulate_run`, seed 0,
`--cav-share` CAVs, default 100 %: the most CAV pairs, the hardest case) recorded every planner
cycle (0.2 s) for `--seconds`; where the simulator cannot place that many vehicles (40 on the
shipped maps), as many independent scenes of vehicles queued on every entry. Each planner then plans every recorded scene in order, its own
previous plan fed back as `previous` (so OPT searches around its own P*_{k-1}, as in a run).
Prediction model: the planner default (IDM + rule gap acceptance), or with `--models DIR` the learned
MLP_acc + MLP_gap (as `coop simulate --models`). A warm-up cycle per planner
is not counted (numba's compile / cache load). Runs on ONE core: the script re-executes itself
under `taskset -c 0` (BLAS/OpenMP pools at 1 thread).

Calibration of OPT's deterministic anytime rule (`PlannerConfig.budget_predictions`): per planner
and size, the cycle cost per predicted set (median over cycles of run time / sets: candidate
generation and constraint extraction included) and the prediction count that fits the paper's
200 ms cycle at that cost, floor(200 ms / cost). With `--budget K` (or `auto`: that calibration, per
planner and size) the same cycles are planned again under the budget and the table shows those.

Prints a table and, as the LAST line, one JSON object
`{"cycle_ms": {PLANNER: {"N10": {"p50": ms, "p99": ms, "max": ms}, ...}, ...},
  "over_200ms": {PLANNER: {"N10": cycles, ...}}, "budget_used": {PLANNER: {"N10": K or null}},
  "ms_per_prediction": {PLANNER: {"N10": ms, ...}}, "budget_predictions": {PLANNER: {"N10": k, ...}}}`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from pinning import pin  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
PLANNERS = ("opt", "heur", "fifo")
SIZES = (5, 10, 20, 40)
CYCLE_MS = 200.0  # [ms] the paper's planner cycle: the budget the prediction count is calibrated to




def scenes(map_name: str, n: int, seconds: float, cav_share: float):
    """(index, [(t, state)], source): a FIFO-driven run's scenes, or queued ones where the
    simulator cannot place n vehicles on the map."""
    from coopcli.experiments.urgency_data import run_states
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import scene_index, simulate_run

    m = load_scenario(REPO / "maps" / f"{map_name}.json")
    idx = scene_index(m)
    try:
        res = simulate_run(m, "fifo", cav_share, 0, SimConfig(duration=seconds, n_vehicles=n))
    except ValueError:  # too many vehicles for the spawn rules
        return idx, queued_scenes(m, idx, n, int(round(seconds / 0.2)), cav_share), "queued"
    return idx, [(float(res.t[k]), st) for k, st in run_states(res, idx, 2)], "simulated"


def queued_scenes(m, idx, n: int, count: int, cav_share: float):
    """count scenes of n vehicles queued on the entries in turn (random spacing 7-11 m, 4-10 m/s),
    0.2 s apart in time (independent scenes)."""
    import numpy as np

    from coopcli.scene.state import make_state

    rng = np.random.default_rng(0)
    entries = sorted({r.entry_id for r in m.routes})
    by_entry = {e: [k for k, r in enumerate(m.routes) if r.entry_id == e] for e in entries}
    out = []
    for c in range(count):
        route, s = [], []
        back = {e: 0.0 for e in entries}
        for k in range(n):
            e = entries[k % len(entries)]
            r = int(rng.choice(by_entry[e]))
            first = min(idx.rz_stop[r][idx.rz_valid[r]], default=m.routes[r].length / 2)
            route.append(r)
            s.append(max(first - 5.0 - back[e], 2.5))
            back[e] += rng.uniform(7.0, 11.0)
        route = np.array(route)
        is_cav = rng.permutation(n) < int(round(cav_share * n))
        cand = np.zeros((n, len(m.routes)), dtype=bool)
        cand[np.arange(n), route] = True
        for k in np.nonzero(~is_cav)[0]:
            cand[k, by_entry[m.routes[route[k]].entry_id]] = True
        out.append((0.2 * c, make_state(route, s, rng.uniform(4.0, 10.0, n), len(m.routes), is_cav=is_cav,
                                        candidate_routes=cand)))
    return out


def cycle_times(name: str, idx, states, driver, budget: int | None) -> tuple[list[float], list[int]]:
    """Run time [ms] and predicted candidate sets of every cycle (driver: the prediction model;
    budget: OPT's deterministic anytime rule, `PlannerConfig.budget_predictions`)."""

    from coopcli.planning.planners import make_planner
    from coopcli.planning.problem import PlannerConfig, PlanningProblem

    planner = make_planner(name, PlannerConfig(budget_predictions=budget))
    planner.plan(PlanningProblem(index=idx, state=states[0][1], t=-1.0, driver=driver))  # warm-up
    out, preds, previous = [], [], None
    for t, st in states:
        plan = planner.plan(PlanningProblem(index=idx, state=st, t=t, previous=previous, driver=driver))
        out.append(float(plan.run_ms))
        preds.append(int(plan.predictions))
        previous = plan
    return out, preds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--maps", default="main-road,roundabout-4")
    ap.add_argument("--seconds", type=float, default=12.0, help="recorded seconds per map and size")
    ap.add_argument("--cav-share", type=float, default=1.0)
    ap.add_argument("--sizes", default=",".join(str(s) for s in SIZES))
    ap.add_argument("--planners", default=",".join(PLANNERS), help="registered names, variants too (opt+complete)")
    ap.add_argument("--models", default=None, help="models folder (gap/, acc/): the learned prediction instead of "
                                                   "IDM + rule gap acceptance (as coop simulate --models)")
    ap.add_argument("--budget", default=None, help="OPT's deterministic anytime rule: K predictions per cycle, or "
                                                   "'auto': each planner's own calibration (sets/200ms) at each size")
    args = ap.parse_args()
    if args.budget not in (None, "auto") and not (args.budget.isdigit() and int(args.budget) >= 1):
        ap.error(f"--budget must be a count >= 1 or auto, got {args.budget!r}")
    note = pin("0")
    import numpy as np

    from coopcli.planning.problem import default_prediction_driver

    if args.models:
        from coopcli.experiments.runner import prediction_driver, prediction_models_setting

        try:
            driver = prediction_driver(prediction_models_setting(args.models))
        except Exception as e:  # a missing or wrong models folder: one usage line
            ap.error(f"--models {args.models}: {e}")
    else:
        driver = default_prediction_driver()

    sizes = [int(s) for s in args.sizes.split(",")]
    maps = [s.strip() for s in args.maps.split(",") if s.strip()]
    planners = [s.strip() for s in args.planners.split(",") if s.strip()]
    res: dict[str, dict[str, dict[str, float]]] = {p: {} for p in planners}
    per_pred: dict[str, dict[str, float]] = {p: {} for p in planners}
    budget: dict[str, dict[str, int]] = {p: {} for p in planners}
    over: dict[str, dict[str, int]] = {p: {} for p in planners}
    used: dict[str, dict[str, int | None]] = {p: {} for p in planners}
    print(f"planner cycle time [ms], {note}; maps {', '.join(maps)}, {args.seconds:g} s each, "
          f"{args.cav_share:.0%} CAVs; prediction {'learned (' + args.models + ')' if args.models else 'IDM + rule'}; "
          f"budget {args.budget or 'none'}")
    print(f"{'planner':12} {'N':>3} {'budget':>6} {'cycles':>6} {'p50':>8} {'p99':>8} {'max':>8} {'>200ms':>6} "
          f"{'sets/cycle':>10} {'max sets':>8} {'ms/set':>7} {'sets/200ms':>10}")
    for n in sizes:
        t0 = time.perf_counter()
        got = [scenes(m, n, args.seconds, args.cav_share) for m in maps]
        sets = [(idx, st) for idx, st, _ in got]
        print(f"N={n}: scenes " + ", ".join(f"{m} {src}" for m, (_, _, src) in zip(maps, got)))
        for p in planners:
            def measure(k_budget: int | None):
                runs = [cycle_times(p, idx, st, driver, k_budget) for idx, st in sets]
                return np.concatenate([r[0] for r in runs]), np.concatenate([r[1] for r in runs])

            ms, npred = measure(None)
            has = npred > 0
            cost = float(np.median(ms[has] / npred[has])) if has.any() else float("nan")
            k = int(CYCLE_MS // cost) if np.isfinite(cost) else 0
            per_pred[p][f"N{n}"], budget[p][f"N{n}"] = round(cost, 3), k
            kb = None if args.budget is None else (max(k, 1) if args.budget == "auto" else int(args.budget))
            if kb is not None:  # the same cycles again under the budget
                ms, npred = measure(kb)
            r = {"p50": round(float(np.median(ms)), 2), "p99": round(float(np.percentile(ms, 99)), 2),
                 "max": round(float(ms.max()), 2)}
            res[p][f"N{n}"], used[p][f"N{n}"] = r, kb
            over[p][f"N{n}"] = int(np.sum(ms > CYCLE_MS))
            print(f"{p:12} {n:>3} {kb if kb is not None else '-':>6} {len(ms):>6} {r['p50']:>8.2f} {r['p99']:>8.2f} "
                  f"{r['max']:>8.2f} {over[p][f'N{n}']:>6d} {npred.mean():>10.1f} {npred.max():>8d} {cost:>7.3f} {k:>10d}")
        print(f"  (N={n}: {time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    print(json.dumps({"cycle_ms": res, "over_200ms": over, "budget_used": used, "ms_per_prediction": per_pred,
                      "budget_predictions": budget}))


if __name__ == "__main__":
    main()
