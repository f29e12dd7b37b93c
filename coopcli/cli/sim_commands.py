"""Simulation commands: simulate (a sweep into a resumable SQLite results store), report and render."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.choices import Backend, Fallback, PlannerName, Preset, Simulator
from coopcli.cli.options import (DEFAULT_JOBS, check_inputs, check_output, force_option, jobs_option, map_paths, maps_option,
                                 models_option, one_map, output_option, seed_option)
from coopcli.cli.progress import progress
from coopcli.errors import UsageError
from coopcli.text import plural


def simulate_cmd(
    output: Annotated[Path, output_option("results store (SQLite) to write; an existing one is resumed")],
    maps: Annotated[Optional[list[str]], maps_option("scenario map JSON; repeatable, globs allowed ('maps/*.json')")] = None,
    planner: Annotated[Optional[list[PlannerName]], typer.Option(help="a planner; repeatable", metavar="[none|nc|fifo|heur|opt]")] = None,
    planners: Annotated[Optional[str], typer.Option(help="planners, comma-separated: none,nc,fifo,heur,opt; OPT's improvements as flags: opt+complete, opt+cut, opt+complete+cut")] = None,
    cav_share: Annotated[Optional[float], typer.Option(min=0.0, max=1.0, help="one CAV share in [0, 1]")] = None,
    cav_shares: Annotated[Optional[str], typer.Option(help="CAV shares: A,B,C or START:STOP:STEP (STOP included)")] = None,
    seeds: Annotated[Optional[str], typer.Option("--seeds", "--seed", help="seeds: N, A-B (both included) or A,B,C")] = None,
    duration: Annotated[Optional[float], typer.Option(min=0.0, help="simulated time per run [s] (default 60)")] = None,
    dt: Annotated[Optional[float], typer.Option(min=0.0, help="simulation step [s] (default 0.1)")] = None,
    latency: Annotated[Optional[float], typer.Option(min=0.0, help="V2X delay of planner messages [s] (default 0.1, SimConfig)")] = None,
    n_vehicles: Annotated[Optional[int], typer.Option(min=1, help="vehicles in the scene (default 10)")] = None,
    config: Annotated[Optional[Path], typer.Option(help="sweep TOML (see examples/sweep.toml); options given here override it")] = None,
    preset: Annotated[Optional[Preset], typer.Option(help="a predefined sweep: paper (316 scenarios over 13 scenes x 5 planners x 11 CAV shares x 60 s); a config file and options override it")] = None,
    scale: Annotated[float, typer.Option(help="with --preset: run this fraction of its scenarios (at least 1 per scene kind), e.g. 0.1")] = 1.0,
    jobs: Annotated[int, jobs_option()] = DEFAULT_JOBS,
    backend: Annotated[Backend, typer.Option(help="loky (this machine) | dask | ray")] = Backend.loky,
    address: Annotated[Optional[str], typer.Option(help="dask scheduler / ray cluster address (with --backend dask|ray)")] = None,
    batch: Annotated[Optional[int], typer.Option(min=1, help="runs of one map a worker steps together (the same results; 1: one run at a time; default 16, experiments.spec.BATCH)")] = None,
    realtime: Annotated[bool, typer.Option("--realtime", help="real-time planning: a cycle over the 200 ms wall-clock budget keeps the maneuver in force (enters the run id)")] = False,
    fallback: Annotated[Optional[Fallback], typer.Option(help="with --realtime: what an OPT overrun sends: keep (previous maneuver) | heur (HEUR's set)")] = None,
    log_plans: Annotated[Optional[Path], typer.Option(help="write the planner's maneuvers to FILE (one file per run: FILE.<run id> for sweeps)")] = None,
    save_tracks: Annotated[Optional[Path], typer.Option(help="folder for each run: <run id>.npz (whole run, for coop render), .parquet (canonical tracks) and _ind/ (inD layout)")] = None,
    show_progress: Annotated[bool, typer.Option("--progress/--no-progress", help="show a progress bar (on a terminal)")] = True,
    simulator: Annotated[Simulator, typer.Option(help="native | sumo (HDVs by SUMO, CAVs and planner by coop; needs pip install 'coopcli[sumo]'); sumo enters the run id")] = Simulator.native,
    models: Annotated[Optional[Path], models_option("models folder with gap/ and acc/ (MLP_gap, MLP_acc) for the planner's prediction instead of IDM + rule gap acceptance; its path and file hash enter the run id")] = None,
) -> None:
    """Simulate maps x planners x CAV shares x seeds into a results store; a rerun does only what is missing."""
    if planner and planners is not None:
        raise UsageError("give --planner or --planners, not both", where="--planners")
    if cav_share is not None and cav_shares is not None:
        raise UsageError("give --cav-share or --cav-shares, not both", where="--cav-shares")
    if preset is not None and maps:
        raise UsageError("chooses the maps: leave out --map", where="--preset")
    if preset is None and scale != 1.0:
        raise UsageError("needs --preset", where="--scale")
    if fallback is not None and not realtime:
        raise UsageError("applies to --realtime runs only", where="--fallback")
    map_list = [str(p) for p in map_paths(maps)] if maps else []
    planner_list = _planners_option(planner, planners)
    seed_list = _seeds_option(seeds, preset)
    check_inputs([p for p in (config, models) if p is not None])
    from coopcli.experiments import SweepSpec, load_spec_file, parse_floats, run_sweep
    file_values = {}
    if preset is not None:
        from coopcli.experiments.preset import preset_values

        file_values = preset_values(preset.value, scale)
    if config is not None:
        cfg_values = load_spec_file(config)
        if preset is not None and ("maps" in cfg_values or "seeds" in cfg_values):
            raise UsageError("--preset chooses the scenarios: the config file must not set maps or seeds", path=str(config))
        file_values = {**file_values, **cfg_values}
    spec = SweepSpec.from_sources(
        file_values,
        maps=tuple(map_list) if map_list else None,
        planners=planner_list,
        cav_shares=(cav_share,) if cav_share is not None else parse_floats(cav_shares, "--cav-shares") if cav_shares else None,
        seeds=seed_list,
        duration=duration, dt=dt, latency=latency, n_vehicles=n_vehicles,
        sim=_sim_table(file_values, realtime, simulator.value, models),
        planner=_planner_table(file_values, realtime, fallback.value if fallback else None),
    )
    _check_planners(spec.planners, config if planner_list is None else None)
    exec_options = {}
    if log_plans is not None:
        exec_options["log_plans"] = str(log_plans)
    # every map, planner, setting and model folder is checked before the first run (exit 2, no store)
    summary = _run_with_progress(run_sweep, spec, output, show_progress, jobs=jobs, backend=backend.value, address=address,
                                 **({"batch": batch} if batch is not None else {}), exec_options=exec_options, save_tracks_dir=save_tracks,
                                 notify=lambda line: typer.echo(f"coop: warning: {line}", err=True))
    typer.echo(
        f"{output}: {plural(summary.total, 'run')} ({summary.skipped} already done, {summary.ok} ok, "
        f"{summary.error} failed) in {summary.elapsed_s:.1f} s"
    )
    if summary.error:  # the store holds them; exit 1 (not 2: the input was fine, runs failed)
        typer.echo(f"coop: error: {summary.failure_line(output)}", err=True)
        raise typer.Exit(1)


def _run_with_progress(run_sweep, spec, output: Path, show_progress: bool, **options):
    """`run_sweep` with the progress bar of the CLI; Ctrl-C says how many runs are saved (exit 130)."""
    from coopcli.experiments.sweep_status import runs_done

    total, done = runs_done(spec, output)
    failed = 0
    with progress("simulate", total=total, unit="runs", bar=show_progress) as bar:
        bar.update(done, info=f"{done} already done" if done else "")

        def one(row) -> None:
            nonlocal failed
            failed += row["status"] != "ok"
            bar.advance(info=", ".join(x for x in (f"{done} already done" if done else "",
                                                   f"{failed} failed" if failed else "") if x))

        try:
            return run_sweep(spec, output, progress=False, on_result=one, **options)
        except KeyboardInterrupt:
            _, saved = runs_done(spec, output)
            typer.echo(f"coop: interrupted: {output}: {saved} of {total} runs saved; rerun the same command to resume "
                       "(it does only the missing runs)", err=True)
            raise typer.Exit(130) from None


def _planners_option(planner: list[PlannerName] | None, planners: str | None) -> tuple[str, ...] | None:
    """Planner names of --planner (repeatable) or --planners A,B,C; None when neither is given."""
    if planner:
        return tuple(dict.fromkeys(p.value for p in planner))
    if planners is None:
        return None
    names = tuple(p.strip() for p in planners.split(",") if p.strip())
    known = [p.value for p in PlannerName]
    unknown = [p for p in names if p.split("+")[0] not in known]  # a variant's flags are checked with the sweep
    if unknown or not names:
        raise UsageError(f"unknown planner(s) {', '.join(unknown) or '(none given)'} (one of {', '.join(known)})",
                         where="--planners")
    return names


def _sim_table(file_values: dict, realtime: bool, simulator: str, prediction_models: Path | None = None) -> dict | None:
    """The [simulation] table with --realtime, --simulator and --models applied (native and the
    default prediction are left out, so the run ids of other sweeps stay as they were); None when no
    option changes it."""
    from coopcli.experiments.runner import PREDICTION_MODELS, check_simulator, prediction_models_setting

    check_simulator(simulator)
    extra = ({"realtime": True} if realtime else {}) | ({"simulator": simulator} if simulator != "native" else {})
    if prediction_models is not None:
        extra[PREDICTION_MODELS] = prediction_models_setting(prediction_models)
    return {**file_values.get("sim", {}), **extra} if extra else None


def _planner_table(file_values: dict, realtime: bool, fallback: str | None) -> dict | None:
    """The [planner] table with --realtime (OPT cuts candidates to the budget) and --fallback applied;
    None when neither option changes it (so run ids of other sweeps stay as they were)."""
    extra = ({"realtime": True} if realtime else {}) | ({"fallback": fallback} if fallback else {})
    return {**file_values.get("planner", {}), **extra} if extra else None


def _seeds_option(seeds: str | None, preset: Preset | None):
    from coopcli.experiments.spec import parse_ints

    if seeds and preset:
        raise UsageError("--preset chooses the scenarios (map, seed): leave --seeds out", where="--seeds")
    return parse_ints(seeds, "--seeds") if seeds else None


def _check_planners(names: tuple[str, ...], config: Path | None) -> None:
    """Planners of a config file are checked here (the options are checked by their enum; the
    flags of a variant such as opt+complete with the sweep, before the first run)."""
    known = [p.value for p in PlannerName]
    unknown = [p for p in names if p.split("+")[0] not in known]
    if unknown:
        raise UsageError(f"unknown planner(s) {', '.join(unknown)} (one of {', '.join(known)})",
                         path=str(config) if config else None, where="planners")


def report_cmd(
    results: Annotated[Path, typer.Argument(help="results store from `coop simulate`")],
    output: Annotated[Path, output_option("folder for report.md, report.html, figures, tables")],
    csv: Annotated[Optional[Path], typer.Option(help="also write one row per run as CSV")] = None,
    n_boot: Annotated[int, typer.Option(min=1, help="bootstrap resamples for the confidence intervals")] = 2000,
    force: Annotated[bool, force_option("overwrite an existing report / CSV")] = False,
) -> None:
    """Tables (ratios to `none` with paired bootstrap CIs), figures and a Markdown/HTML report of a sweep
    (one report per settings when the store holds runs of several: never pooled)."""
    check_inputs([results], "results store")
    check_output(output / "report.md", force)
    if csv is not None:
        check_output(csv, force)
    from coopcli.experiments import ResultsStore
    from coopcli.report.report import write_store_report
    from coopcli.report.sweep_report import claims_lines, write_runs_csv

    with ResultsStore(results, create=False) as store:
        runs = store.to_frame()
    if runs.empty:
        raise UsageError("the results store holds no runs", path=str(results))
    with progress("report", total=1, unit="reports") as bar:
        reports = write_store_report(runs, output, source=str(results), n_boot=n_boot)
        bar.update(1)
    if csv is not None:
        write_runs_csv(runs, csv)
    if len(reports) > 1:
        typer.echo(f"{results}: runs of {len(reports)} different settings, reported apart (never pooled):")
    for r in reports:
        if len(reports) > 1:
            typer.echo(f"{r.folder / 'report.md'} ({r.label}): {plural(r.runs, 'run')} ({r.ok} ok)")
        for line in claims_lines(r.claims):
            typer.echo(line)
    ok = int((runs["status"] == "ok").sum())
    typer.echo(f"{output / 'report.md'}: {plural(len(runs), 'run')} ({ok} ok)"
               + (f" in {len(reports)} reports" if len(reports) > 1 else "") + (f"; {csv}" if csv else ""))


def render_cmd(
    output: Annotated[Path, output_option("animation to write (.gif)")],
    maps: Annotated[Optional[list[str]], maps_option("scenario map JSON (the one the run was made on, with --run)")] = None,
    run_file: Annotated[Optional[Path], typer.Option("--run", help="replay DIR/<run id>.npz saved by coop simulate --save-tracks DIR (no simulation)")] = None,
    plan_log: Annotated[Optional[Path], typer.Option(help="with --run: the run's plan log (coop simulate --log-plans) for the ranks")] = None,
    config: Annotated[Optional[Path], typer.Option(help="sweep TOML as coop simulate takes it; the options below narrow it to one run")] = None,
    run_id: Annotated[Optional[str], typer.Option(help="the run of the sweep to show, by the id coop simulate gave it")] = None,
    planner: Annotated[Optional[PlannerName], typer.Option(help="the planner (default fifo)")] = None,
    cav_share: Annotated[Optional[float], typer.Option(min=0.0, max=1.0, help="share of CAVs in [0, 1] (default 0.5)")] = None,
    seed: Annotated[Optional[int], seed_option("scenario seed (default 0)")] = None,
    duration: Annotated[Optional[float], typer.Option(min=0.0, help="simulated time [s], as coop simulate (default 60)")] = None,
    dt: Annotated[Optional[float], typer.Option(min=0.0, help="simulation step [s], as coop simulate (default 0.1)")] = None,
    latency: Annotated[Optional[float], typer.Option(min=0.0, help="V2X delay of planner messages [s], as coop simulate (default 0.1)")] = None,
    n_vehicles: Annotated[Optional[int], typer.Option(min=1, help="vehicles in the scene, as coop simulate (default 10)")] = None,
    realtime: Annotated[bool, typer.Option("--realtime", help="real-time planning, as coop simulate --realtime")] = False,
    fallback: Annotated[Optional[Fallback], typer.Option(help="with --realtime: what an OPT overrun sends, as coop simulate")] = None,
    simulator: Annotated[Simulator, typer.Option(help="native | sumo, as coop simulate")] = Simulator.native,
    models: Annotated[Optional[Path], models_option("models folder with gap/ and acc/ for the planner's prediction, as coop simulate")] = None,
    speedup: Annotated[float, typer.Option(min=0.0, help="simulated seconds per second of animation")] = 2.0,
    fps: Annotated[int, typer.Option(min=1, help="frames per second of animation")] = 10,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Animate one run (CAVs blue, HDVs orange, constrained CAVs by their rank): a run saved by
    `coop simulate --save-tracks`, or the run of a sweep that the same options (or --config) select,
    simulated exactly as `coop simulate` runs it (same run id)."""
    if output.suffix.lower() != ".gif":
        raise UsageError("animations are written as .gif", path=str(output), where="--output")
    map_file = one_map(maps) if maps else None
    if run_file is not None:
        given = [name for name, v in (("--config", config), ("--run-id", run_id), ("--planner", planner),
                                      ("--cav-share", cav_share), ("--seed", seed), ("--duration", duration),
                                      ("--dt", dt), ("--latency", latency), ("--n-vehicles", n_vehicles),
                                      ("--fallback", fallback), ("--models", models)) if v is not None]
        given += ["--realtime"] * realtime + ["--simulator"] * (simulator is not Simulator.native)
        if given:
            raise UsageError(f"--run replays a saved run as it is: leave out {', '.join(given)}", where="--run")
        if map_file is None:
            raise UsageError("--run needs --map: the scenario map the run was made on", where="--run")
    elif plan_log is not None:
        raise UsageError("goes with --run; a simulated run records its own plans", where="--plan-log")
    if fallback is not None and not realtime:
        raise UsageError("applies to --realtime runs only", where="--fallback")
    # the saved run itself is checked by saved_run (its error says what it expected)
    check_inputs([p for p in (plan_log, config, models) if p is not None])
    check_output(output, force)
    from coopcli.experiments import load_spec_file, validate_sweep
    from coopcli.report.animation import check_animation_path, render_run
    from coopcli.report.replay import render_spec, saved_run, sweep_run

    check_animation_path(output, speedup=speedup, fps=fps)
    with progress("render", total=2, unit="stages") as bar:
        if run_file is not None:
            show = saved_run(run_file, map_file, plan_log)
        else:
            file_values = load_spec_file(config) if config is not None else {}
            if map_file is None and "maps" not in file_values:
                raise UsageError("give --map (or --config with maps, or --run)", where="--map")
            spec = render_spec(
                file_values,
                maps=(str(map_file),) if map_file is not None else None,
                planners=(planner.value,) if planner is not None else None,
                cav_shares=(cav_share,) if cav_share is not None else None,
                seeds=(seed,) if seed is not None else None,
                duration=duration, dt=dt, latency=latency, n_vehicles=n_vehicles,
                sim=_sim_table(file_values, realtime, simulator.value, models),
                planner=_planner_table(file_values, realtime, fallback.value if fallback else None),
            )
            validate_sweep(spec)
            show = sweep_run(spec, run_id)
        bar.update(1, info="animate")
        n = render_run(show.run, show.scenario, output, plan_log=list(show.plan_log), speedup=speedup, fps=fps,
                       run_id=show.run_id)
        bar.update(2, info=f"{n} frames")
    m = show.run.meta
    typer.echo(f"{output}: {n} frames, {show.run.duration:.0f} s of {m.get('planner', '?')} at "
               f"{100 * float(m.get('cav_share', 0)):.0f} % CAVs, seed {m.get('seed', '?')} (run {show.run_id})")
