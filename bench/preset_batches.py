"""CPU time of preset-shaped batches: 16 runs of one map stepped together, as `coop simulate --preset paper` runs them.

    .venv/bin/python bench/preset_batches.py [--batch MAP:PLANNERS ...] [--runs 16] [--reps 2] [--core 0]

The paper preset's worker steps `--batch` (16) consecutive runs of one map together; consecutive runs
are the planners of a share, share after share (0.0, 0.1, ... 1.0), seed 0 here. A batch MAP:PLANNERS
takes those runs for the named planners only (default: none,nc and fifo,heur and opt on bendplatz and
the roundabout rdb3): none,nc measures the loop itself (stepping, events, records, reinsertion, the
cycles' bookkeeping), the others add their planners. CPU time of `simulate_runs` (60 s, 10 vehicles),
best of `--reps` after a 2 s warm-up, pinned to one core (`--core`, taskset when it exists).

Prints a table and, as the LAST line, one JSON object `{"batch_cpu_s": {"MAP PLANNERS": s}}`.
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

DEFAULT = ("real/ind/bendplatz.json:none,nc", "real/opendd/rdb3.json:none,nc", "real/ind/bendplatz.json:fifo,heur",
           "real/opendd/rdb3.json:fifo,heur", "real/ind/bendplatz.json:opt", "real/opendd/rdb3.json:opt")
SHARES = tuple(round(0.1 * i, 1) for i in range(11))


def parse(arg: str) -> tuple[Path, tuple[str, ...]]:
    path, _, planners = arg.rpartition(":")
    if not path or not planners:
        raise ValueError(f"--batch must be MAP:PLANNER[,PLANNER...], got {arg!r}")
    p = Path(path)
    return (p if p.is_file() else REPO / "maps" / p), tuple(planners.split(","))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", action="append", help="MAP:PLANNERS (repeatable; MAP relative to maps/ or a path)")
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--core", default="0")
    args = ap.parse_args()
    if args.runs < 1 or args.reps < 1 or not args.duration > 0:
        ap.error("--runs and --reps must be at least 1, --duration > 0")
    try:
        batches = [parse(b) for b in (args.batch or DEFAULT)]
    except ValueError as e:
        ap.error(str(e))
    for path, _ in batches:
        if not path.is_file():
            ap.error(f"no map file {path}")
    from coopcli.experiments.runner import check_planners

    try:
        check_planners(tuple(p for _, planners in batches for p in planners))
    except Exception as e:  # noqa: BLE001 - one line for an unknown planner
        ap.error(str(e))
    note = pin(args.core)
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import RunSpec, simulate_runs

    out: dict[str, float] = {}
    for path, planners in batches:
        try:
            scenario = load_scenario(path)
        except Exception as e:  # noqa: BLE001 - one line for a map that does not load
            ap.error(f"cannot read map {path}: {e}")
        specs = [RunSpec(p, share, 0) for share in SHARES for p in planners][: args.runs]
        simulate_runs(scenario, specs[:2], SimConfig(duration=2.0, n_vehicles=10))  # warm-up
        best = float("inf")
        for _ in range(args.reps):
            t0 = time.process_time()
            simulate_runs(scenario, specs, SimConfig(duration=args.duration, n_vehicles=10))
            best = min(best, time.process_time() - t0)
        out[f"{path.stem} {','.join(planners)}"] = best
    print(f"{args.runs} runs of {args.duration:.0f} s per batch (the preset's order: planners of a share, shares 0-1); "
          f"CPU time, best of {args.reps}; {note}")
    print(f"{'batch':<28}{'CPU [s]':>10}{'per run [s]':>13}")
    for name, s in out.items():
        print(f"{name:<28}{s:>10.3f}{s / args.runs:>13.4f}")
    print(json.dumps({"batch_cpu_s": {k: round(v, 3) for k, v in out.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
