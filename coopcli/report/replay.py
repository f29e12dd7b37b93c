"""The run `coop render` animates: one saved by `coop simulate --save-tracks` or one run of a sweep.

`saved_run` reads DIR/<run id>.npz back (no simulation; the plan log, when given, adds the ranks).
`sweep_run` simulates the one run a `SweepSpec` selects exactly as `coop simulate` runs it: the same
run function (`simulate_with_options`), the same settings and so the same run id, so any run of a
sweep can be animated from the sweep's options or config file.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from coopcli.errors import UsageError
from coopcli.experiments.runner import check_sim_config, check_sumo_maps, simulate_with_options
from coopcli.experiments.spec import SweepSpec, expand
from coopcli.map.scenario import ScenarioMap
from coopcli.map.scenario_io import load_scenario
from coopcli.simulation.io import load_run, read_plan_log
from coopcli.simulation.run import SimRun

# What `coop render` runs when neither an option nor a config file says: one run, not a sweep's grid.
RENDER_DEFAULTS = {"planners": ("fifo",), "cav_shares": (0.5,), "seeds": (0,)}


@dataclass(frozen=True)
class RunToShow:
    """A run, the scene it ran on, its planner records (for the ranks) and its run id."""

    run: SimRun
    scenario: ScenarioMap
    plan_log: tuple[dict, ...]
    run_id: str | None


def saved_run(run_path: Path, map_path: Path, plan_log: Path | None = None) -> RunToShow:
    """A run saved by `--save-tracks` on the map `map_path` (checked against the run's map name and routes)."""
    run = load_run(run_path)
    scenario = load_scenario(map_path)
    made_on = run.meta.get("map")
    if made_on is not None and made_on != scenario.name:
        raise UsageError(f"the run was made on map '{made_on}', not '{scenario.name}'", path=str(map_path), where="--map")
    routes = run.route[run.trip >= 0]
    if len(routes) and int(routes.max()) >= len(scenario.routes):
        raise UsageError(f"the run uses route {int(routes.max())}, the map has {len(scenario.routes)}",
                         path=str(map_path), where="--map")
    records = tuple(read_plan_log(plan_log)) if plan_log is not None else ()
    if records and len(run.t) and not (run.t[0] - 1e-6 <= records[0]["t"] <= run.t[-1] + 1e-6):
        raise UsageError(f"the plan log starts at t = {records[0]['t']} s, outside the run", path=str(plan_log),
                         where="--plan-log")
    return RunToShow(run, scenario, records, Path(run_path).stem)


def render_spec(file_values: dict, **overrides) -> SweepSpec:
    """The spec of `coop render`: config-file values, then options (None: not given), then RENDER_DEFAULTS
    for planners, CAV shares and seeds neither gives (a config's lists stay, to be narrowed by options)."""
    values = {**{k: v for k, v in RENDER_DEFAULTS.items() if k not in file_values}, **file_values}
    return SweepSpec.from_sources(values, **overrides)


def sweep_run(spec: SweepSpec, run_id: str | None = None) -> RunToShow:
    """Simulate the one run of `spec` (or its run `run_id`) as `coop simulate` would, recording the plans."""
    runs = expand(spec)
    if run_id is not None:
        runs = [(rid, key) for rid, key in runs if rid == run_id]
        if not runs:
            raise UsageError(f"no run {run_id} among the {spec.n_runs} runs of these settings (the id comes from "
                             "the map file, planner, CAV share, seed and every simulation setting)", where="--run-id")
    if len(runs) != 1:
        raise UsageError(f"these settings make {len(runs)} runs: choose one with --map, --planner, --cav-share and "
                         "--seed, or with --run-id")
    (rid, key), = runs
    options = spec.sim_options()
    check_sim_config(options)
    if options.get("simulator") == "sumo":
        check_sumo_maps([key.map])
        options["map_path"] = key.map  # as `execute_run` passes it
    scenario = load_scenario(Path(key.map))
    with tempfile.TemporaryDirectory(prefix="coop-render-") as tmp:
        log = Path(tmp) / "plans.jsonl"
        run = simulate_with_options(scenario, key.planner, key.cav_share, key.seed, {**options, "log_plans": str(log)})
        records = tuple(read_plan_log(log)) if log.is_file() else ()
    return RunToShow(run, scenario, records, rid)
