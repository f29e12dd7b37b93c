"""`coop demo`: a small end-to-end job on shipped defaults. Generate, import and draw scene kinds,
then a small sweep (none, nc, fifo x 0 / 50 / 100 % CAVs x 2 seeds x 30 s on two of them), its
report, and an animation of one run.

It lives here, at the top of the library, because it uses every layer up to the report."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

DEMO_KINDS = ("main-road", "t-junction", "right-before-left", "roundabout-4", "narrowing")
SWEEP_KINDS = ("main-road", "roundabout-4")
SWEEP = {"planners": ("none", "nc", "fifo"), "cav_shares": (0.0, 0.5, 1.0), "seeds": (0, 1), "duration": 30.0}
ANIMATION = {"kind": "roundabout-4", "planner": "fifo", "cav_share": 0.5, "seed": 0, "duration": 20.0}
N_BOOT = 500
STAGES = ("scenes", "sweep", "report", "animation")

# (stage, done, total): progress within one of STAGES; (text): one line of what was written
OnProgress = Callable[[str, int, int], None]
OnLine = Callable[[str], None]


def sweep_size() -> int:
    """Runs of the demo sweep."""
    return len(SWEEP_KINDS) * len(SWEEP["planners"]) * len(SWEEP["cav_shares"]) * len(SWEEP["seeds"])


def run_demo(out: Path, on_line: OnLine, on_progress: OnProgress | None = None) -> None:
    """Write the demo's files into `out` (created): per kind KIND.xodr, KIND.json, KIND.png; the sweep's
    results.sqlite (remade), report/ and the animation roundabout-4-fifo.gif."""
    progress = on_progress or (lambda stage, done, total: None)
    out.mkdir(parents=True, exist_ok=True)
    demo_scenes(out, on_line, progress)
    store = demo_sweep(out, on_line, progress)
    demo_report(store, out / "report", on_line, progress)
    demo_animation(out, on_line, progress)


def demo_scenes(out: Path, on_line: OnLine, progress: OnProgress) -> None:
    """KIND.xodr (generated), KIND.json (imported) and KIND.png (drawn) of every DEMO_KINDS."""
    from coopcli.map.generate import GeneratedKind, write_map
    from coopcli.map.importer import import_map
    from coopcli.map.scenario_io import save_scenario
    from coopcli.report.map_plot import render_map

    progress("scenes", 0, len(DEMO_KINDS))
    for i, kind in enumerate(DEMO_KINDS):
        xodr = out / f"{kind}.xodr"
        write_map(GeneratedKind(kind), xodr, force=True)
        scenario = import_map(xodr)
        save_scenario(scenario, out / f"{kind}.json")
        render_map(scenario, out / f"{kind}.png")
        progress("scenes", i + 1, len(DEMO_KINDS))
        on_line(f"{kind}: {scenario.kind.value}, {len(scenario.routes)} routes, "
                f"{len(scenario.conflict_zones)} conflict zones -> {out / (kind + '.png')}")


def demo_sweep(out: Path, on_line: OnLine, progress: OnProgress) -> Path:
    """The sweep SWEEP over SWEEP_KINDS into out/results.sqlite (a fresh store); returns its path."""
    from coopcli.experiments import SweepSpec, run_sweep

    store = out / "results.sqlite"
    store.unlink(missing_ok=True)
    spec = SweepSpec.from_sources(SWEEP, maps=tuple(str(out / f"{k}.json") for k in SWEEP_KINDS))
    total, done = sweep_size(), 0
    progress("sweep", 0, total)

    def one(_row) -> None:
        nonlocal done
        done += 1
        progress("sweep", done, total)

    summary = run_sweep(spec, store, jobs=None, progress=False, on_result=one)
    on_line(f"sweep: {summary.ok} runs ok, {summary.error} failed -> {store}")
    return store


def demo_report(store: Path, report_dir: Path, on_line: OnLine, progress: OnProgress) -> None:
    """The sweep report of `store` into `report_dir`."""
    from coopcli.experiments import ResultsStore
    from coopcli.report.report import write_store_report

    progress("report", 0, 1)
    with ResultsStore(store, create=False) as s:
        runs = s.to_frame()
    write_store_report(runs, report_dir, source=str(store), n_boot=N_BOOT)
    progress("report", 1, 1)
    on_line(f"report: {report_dir / 'report.md'}")


def demo_animation(out: Path, on_line: OnLine, progress: OnProgress) -> None:
    """An animation of one ANIMATION run, with the planner's constraints."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.report.animation import render_run
    from coopcli.simulation.config import SimConfig
    from coopcli.simulation.io import PlanLog
    from coopcli.simulation.simulate import simulate_run

    a = ANIMATION
    path = out / f"{a['kind']}-{a['planner']}.gif"
    progress("animation", 0, 1)
    scenario = load_scenario(out / f"{a['kind']}.json")
    log = PlanLog()
    run = simulate_run(scenario, a["planner"], a["cav_share"], a["seed"], replace(SimConfig(), duration=a["duration"]),
                       on_cycle=log.append)
    render_run(run, scenario, path, plan_log=log.records)
    progress("animation", 1, 1)
    on_line(f"animation: {path}")
