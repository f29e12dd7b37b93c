"""Simulation commands: simulate (a sweep into a resumable SQLite results store) and report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.main import app
from coopcli.cli.options import check_output
from coopcli.text import plural

CSV_COLUMNS = ["map", "scene_kind", "planner", "cav_share", "seed", "status", "wait_time_s", "throughput_per_h",
               "stopped_share", "critical_pet_share", "collisions_cav_cav", "collisions_other", "max_cycle_ms"]


@app.command("simulate")
def simulate_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="results store (SQLite) to write; an existing one is resumed")],
    map_files: Annotated[Optional[list[Path]], typer.Option("--map", help="scenario map JSON (repeatable)")] = None,
    maps: Annotated[Optional[str], typer.Option(help="glob of scenario maps, e.g. 'maps/*.json'")] = None,
    planner: Annotated[Optional[str], typer.Option(help="one planner: none | nc | fifo | heur | opt")] = None,
    planners: Annotated[Optional[str], typer.Option(help="planners, comma-separated: none,nc,fifo,heur,opt")] = None,
    cav_share: Annotated[Optional[float], typer.Option(help="one CAV share in [0, 1]")] = None,
    cav_shares: Annotated[Optional[str], typer.Option(help="CAV shares: A,B,C or START:STOP:STEP (STOP included)")] = None,
    seeds: Annotated[Optional[str], typer.Option(help="seeds: N, A-B (both included) or A,B,C")] = None,
    duration: Annotated[Optional[float], typer.Option(help="simulated time per run [s] (default 60)")] = None,
    dt: Annotated[Optional[float], typer.Option(help="simulation step [s] (default 0.1)")] = None,
    latency: Annotated[Optional[float], typer.Option(help="V2X delay of planner messages [s] (default 0.1, SimConfig)")] = None,
    n_vehicles: Annotated[Optional[int], typer.Option(help="vehicles in the scene (default 10)")] = None,
    config: Annotated[Optional[Path], typer.Option(help="sweep TOML (see examples/sweep.toml); options given here override it")] = None,
    preset: Annotated[Optional[str], typer.Option(help="a predefined sweep: paper (316 scenarios over 13 scenes x 5 planners x 11 CAV shares x 60 s); a config file and options override it")] = None,
    scale: Annotated[float, typer.Option(help="with --preset: run this fraction of its scenarios (at least 1 per scene kind), e.g. 0.1")] = 1.0,
    jobs: Annotated[int, typer.Option(help="parallel runs (-1: all cores)")] = -1,
    backend: Annotated[str, typer.Option(help="loky (this machine) | dask | ray")] = "loky",
    address: Annotated[Optional[str], typer.Option(help="dask scheduler / ray cluster address (with --backend dask|ray)")] = None,
    realtime: Annotated[bool, typer.Option(help="real-time planning: a cycle over the 200 ms budget keeps the previous maneuver (enters the run id)")] = False,
    fallback: Annotated[Optional[str], typer.Option(help="with --realtime: what an OPT overrun sends: keep (previous maneuver) | heur (HEUR's set)")] = None,
    log_plans: Annotated[Optional[Path], typer.Option(help="write the planner's maneuvers to FILE (one file per run: FILE.<run id> for sweeps)")] = None,
    save_tracks: Annotated[Optional[Path], typer.Option(help="folder for each run: <run id>.npz (whole run, for coop render), .parquet (canonical tracks) and _ind/ (inD layout)")] = None,
    progress: Annotated[bool, typer.Option(help="show a progress bar")] = True,
    simulator: Annotated[str, typer.Option(help="native | sumo (HDVs by SUMO, CAVs and planner by coop; needs pip install 'coopcli[sumo]'); sumo enters the run id")] = "native",
    prediction_models: Annotated[Optional[Path], typer.Option("--prediction-models", help="folder with gap/ and acc/ (MLP_gap, MLP_acc) for the planner's prediction instead of IDM + rule gap acceptance; its path and file hash enter the run id")] = None,
) -> None:
    """Simulate maps x planners x CAV shares x seeds into a results store; a rerun does only what is missing."""
    from coopcli.experiments import SweepSpec, load_spec_file, parse_floats, run_sweep
    from coopcli.experiments.spec import expand_map_globs
    from coopcli.errors import UsageError

    if planner is not None and planners is not None:
        raise UsageError("give --planner or --planners, not both")
    if cav_share is not None and cav_shares is not None:
        raise UsageError("give --cav-share or --cav-shares, not both")
    map_list = [str(m) for m in (map_files or [])] + ([maps] if maps else [])
    file_values = {}
    if preset is not None:
        from coopcli.experiments.preset import preset_values

        if map_list:
            raise UsageError("--preset chooses the maps: leave out --map/--maps")
        file_values = preset_values(preset, scale)
    elif scale != 1.0:
        raise UsageError("--scale needs --preset")
    if config is not None:
        cfg_values = load_spec_file(config)
        if preset is not None and ("maps" in cfg_values or "seeds" in cfg_values):
            raise UsageError("--preset chooses the scenarios: the config file must not set maps or seeds")
        file_values = {**file_values, **cfg_values}
    spec = SweepSpec.from_sources(
        file_values,
        maps=expand_map_globs(map_list) if map_list else None,
        planners=(planner,) if planner else tuple(p.strip() for p in planners.split(",") if p.strip()) if planners else None,
        cav_shares=(cav_share,) if cav_share is not None else parse_floats(cav_shares, "--cav-shares") if cav_shares else None,
        seeds=_seeds_option(seeds, preset),
        duration=duration, dt=dt, latency=latency, n_vehicles=n_vehicles,
        sim=_sim_table(file_values, realtime, simulator, prediction_models),
        planner=_planner_table(file_values, realtime, fallback),
    )
    exec_options = {}
    if log_plans is not None:
        exec_options["log_plans"] = str(log_plans)
    # every map, planner, setting and model folder is checked before the first run (exit 2, no store)
    summary = run_sweep(spec, output, jobs=jobs, backend=backend, address=address, exec_options=exec_options,
                        save_tracks_dir=save_tracks, progress=progress,
                        notify=lambda line: typer.echo(f"coop: warning: {line}", err=True))
    typer.echo(
        f"{output}: {plural(summary.total, 'run')} ({summary.skipped} already done, {summary.ok} ok, "
        f"{summary.error} failed) in {summary.elapsed_s:.1f} s"
    )
    if summary.error:  # the store holds them; exit 1 (not 2: the input was fine, runs failed)
        typer.echo(f"coop: error: {summary.failure_line(output)}", err=True)
        raise typer.Exit(1)


def _sim_table(file_values: dict, realtime: bool, simulator: str, prediction_models: Path | None = None) -> dict | None:
    """The [simulation] table with --realtime, --simulator and --prediction-models applied (native and
    the default prediction are left out, so the run ids of other sweeps stay as they were); None when
    no option changes it."""
    from coopcli.experiments.runner import PREDICTION_MODELS, check_simulator, prediction_models_setting

    check_simulator(simulator)
    extra = ({"realtime": True} if realtime else {}) | ({"simulator": simulator} if simulator != "native" else {})
    if prediction_models is not None:
        extra[PREDICTION_MODELS] = prediction_models_setting(prediction_models)
    return {**file_values.get("sim", {}), **extra} if extra else None


def _planner_table(file_values: dict, realtime: bool, fallback: str | None) -> dict | None:
    """The [planner] table with --realtime (OPT cuts candidates to the budget) and --fallback applied;
    None when neither option changes it (so run ids of other sweeps stay as they were)."""
    from coopcli.errors import UsageError

    if fallback is not None and fallback not in ("keep", "heur"):
        raise UsageError(f"--fallback must be keep or heur, got '{fallback}'")
    if fallback is not None and not realtime:
        raise UsageError("--fallback applies to --realtime runs only")
    extra = ({"realtime": True} if realtime else {}) | ({"fallback": fallback} if fallback else {})
    return {**file_values.get("planner", {}), **extra} if extra else None


def _seeds_option(seeds: str | None, preset: str | None):
    from coopcli.errors import UsageError
    from coopcli.experiments import parse_ints

    if seeds and preset:
        raise UsageError("--preset chooses the scenarios (map, seed): leave out --seeds")
    return parse_ints(seeds, "--seeds") if seeds else None


@app.command("report")
def report_cmd(
    results: Annotated[Path, typer.Argument(help="results store from `coop simulate`")],
    output: Annotated[Path, typer.Option("-o", "--output", help="folder for report.md, report.html, figures, tables")],
    csv: Annotated[Optional[Path], typer.Option(help="also write one row per run as CSV")] = None,
    n_boot: Annotated[int, typer.Option(help="bootstrap resamples for the confidence intervals")] = 2000,
    force: Annotated[bool, typer.Option(help="overwrite an existing report / CSV")] = False,
) -> None:
    """Tables (ratios to `none` with paired bootstrap CIs), figures and a Markdown/HTML report of a sweep
    (one report per settings when the store holds runs of several: never pooled)."""
    from coopcli.errors import UsageError
    from coopcli.experiments import ResultsStore
    from coopcli.fileio import atomic_write_text
    from coopcli.report.report import settings_column, write_store_report

    check_output(output / "report.md", force)
    if csv is not None:
        check_output(csv, force)
    with ResultsStore(results, create=False) as store:
        runs = store.to_frame()
    if runs.empty:
        raise UsageError("the results store holds no runs", path=str(results))
    reports = write_store_report(runs, output, source=str(results), n_boot=n_boot)
    if csv is not None:
        runs["settings"] = settings_column(runs)
        cols = CSV_COLUMNS + [c for c in runs.columns if c not in CSV_COLUMNS and c != "meta"]
        atomic_write_text(csv, runs[cols].to_csv(index=False))
    if len(reports) > 1:
        typer.echo(f"{results}: runs of {len(reports)} different settings, reported apart (never pooled):")
    for r in reports:
        if len(reports) > 1:
            typer.echo(f"{r.folder / 'report.md'} ({r.label}): {plural(r.runs, 'run')} ({r.ok} ok)")
        _echo_claims(r.claims)
    ok = int((runs["status"] == "ok").sum())
    typer.echo(f"{output / 'report.md'}: {plural(len(runs), 'run')} ({ok} ok)"
               + (f" in {len(reports)} reports" if len(reports) > 1 else "") + (f"; {csv}" if csv else ""))


def _echo_claims(claims) -> None:
    """The claims check as a plain-text table 'claim | holds? | evidence' on stdout."""
    typer.echo("claim | holds? | evidence")
    for _, r in claims.iterrows():
        typer.echo(f"{r['claim']} | {r['holds']} | {r['evidence']}")


@app.command("render")
def render_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="animation to write (.gif)")],
    map_file: Annotated[Optional[Path], typer.Option("--map", help="scenario map JSON (the one the run was made on, with --run)")] = None,
    run_file: Annotated[Optional[Path], typer.Option("--run", help="replay DIR/<run id>.npz saved by coop simulate --save-tracks DIR (no simulation)")] = None,
    plan_log: Annotated[Optional[Path], typer.Option(help="with --run: the run's plan log (coop simulate --log-plans) for the ranks")] = None,
    config: Annotated[Optional[Path], typer.Option(help="sweep TOML as coop simulate takes it; the options below narrow it to one run")] = None,
    run_id: Annotated[Optional[str], typer.Option(help="the run of the sweep to show, by the id coop simulate gave it")] = None,
    planner: Annotated[Optional[str], typer.Option(help="planner: none | nc | fifo | heur | opt (default fifo)")] = None,
    cav_share: Annotated[Optional[float], typer.Option(help="share of CAVs in [0, 1] (default 0.5)")] = None,
    seed: Annotated[Optional[int], typer.Option(help="scenario seed (default 0)")] = None,
    duration: Annotated[Optional[float], typer.Option(help="simulated time (s), as coop simulate (default 60)")] = None,
    dt: Annotated[Optional[float], typer.Option(help="simulation step (s), as coop simulate (default 0.1)")] = None,
    latency: Annotated[Optional[float], typer.Option(help="V2X delay of planner messages (s), as coop simulate (default 0.1)")] = None,
    n_vehicles: Annotated[Optional[int], typer.Option(help="vehicles in the scene, as coop simulate (default 10)")] = None,
    realtime: Annotated[bool, typer.Option(help="real-time planning, as coop simulate --realtime")] = False,
    fallback: Annotated[Optional[str], typer.Option(help="with --realtime: keep | heur, as coop simulate")] = None,
    simulator: Annotated[str, typer.Option(help="native | sumo, as coop simulate")] = "native",
    prediction_models: Annotated[Optional[Path], typer.Option("--prediction-models", help="folder with gap/ and acc/, as coop simulate")] = None,
    speedup: Annotated[float, typer.Option(help="simulated seconds per second of animation")] = 2.0,
    fps: Annotated[int, typer.Option(help="frames per second of animation")] = 10,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Animate one run (CAVs blue, HDVs orange, constrained CAVs by their rank): a run saved by
    `coop simulate --save-tracks`, or the run of a sweep that the same options (or --config) select,
    simulated exactly as `coop simulate` runs it (same run id)."""
    from coopcli.errors import UsageError
    from coopcli.experiments import load_spec_file, validate_sweep
    from coopcli.report.animation import check_animation_path, render_run
    from coopcli.report.replay import render_spec, saved_run, sweep_run

    check_animation_path(output, speedup=speedup, fps=fps)
    check_output(output, force)
    if run_file is not None:
        given = [name for name, v in (("--config", config), ("--run-id", run_id), ("--planner", planner),
                                      ("--cav-share", cav_share), ("--seed", seed), ("--duration", duration),
                                      ("--dt", dt), ("--latency", latency), ("--n-vehicles", n_vehicles),
                                      ("--fallback", fallback), ("--prediction-models", prediction_models)) if v is not None]
        given += ["--realtime"] * realtime + ["--simulator"] * (simulator != "native")
        if given:
            raise UsageError(f"--run replays a saved run as it is: leave out {', '.join(given)}")
        if map_file is None:
            raise UsageError("--run needs --map: the scenario map the run was made on")
        show = saved_run(run_file, map_file, plan_log)
    else:
        if plan_log is not None:
            raise UsageError("--plan-log goes with --run; a simulated run records its own plans")
        file_values = load_spec_file(config) if config is not None else {}
        if map_file is None and "maps" not in file_values:
            raise UsageError("give --map (or --config with maps, or --run)")
        spec = render_spec(
            file_values,
            maps=(str(map_file),) if map_file is not None else None,
            planners=(planner,) if planner is not None else None,
            cav_shares=(cav_share,) if cav_share is not None else None,
            seeds=(seed,) if seed is not None else None,
            duration=duration, dt=dt, latency=latency, n_vehicles=n_vehicles,
            sim=_sim_table(file_values, realtime, simulator, prediction_models),
            planner=_planner_table(file_values, realtime, fallback),
        )
        validate_sweep(spec)
        show = sweep_run(spec, run_id)
    n = render_run(show.run, show.scenario, output, plan_log=list(show.plan_log), speedup=speedup, fps=fps,
                   run_id=show.run_id)
    m = show.run.meta
    typer.echo(f"{output}: {n} frames, {show.run.duration:.0f} s of {m.get('planner', '?')} at "
               f"{100 * float(m.get('cav_share', 0)):.0f} % CAVs, seed {m.get('seed', '?')} (run {show.run_id})")
