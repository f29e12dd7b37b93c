"""How congested `none` is, and what the planners gain, as a function of the vehicles in the scene.

    .venv/bin/python bench/demand.py [--counts 4,5,6,8,10] [--seeds 100-107] [--share 0.4] [--jobs 2]

The paper preset's 12 maps, on seeds OUTSIDE the preset's (its seeds are 0..n; default 100-107), 60 s,
every planner of the preset, at one CAV share. Per count: `none`'s waiting time [s], stopped share and
throughput [veh/h] (means over the scenarios), and each planner's waiting time as a ratio to `none` with
its paired bootstrap 95 % CI (`coopcli.report.tables.bootstrap_ratio`, the report's own), and per map
`none`'s waiting at each count. The paper's `none` at 40 % CAVs: 4.58 s, 26.4 % stopped, 1180 veh/h.

Prints a table per count, the per-map table, then as the LAST line one JSON object
{"demand": {COUNT: {"none_wait_s", "none_stopped", "none_throughput_per_h", "ratio": {PLANNER: [r, lo, hi]}}},
 "none_wait_by_map": {MAP: {COUNT: s}}}.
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

from coopcli import shipped  # noqa: E402
from coopcli.experiments.preset import PAPER_MAPS, PAPER_PLANNERS  # noqa: E402
from coopcli.map.scenario_io import load_scenario  # noqa: E402
from coopcli.metrics.run_metrics import run_metrics  # noqa: E402
from coopcli.report.tables import bootstrap_ratio  # noqa: E402
from coopcli.simulation.config import SimConfig  # noqa: E402
from coopcli.simulation.simulate import simulate_run  # noqa: E402

MAPS = tuple(m for group in PAPER_MAPS.values() for m in group)


def one_run(map_rel: str, planner: str, share: float, seed: int, n: int, duration: float) -> tuple:
    sc = load_scenario(shipped.maps_dir() / map_rel)
    r = run_metrics(simulate_run(sc, planner, share, seed, SimConfig(duration=duration, n_vehicles=n)), sc)
    return map_rel, planner, seed, n, r.wait_time_s, r.stopped_share, r.throughput_per_h


def seed_range(text: str) -> list[int]:
    """Seeds 'A-B' (both included) or 'A' (argparse type: a malformed one is a usage error)."""
    lo, _, hi = text.partition("-")
    try:
        seeds = list(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must be A or A-B with integers, got {text!r}") from None
    if not seeds:
        raise argparse.ArgumentTypeError(f"empty seed range {text!r}")
    return seeds


def vehicle_counts(text: str) -> list[int]:
    """Vehicle counts 'A,B,C', each >= 1 (argparse type)."""
    try:
        counts = [int(c) for c in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"counts must be integers A,B,C, got {text!r}") from None
    if any(c < 1 for c in counts):
        raise argparse.ArgumentTypeError(f"counts must be >= 1, got {text!r}")
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=vehicle_counts, default="4,5,6,8,10")
    ap.add_argument("--seeds", type=seed_range, default="100-107")
    ap.add_argument("--share", type=float, default=0.4)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    if not (0.0 <= a.share <= 1.0 and a.duration > 0 and a.jobs != 0):
        ap.error("--share must be in [0, 1], --duration > 0 and --jobs non-zero")
    from joblib import Parallel, delayed
    from rich.progress import track

    counts, seeds = a.counts, a.seeds
    jobs = [(m, p, a.share, s, n, a.duration) for n in counts for m in MAPS for s in seeds for p in PAPER_PLANNERS]
    rows = list(track(Parallel(n_jobs=a.jobs, return_as="generator")(delayed(one_run)(*j) for j in jobs),
                      total=len(jobs), description="runs", transient=True))
    import pandas as pd

    d = pd.DataFrame(rows, columns=["map", "planner", "seed", "n", "wait", "stopped", "throughput"])
    out: dict = {}
    for n in counts:
        dn = d[d.n == n]
        wide = dn.pivot_table(index=["map", "seed"], columns="planner", values="wait")
        base = dn[dn.planner == "none"]
        out[n] = {"none_wait_s": round(float(base.wait.mean()), 3), "none_stopped": round(float(base.stopped.mean()), 3),
                  "none_throughput_per_h": round(float(base.throughput.mean()), 1), "ratio": {}}
        print(f"\n{n} vehicles, {len(wide)} scenarios, {a.share:.0%} CAVs: none waits {out[n]['none_wait_s']:.2f} s, "
              f"{out[n]['none_stopped']:.1%} stopped, {out[n]['none_throughput_per_h']:.0f} veh/h")
        for p in PAPER_PLANNERS[1:]:
            r, lo, hi = bootstrap_ratio(wide["none"].to_numpy(), wide[p].to_numpy())
            out[n]["ratio"][p] = [round(r, 3), round(lo, 3), round(hi, 3)]
            print(f"  {p:5s} waiting / none {r:5.2f} [{lo:.2f}, {hi:.2f}]")
    by_map = d[d.planner == "none"].pivot_table(index="map", columns="n", values="wait").round(2)
    print("\nnone's waiting [s] per map and count\n" + by_map.to_string())
    print(json.dumps({"demand": {str(n): v for n, v in out.items()},
                      "none_wait_by_map": {m: {str(n): float(by_map.loc[m, n]) for n in counts} for m in by_map.index}}))


if __name__ == "__main__":
    main()
