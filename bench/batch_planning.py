"""Planning in batched runs: each run's planner cycles alone, or side by side with their predictions joined.

    .venv/bin/python bench/batch_planning.py [--map maps/real/opendd/rdb3.json] [--runs 8] [--duration 60]

`simulate_runs` steps `--runs` runs of one map together (issue 19 item 1). Its planners that predict
either plan run by run (`joined=False`) or side by side, the asks of one set each of a round rolled out
together (`planning.together`; the plans are the same, tests/planning/test_together.py). For each batch
(fifo, heur, opt, and a mix of the three; 10 vehicles; seeds 0, 1, 2 x CAV shares 0.3 / 0.6 / 1.0 x
the batch's planners in that order, the first `--runs`) the CPU time of the whole batched simulation on ONE core (re-executed
under `taskset -c 0` when taskset exists), best of `--reps`, both ways alternating. A 2 s batch warms up
the kernels first.

Prints a table and, as the LAST line, one JSON object
`{"batch_cpu_s": {BATCH: {"alone": s, "joined": s}}, "joined_speedup": {BATCH: x}}` (x = alone / joined).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from pinning import pin  # noqa: E402

BATCHES = {"fifo": ("fifo",), "heur": ("heur",), "opt": ("opt",), "mix": ("fifo", "heur", "opt")}


def specs_of(planners: tuple[str, ...], runs: int) -> list:
    from coopcli.simulation.simulate import RunSpec

    every = [RunSpec(p, share, seed) for seed in (0, 1, 2) for share in (0.3, 0.6, 1.0) for p in planners]
    return every[:runs]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", type=Path, default=REPO / "maps" / "real" / "opendd" / "rdb3.json")
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--reps", type=int, default=2)
    args = ap.parse_args()
    if args.runs < 2 or args.reps < 1 or not args.duration > 0:
        ap.error("--runs must be at least 2, --reps at least 1, --duration > 0")
    note = pin("0")
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import simulate_runs

    scenario = load_scenario(args.map)
    cfg = SimConfig(duration=args.duration, n_vehicles=10)
    out: dict[str, dict[str, float]] = {}
    for name, planners in BATCHES.items():
        specs = specs_of(planners, args.runs)
        simulate_runs(scenario, specs, SimConfig(duration=2.0, n_vehicles=10))  # warm-up
        best = {"alone": float("inf"), "joined": float("inf")}
        for _ in range(args.reps):
            for mode in ("alone", "joined"):
                t0 = time.process_time()
                simulate_runs(scenario, specs, cfg, joined=mode == "joined")
                best[mode] = min(best[mode], time.process_time() - t0)
        out[name] = best
    print(f"map {args.map.name}; {args.runs} runs of {args.duration:.0f} s per batch; CPU time, best of {args.reps}; {note}")
    print(f"{'batch':<8}{'planners':<18}{'alone [s]':>12}{'joined [s]':>12}{'speed-up':>10}")
    for name, best in out.items():
        print(f"{name:<8}{'+'.join(BATCHES[name]):<18}{best['alone']:>12.2f}{best['joined']:>12.2f}"
              f"{best['alone'] / best['joined']:>10.3f}")
    print(json.dumps({"batch_cpu_s": {k: {m: round(x, 3) for m, x in v.items()} for k, v in out.items()},
                      "joined_speedup": {k: round(v["alone"] / v["joined"], 3) for k, v in out.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
