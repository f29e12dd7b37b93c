"""Simulation speed: the real-time factor per planner, and the throughput of a small sweep.

    .venv/bin/python bench/simulate.py [--map maps/t-junction.json] [--duration 60] [--sweep-seeds 4]

1. Real-time factor (simulated seconds per wall-clock second) of one 60 s run with 10 vehicles
   (40 % CAVs, seed 0) per planner (none, nc, fifo), on ONE core: the script re-executes itself
   under `taskset -c 0` when taskset exists (BLAS/OpenMP pools at 1 thread); without it, it runs
   unpinned and says so. Each planner runs once as a warm-up on a 5 s run first.
   The same per run when `--batch` runs (seeds) of each planner are stepped together (`simulate_runs`).
2. Runs per minute of a small sweep (the map x none/nc/fifo x 2 CAV shares x N seeds, 10 s runs)
   through `run_sweep` with 2 loky workers, pinned to cores 0-1 by a child `taskset -c 0,1`.

3. The same real-time factor of the SUMO co-simulation (`coopcli.simulation.sumo`, HDVs by SUMO
   through libsumo in the same process) beside the native one; null when SUMO is not installed.
4. The anchor: SUMO alone (`coopcli.simulation.sumo.alone`) drives every vehicle of the same scene
   and traffic (same seed) through libsumo, no coop in the loop, on the same core in the same run;
   its real-time factor counts the steps only (the SUMO start, ~20 ms, is left out). Each planner's
   native factor divided by it is `ratio_to_sumo` (1.0: as fast as SUMO per run-step).

Prints a table and, as the LAST line, one JSON object
`{"realtime_factor": {PLANNER: x, ...}, "realtime_factor_sumo": {PLANNER: x, ...} | null,
"sumo_alone": x | null, "ratio_to_sumo": {PLANNER: x, ...} | null, "realtime_factor_batched": {PLANNER: x, ...},
"ratio_to_sumo_batched": {PLANNER: x, ...} | null, "sweep_runs_per_min": x}`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from pinning import PINNED, pin  # noqa: E402
PLANNERS = ("none", "nc", "fifo")


def realtime_factors(map_path: Path, duration: float) -> dict[str, float]:
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import simulate_run

    scenario = load_scenario(map_path)
    out = {}
    for p in PLANNERS:
        simulate_run(scenario, p, 0.4, 0, SimConfig(duration=5.0, n_vehicles=10))  # warm-up
        t0 = time.perf_counter()
        simulate_run(scenario, p, 0.4, 0, SimConfig(duration=duration, n_vehicles=10))
        out[p] = duration / (time.perf_counter() - t0)
    return out


def realtime_factors_batched(map_path: Path, duration: float, runs: int) -> dict[str, float]:
    """Real-time factor PER RUN of `runs` runs (seeds 0..runs-1, 40 % CAVs, 10 vehicles) per planner
    stepped together (`simulate_runs`, issue 19 item 1): runs x duration / wall time."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.simulate import RunSpec, simulate_runs

    scenario = load_scenario(map_path)
    out = {}
    for p in PLANNERS:
        specs = [RunSpec(p, 0.4, seed) for seed in range(runs)]
        simulate_runs(scenario, specs[:2], SimConfig(duration=5.0, n_vehicles=10))  # warm-up
        t0 = time.perf_counter()
        simulate_runs(scenario, specs, SimConfig(duration=duration, n_vehicles=10))
        out[p] = runs * duration / (time.perf_counter() - t0)
    return out


def realtime_factors_sumo(map_path: Path, duration: float) -> dict[str, float] | None:
    """As `realtime_factors` with the SUMO co-simulation (the net is converted in the warm-up); None
    when SUMO is missing."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.sumo import simulate_run_sumo, sumo_available

    if not sumo_available():
        return None
    scenario = load_scenario(map_path)
    out = {}
    for p in PLANNERS:
        simulate_run_sumo(scenario, p, 0.4, 0, SimConfig(duration=5.0, n_vehicles=10), map_path=map_path)
        t0 = time.perf_counter()
        simulate_run_sumo(scenario, p, 0.4, 0, SimConfig(duration=duration, n_vehicles=10), map_path=map_path)
        out[p] = duration / (time.perf_counter() - t0)
    return out


def sumo_alone_factor(map_path: Path, duration: float) -> float | None:
    """Real-time factor of SUMO alone on the scene's traffic (seed 0, 10 vehicles; a 5 s warm-up run
    first); None when SUMO is missing."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.sumo import sumo_available

    if not sumo_available():
        return None
    from coopcli.simulation.sumo.alone import run_sumo_alone

    scenario = load_scenario(map_path)
    run_sumo_alone(scenario, 0, SimConfig(duration=5.0, n_vehicles=10), map_path=map_path)
    return run_sumo_alone(scenario, 0, SimConfig(duration=duration, n_vehicles=10), map_path=map_path).realtime_factor


def sweep_rate(map_path: Path, seeds: int) -> tuple[float, int, float]:
    """(runs per minute, runs, seconds) of a small sweep with 2 workers."""
    from coopcli.experiments import SweepSpec, run_sweep

    spec = SweepSpec(maps=(str(map_path),), planners=PLANNERS, cav_shares=(0.4, 1.0), seeds=tuple(range(seeds)),
                     duration=10.0)
    with tempfile.TemporaryDirectory() as d:
        s = run_sweep(spec, Path(d) / "bench.sqlite", jobs=2, progress=False)
    if s.error:
        raise SystemExit(f"{s.error} sweep run(s) failed")
    return s.ran / s.elapsed_s * 60.0, s.ran, s.elapsed_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--map", type=Path, default=REPO / "maps" / "t-junction.json")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--sweep-seeds", type=int, default=4)
    ap.add_argument("--batch", type=int, default=16, help="runs stepped together for the batched factor (default 16)")
    ap.add_argument("--sweep-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.sweep_child:  # the 2-core part, run as a child pinned to 2 cores
        rate, n, secs = sweep_rate(args.map, args.sweep_seeds)
        print(json.dumps({"rate": rate, "runs": n, "seconds": secs}))
        return 0
    note = pin("0")
    if args.batch < 1:
        ap.error("--batch must be at least 1")
    rtf = realtime_factors(args.map, args.duration)
    rtf_batch = realtime_factors_batched(args.map, args.duration, args.batch)
    rtf_sumo = realtime_factors_sumo(args.map, args.duration)
    alone = sumo_alone_factor(args.map, args.duration)
    ratio = {p: x / alone for p, x in rtf.items()} if alone else None
    ratio_batch = {p: x / alone for p, x in rtf_batch.items()} if alone else None
    cmd = [sys.executable, str(Path(__file__).resolve()), "--sweep-child", "--map", str(args.map),
           "--sweep-seeds", str(args.sweep_seeds)]
    taskset = shutil.which("taskset")
    two = (os.cpu_count() or 1) >= 2
    if taskset and two:
        cmd = [taskset, "-c", "0,1", *cmd]
    env = {k: v for k, v in os.environ.items() if k != PINNED}
    child = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if child.returncode != 0:
        print(child.stderr, file=sys.stderr)
        return 1
    sweep = json.loads(child.stdout.strip().splitlines()[-1])
    print(f"map {args.map.name}; real-time runs {note}")
    print(f"{'planner':<10}{'run [s]':>10}{'real-time factor':>20}{'SUMO co-sim':>14}{'ratio to SUMO alone':>22}"
          f"{f'batched x{args.batch}, per run':>24}{'batched / SUMO alone':>22}")
    for p, x in rtf.items():
        xs = f"{rtf_sumo[p]:>14.1f}" if rtf_sumo else f"{'not installed':>14}"
        rs = f"{ratio[p]:>22.3f}" if ratio else f"{'-':>22}"
        rb = f"{ratio_batch[p]:>22.3f}" if ratio_batch else f"{'-':>22}"
        print(f"{p:<10}{args.duration:>10.0f}{x:>20.1f}{xs}{rs}{rtf_batch[p]:>24.1f}{rb}")
    if alone:
        print(f"SUMO alone (every vehicle by SUMO through libsumo, no coop; steps only): {alone:.1f} x real time")
    else:
        print("SUMO alone: not installed")
    pinned2 = "cores 0-1" if taskset and two else "unpinned"
    print(f"sweep: {sweep['runs']} runs of 10 s with 2 workers ({pinned2}) in {sweep['seconds']:.1f} s "
          f"= {sweep['rate']:.1f} runs/min")
    print(json.dumps({"realtime_factor": {p: round(x, 2) for p, x in rtf.items()},
                      "realtime_factor_sumo": {p: round(x, 2) for p, x in rtf_sumo.items()} if rtf_sumo else None,
                      "sumo_alone": round(alone, 2) if alone else None,
                      "ratio_to_sumo": {p: round(x, 4) for p, x in ratio.items()} if ratio else None,
                      "realtime_factor_batched": {p: round(x, 2) for p, x in rtf_batch.items()},
                      "ratio_to_sumo_batched": {p: round(x, 4) for p, x in ratio_batch.items()} if ratio_batch else None,
                      "sweep_runs_per_min": round(sweep["rate"], 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
