"""What OPT's cycles can choose from at a CAV share: the diagnosis of "at 40 % CAVs no planner helps".

    .venv/bin/python bench/opt_cycles.py [--shares 0.4,1] [--every 2] [--duration 60]

Runs OPT on the paper preset's scenarios at scale 0.1 (every `--every`-th of them) and records every
planner cycle: the conflicting vehicle pairs in the scene (all, and those of two CAVs, the only pairs a
priority set can order), whether the chosen set holds a pair, and the predicted cost of the
candidates: the chosen one against P*_{k-1} (candidate 0, the maneuver in force) and against the
empty set. The prediction of a CAV is exact (bench/consistency.py), so a predicted gain is what OPT
can get from its CAVs in that cycle; HDVs obey the map's rule whatever the set says.

Prints a table per share and, as the LAST line, one JSON object
{"opt_cycles": {SHARE: {"cycles", "conflict_pairs", "cav_pairs", "cycles_with_cav_pair", "cycles_choosing_pairs",
"gain_vs_previous_s", "gain_vs_empty_s", "gain_vs_empty_pct", "gain_vs_empty_mean_s"}}} (pairs: means over
cycles; gains: over the cycles that predicted, the predicted cost of the reference minus the cheapest
feasible candidate's, median, and the mean for the empty set).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from coopcli.experiments.preset import paper_scenarios  # noqa: E402
from coopcli.map.scenario_io import load_scenario  # noqa: E402
from coopcli.planning import opt as opt_mod  # noqa: E402
from coopcli.scene.interactions import build_interactions  # noqa: E402
from coopcli.simulation.config import SimConfig  # noqa: E402
from coopcli.simulation.simulate import simulate_run  # noqa: E402


class _Recorder:
    """Wraps OPT's `conflicting_cavs`, `OptPlanner.candidates` and `plan_cost` to log each cycle."""

    def __init__(self) -> None:
        self.rows: list[dict] = []
        self._saved = (opt_mod.conflicting_cavs, opt_mod.OptPlanner.candidates, opt_mod.plan_cost)

    def __enter__(self):
        conflicting0, candidates0, cost0 = self._saved
        now: dict = {}

        def conflicting(idx, st):
            conf = conflicting0(idx, st)
            every = build_interactions(idx, st).conflicting & st.valid[:, None] & st.valid[None, :]
            now.update(pairs=int(np.triu(every | every.T, 1).sum()), cav_pairs=int(np.triu(conf | conf.T, 1).sum()))
            if not conf.any():
                self.rows.append(dict(now))
            return conf

        def candidates(planner, problem, conf, committed):
            c = candidates0(planner, problem, conf, committed)
            now.update(empty_at=c.empty_at)
            return c

        def cost(pred, problem, cfg, prev_order):
            c = cost0(pred, problem, cfg, prev_order)
            self.rows.append(dict(now, cost=np.where(pred.feasible, c, np.inf)))
            return c

        opt_mod.conflicting_cavs, opt_mod.OptPlanner.candidates, opt_mod.plan_cost = conflicting, candidates, cost
        return self

    def __exit__(self, *exc) -> None:
        opt_mod.conflicting_cavs, opt_mod.OptPlanner.candidates, opt_mod.plan_cost = self._saved


def _median(x: list[float]) -> float:
    return float(np.median(x)) if x else float("nan")


def one_share(scenarios: list[tuple[str, int]], share: float, duration: float) -> dict:
    rows: list[dict] = []
    chosen: list[bool] = []
    for path, seed in scenarios:
        m = load_scenario(Path(path))
        log: list[dict] = []
        with _Recorder() as rec:
            simulate_run(m, "opt", share, seed, SimConfig(duration=duration), on_cycle=log.append)
        rows += rec.rows
        chosen += [bool(r.get("priority")) for r in log]
    g_prev, g_empty, g_pct = [], [], []
    for r in rows:
        c = r.get("cost")
        if c is None or not np.isfinite(c).any():
            continue
        best = float(np.min(c))
        if np.isfinite(c[0]):
            g_prev.append(float(c[0]) - best)
        e = r.get("empty_at")
        if e is not None and e < len(c) and np.isfinite(c[e]):
            g_empty.append(float(c[e]) - best)
            g_pct.append(100.0 * (float(c[e]) - best) / max(float(c[e]), 1e-9))
    n = max(len(rows), 1)
    return {
        "cycles": len(rows),
        "conflict_pairs": round(float(np.mean([r["pairs"] for r in rows])), 2) if rows else float("nan"),
        "cav_pairs": round(float(np.mean([r["cav_pairs"] for r in rows])), 2) if rows else float("nan"),
        "cycles_with_cav_pair": round(sum(r["cav_pairs"] > 0 for r in rows) / n, 3),
        "cycles_choosing_pairs": round(float(np.mean(chosen)), 3) if chosen else float("nan"),
        "gain_vs_previous_s": round(_median(g_prev), 3),
        "gain_vs_empty_s": round(_median(g_empty), 3),
        "gain_vs_empty_pct": round(_median(g_pct), 2),
        "gain_vs_empty_mean_s": round(float(np.mean(g_empty)), 3) if g_empty else float("nan"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shares", default="0.4,1")
    ap.add_argument("--every", type=int, default=2, help="take every k-th scenario of the preset at scale 0.1")
    ap.add_argument("--duration", type=float, default=60.0)
    args = ap.parse_args()
    scen = [s for g in paper_scenarios(0.1).values() for s in g][:: args.every]
    res = {}
    cols = ("cycles", "conflict_pairs", "cav_pairs", "cycles_with_cav_pair", "cycles_choosing_pairs",
            "gain_vs_previous_s", "gain_vs_empty_s", "gain_vs_empty_pct", "gain_vs_empty_mean_s")
    print(f"{len(scen)} scenarios of the paper preset (scale 0.1, every {args.every}), {args.duration:g} s, planner opt")
    print(f"{'share':>6} " + " ".join(f"{c:>22}" for c in cols))
    for share in (float(x) for x in args.shares.split(",")):
        r = res[f"{share:g}"] = one_share(scen, share, args.duration)
        print(f"{share:6.2f} " + " ".join(f"{r[c]:>22}" for c in cols), flush=True)
    print(json.dumps({"opt_cycles": res}))


if __name__ == "__main__":
    main()
