"""Learning commands: extract-labels, train gap|acc, evaluate-prediction."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.choices import AccMethod, GapInputs
from coopcli.cli.options import (check_inputs, check_output, force_option, inputs_of, map_paths, maps_option, models_option,
                                 naming, one_map, output_option, seed_option)
from coopcli.cli.progress import progress
from coopcli.text import plural
from coopcli.errors import UsageError
from coopcli.shipped import models_dir, shipped_maps

DEFAULT_MODELS = models_dir()  # the shipped models (coopcli.shipped)

TRACKS_ARG = typer.Argument(help="associated tracks tables (Parquet, from `coop import-dataset`); same as --tracks", show_default=False)
TRACKS_OPT = typer.Option("--tracks", help="associated tracks table (Parquet, from `coop import-dataset`); repeatable")
LABELS_ARG = typer.Argument(help="labels folders (from `coop extract-labels`), or folders holding several")


def extract_labels_cmd(
    maps: Annotated[list[str], maps_option("scenario map JSON the tracks are associated with")],
    output: Annotated[Path, output_option("labels folder to write")],
    tracks_args: Annotated[Optional[list[Path]], TRACKS_ARG] = None,
    tracks_opt: Annotated[Optional[list[Path]], TRACKS_OPT] = None,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Conflict events, precedence labels, gap-acceptance and acceleration samples (docs/labels.md)."""
    tracks = inputs_of(tracks_args, tracks_opt, "tracks tables", "--tracks")
    map_file = one_map(maps)
    check_inputs(tracks)
    check_output(output, force)
    from coopcli.labels import extract_labels, write_labels
    from coopcli.labels.tracks import read_tracks_tables
    from coopcli.map.scenario_io import load_scenario

    scenario = load_scenario(map_file)
    with progress("extract-labels", total=1, unit="tables") as bar:
        labels = extract_labels(read_tracks_tables(tracks, scenario), scenario)  # errors name the file
        bar.update(1)
    write_labels(labels, output)
    c = next(iter(labels.counts.values()))
    typer.echo(f"{output}: {scenario.kind.value}, {plural(c['recordings'], 'recording')}, {plural(c['events'], 'event')}, "
               f"{c['precedence']} precedence, {c['gap']} gap, {c['acc']} acc samples")


def _train(kind: str, labels: list[Path], output: Path, force: bool, epochs: int, seed: int,
           weight_decay: Optional[float] = None, per_decision: bool = False, inputs: str = GapInputs.follow_up.value,
           refit: Optional[bool] = None) -> None:
    check_inputs(labels, "labels folder")
    check_output(output, force)
    from coopcli.labels.files import label_folders
    from coopcli.training.train_mlp import TrainConfig, save_trained, train_acc, train_gap

    folders = label_folders(labels)
    cfg = TrainConfig(epochs=epochs, seed=seed, weight_decay=weight_decay, per_decision=per_decision,
                      gap_inputs=inputs, refit=refit)
    with naming(folders), progress(f"train MLP_{kind}", total=2 * epochs if cfg.refits(kind) else epochs,
                                   unit="epochs") as bar:
        tr = (train_gap if kind == "gap" else train_acc)(
            folders, cfg, lambda ep, n, loss: bar.update(ep, n, info=f"loss {loss:.4f}"))
    save_trained(tr, output)
    v = tr.meta["validation"]
    refitted = " (saved weights refitted on all recordings)" if tr.meta.get("refit") else ""
    if kind == "gap":
        typer.echo(f"{output}: MLP_gap ({tr.meta['inputs']} inputs){refitted}, validation accuracy {v['val_accuracy']:.3f} (constant {v['baseline_accuracy']:.3f}), "
                   f"BCE {v['val_bce']:.3f} (constant {v['baseline_bce']:.3f})")
    else:
        typer.echo(f"{output}: MLP_acc (bc){refitted}, validation RMSE {v['val_rmse']:.3f} m/s^2 (constant {v['baseline_rmse']:.3f})")


def train_gap_cmd(
    labels: Annotated[list[Path], LABELS_ARG],
    output: Annotated[Path, output_option("model folder to write")],
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 150,
    seed: Annotated[int, seed_option("seed of the split, resampling and initialization")] = 0,
    weight_decay: Annotated[Optional[float], typer.Option(min=0.0, help="AdamW weight decay (default 0.1, for the recordings of one site; 0: plain Adam, better on many sites at once: docs/evaluation.md)")] = None,
    per_decision: Annotated[bool, typer.Option("--per-decision", help="every decision (recording, i, j, zone) weighs 1 in the loss, shared by its frames (default: every frame weighs 1)")] = False,
    inputs: Annotated[GapInputs, typer.Option(help="follow-up: the paper's four inputs and the follow-up flag (i's leader is inside the zone); paper: d_targ_i, v_i, d_stop_j, v_j only (docs/evaluation.md)")] = GapInputs.follow_up,
    refit: Annotated[bool, typer.Option("--refit/--no-refit", help="after validation, train the saved weights again on all recordings (--no-refit: keep the validated weights)")] = True,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Train MLP_gap (gap acceptance) on precedence-labelled gap samples."""
    _train("gap", labels, output, force, epochs, seed, weight_decay, per_decision, inputs.value, refit)


def train_acc_cmd(
    labels: Annotated[list[Path], LABELS_ARG],
    output: Annotated[Path, output_option("model folder to write")],
    method: Annotated[AccMethod, typer.Option(help="bc (behaviour cloning), ppo (closed-loop RL pre-training), gail (PPO + GAIL fine-tuning on the labels); ppo/gail need the [rl] extra: pip install 'coopcli[rl]'")] = AccMethod.bc,
    epochs: Annotated[int, typer.Option(min=1, help="training epochs (bc)")] = 150,
    weight_decay: Annotated[Optional[float], typer.Option(min=0.0, help="bc: AdamW weight decay (default 0: plain Adam)")] = None,
    refit: Annotated[bool, typer.Option("--refit", help="bc: after validation, train the saved weights again on all recordings")] = False,
    seed: Annotated[int, seed_option("seed of the split and initialization (ppo/gail: also of the environment)")] = 0,
    force: Annotated[bool, force_option()] = False,
    init: Annotated[Optional[Path], typer.Option(help="ppo/gail: start from this MLP_acc model folder (gail: usually the ppo output)")] = None,
    steps: Annotated[int, typer.Option(min=1, help="ppo/gail: agent steps (vehicle-steps of 0.2 s)")] = 200_000,
    maps: Annotated[Optional[list[str]], maps_option("ppo/gail: scenario maps of the environment; repeatable, globs allowed (default: every shipped maps/*.json)")] = None,
    models: Annotated[Optional[Path], models_option("ppo/gail: models folder whose gap/ MLP_gap makes the gap decisions (default: the shipped models/)")] = None,
    scenes_per_map: Annotated[int, typer.Option(min=1, help="ppo/gail: parallel scenes per map")] = 2,
    checkpoint_every: Annotated[int, typer.Option(min=0, help="ppo/gail: rollouts between checkpoints in OUTPUT/checkpoints (0: none)")] = 10,
    collision_penalty: Annotated[float, typer.Option(min=0.0, help="ppo/gail: reward penalty of a collision at fault (docs/training.md)")] = 100.0,
    violation_penalty: Annotated[float, typer.Option(min=0.0, help="ppo/gail: reward penalty of running a halt line the vehicle could stop at")] = 10.0,
    tracks: Annotated[Optional[list[Path]], typer.Option("--tracks", help="rollout: associated tracks tables the labels came from (Parquet); repeatable; --map gives their scenario map (one for all, or one per --tracks in order)")] = None,
    rollout_epochs: Annotated[int, typer.Option(min=1, help="rollout: epochs of the rollout loss after the bc epochs")] = 15,
) -> None:
    """Train MLP_acc (acceleration): behaviour cloning on the acceleration samples, bc then a loss over
    10 s rollouts along the recordings (rollout), or closed-loop PPO / GAIL in the multi-agent
    environment over the maps (docs/training.md)."""
    if method is AccMethod.rollout:
        _train_rollout(labels, output, force, epochs, seed, tracks or [], maps or [], rollout_epochs)
        return
    if method is not AccMethod.bc:
        _train_rl(method, labels, output, force, init, steps, maps, models, scenes_per_map, checkpoint_every, seed,
                  collision_penalty, violation_penalty)
        return
    _train("acc", labels, output, force, epochs, seed, weight_decay, refit=refit)


def _tracks_with_maps(tracks: list[Path], maps: list[str]) -> list[tuple[Path, Path]]:
    """Each tracks table with its scenario map: one map for all, or one per table in order."""
    map_files = map_paths(maps) if maps else []
    if not tracks or len(map_files) not in (1, len(tracks)):
        raise UsageError("give --tracks (repeatable) and --map: one map for all, or one per --tracks", where="--tracks")
    check_inputs(tracks)
    return [(t, map_files[k if len(map_files) > 1 else 0]) for k, t in enumerate(tracks)]


def _read_recordings(pairs: list[tuple[Path, Path]]):
    """(tracks table, scenario map) of each pair; each table checked against its map."""
    from coopcli.labels.tracks import read_tracks_tables
    from coopcli.map.scenario_io import load_scenario

    maps = {m: load_scenario(m) for m in dict.fromkeys(m for _, m in pairs)}
    return [(read_tracks_tables([t], maps[m]), maps[m]) for t, m in pairs]


def _train_rollout(labels: list[Path], output: Path, force: bool, epochs: int, seed: int, tracks: list[Path],
                   maps: list[str], rollout_epochs: int) -> None:
    pairs = _tracks_with_maps(tracks, maps)
    check_inputs(labels, "labels folder")
    check_output(output, force)
    from coopcli.labels.files import label_folders
    from coopcli.training.rollout_acc import RolloutConfig, train_rollout
    from coopcli.training.train_mlp import TrainConfig, save_trained

    folders = label_folders(labels)
    recordings = _read_recordings(pairs)
    cfg = RolloutConfig(epochs=rollout_epochs, seed=seed, bc=TrainConfig(epochs=epochs, seed=seed))
    with naming(folders), progress("train MLP_acc (bc, then rollout)", total=epochs + rollout_epochs, unit="epochs") as bar:
        tr = train_rollout(folders, recordings, cfg, lambda ep, n, loss: bar.update(ep, n, info=f"loss {loss:.4f}"))
    save_trained(tr, output)
    r = tr.meta["rollout"]
    typer.echo(f"{output}: MLP_acc (rollout, epoch {r['epoch_kept']} kept; 0 = the bc start), validation RMSE@"
               f"{r['horizon']:g} s {r['val_rmse_end']:.2f} m (bc {r['val_rmse_end_bc']:.2f} m) over {r['egos_val']} "
               f"rollouts of {plural(len(r['recordings_val']), 'recording')}")


def train_route_cmd(
    output: Annotated[Path, output_option("model folder to write")],
    tracks: Annotated[list[Path], typer.Option("--tracks", help="associated tracks tables (Parquet, from `coop import-dataset`); repeatable")],
    maps: Annotated[list[str], maps_option("scenario map of each --tracks (one for all, or one per --tracks in order)")],
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 100,
    seed: Annotated[int, seed_option("seed of the split and initialization")] = 0,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Train the HDV route classifier (which route of its entry a vehicle drives, from lateral offset,
    heading, yaw rate and speed profile; `coop evaluate-prediction --route-model`)."""
    pairs = _tracks_with_maps(tracks, maps)
    check_output(output, force)
    from coopcli.evaluation.report import fmt
    from coopcli.models.route_choice import save_route_model
    from coopcli.training.route_training import RouteSamples, RouteTrainConfig, route_samples, train_route_classifier

    smp = RouteSamples.concat([route_samples(t, m, tag=str(k)) for k, (t, m) in enumerate(_read_recordings(pairs))])
    with progress("train the route classifier", total=epochs, unit="epochs") as bar:
        model, meta = train_route_classifier(smp, RouteTrainConfig(epochs=epochs, seed=seed),
                                             lambda ep, n, loss: bar.update(ep, info=f"loss {loss:.4f}"))
    meta["tracks"] = [str(t) for t in tracks]
    save_route_model(output, model, meta)
    v = meta["validation"]
    typer.echo(f"{output}: route classifier, validation accuracy {fmt(v['classifier'])} (rule {fmt(v['rule'])}) on "
               f"{v['samples']} samples; before the routes part {fmt(v['classifier_undecided'])} (rule "
               f"{fmt(v['rule_undecided'])}) on {v['undecided_samples']}")


def _train_rl(method: AccMethod, labels: list[Path], output: Path, force: bool, init: Optional[Path], steps: int,
              maps: Optional[list[str]], models: Optional[Path], scenes_per_map: int, checkpoint_every: int,
              seed: int, collision_penalty: float, violation_penalty: float) -> None:
    map_files = map_paths(maps) if maps else shipped_maps()
    models_dir = models or DEFAULT_MODELS
    check_inputs([*labels, models_dir / "gap", *([init] if init else [])])
    check_output(output, force)
    try:
        from coopcli.training import rl
    except ImportError as e:
        raise UsageError(f"--method {method.value} needs the [rl] extra (pip install 'coopcli[rl]'): {e}", where="--method") from None
    from coopcli.labels.files import label_folders
    from coopcli.map.scenario_io import load_scenario
    from coopcli.models.model_files import ModelFileError, load_model
    from coopcli.training.env import EnvConfig, RewardParams

    folders = label_folders(labels)
    scen = [load_scenario(p) for p in map_files]
    gap = load_model(models_dir / "gap")
    if gap.kind != "gap":
        raise ModelFileError("gap/ must hold an MLP_gap", path=str(models_dir / "gap"))
    init_model = None
    if init is not None:
        lm = load_model(init)
        if lm.kind != "acc":
            raise ModelFileError("--init must hold an MLP_acc", path=str(init))
        init_model = lm.model
    cfg = rl.PPOConfig(total_steps=steps, seed=seed, checkpoint_every=checkpoint_every)
    env_cfg = EnvConfig(reward=RewardParams(collision_penalty=collision_penalty, violation_penalty=violation_penalty))
    with naming(folders), progress(f"train MLP_acc ({method.value})", total=steps, unit="agent steps") as bar:

        def on_rollout(done: int, total: int, info: dict) -> None:
            extra = f" D(exp) {info['d_expert']:.2f} D(pol) {info['d_policy']:.2f}" if "d_expert" in info else ""
            bar.update(done, info=f"collisions/1k {info['collisions_per_1k_steps']:.2f} "
                                  f"violations/1k {info['violations_per_1k_steps']:.2f} "
                                  f"speed {info['mean_speed_reward']:.3f}{extra}")

        meta = rl.run_training(folders, scen, gap.model, output, gail=method is AccMethod.gail, init=init_model,
                               cfg=cfg, scenes_per_map=scenes_per_map, env_cfg=env_cfg, on_rollout=on_rollout)
    tr = meta.get("training", {})
    typer.echo(f"{output}: MLP_acc ({meta['method']}), {steps} agent steps on {plural(len(scen), 'map')}; last rollout: "
               f"{tr.get('collisions_per_1k_steps', float('nan')):.2f} collisions at fault per 1000 steps, "
               f"speed reward {tr.get('mean_speed_reward', float('nan')):.3f}")


def evaluate_prediction_cmd(
    output: Annotated[Path, output_option("folder for rmse.csv, summary.json, report.md, rmse.png, ...")],
    maps: Annotated[list[str], maps_option("scenario map JSON the tracks are associated with")],
    tracks_args: Annotated[Optional[list[Path]], TRACKS_ARG] = None,
    tracks_opt: Annotated[Optional[list[Path]], TRACKS_OPT] = None,
    models: Annotated[Optional[Path], models_option("models folder with gap/ and acc/ (MLP_gap, MLP_acc) (default: the shipped models/)")] = None,
    known_routes: Annotated[bool, typer.Option("--known-routes", help="give the predictor every vehicle's observed route")] = False,
    both_routes: Annotated[bool, typer.Option("--both-routes", help="also evaluate in the other route mode: both side by side in report.md, its summary in summary_known_routes.json (or summary_assumed_routes.json)")] = False,
    horizon: Annotated[float, typer.Option(help="prediction horizon [s]")] = 10.0,
    force: Annotated[bool, force_option()] = False,
    acc_models: Annotated[Optional[list[str]], typer.Option("--acc", help="NAME=DIR: compare this MLP_acc (with the MLP_gap of --models) instead of `learned`; repeatable (e.g. bc=..., ppo=..., ppo+gail=...); adds closed-loop measures (closed_loop.json)")] = None,
    closed_loop_horizon: Annotated[float, typer.Option(help="closed-loop rollout length [s] (with --acc)")] = 20.0,
    route_model: Annotated[Optional[Path], typer.Option(help="route classifier folder (`coop train route`): HDVs are predicted on the route it finds most likely instead of the most conflicting one")] = None,
) -> None:
    """Prediction RMSE at 1..10 s, crossing-order and gap-acceptance accuracy: learned (MLP_acc + MLP_gap)
    vs IDM + MLP_gap, with constant-velocity, arrival-order, majority-class and critical-gap baselines."""
    tracks = inputs_of(tracks_args, tracks_opt, "tracks tables", "--tracks")
    map_file = one_map(maps)
    models_dir = models or DEFAULT_MODELS
    check_inputs([*tracks, models_dir, *([route_model] if route_model else [])])
    check_output(output, force)
    from coopcli.evaluation.prediction_eval import EvalParams
    from coopcli.evaluation.report import EvalRun, closed_loop_lines, summary_lines, write_closed_loop, write_evaluation
    from coopcli.evaluation.run import acc_drivers, closed_loop, evaluate_route_modes, load_drivers
    from coopcli.labels.tracks import read_tracks_tables
    from coopcli.map.scenario_io import load_scenario

    try:
        params = EvalParams(horizon=horizon, known_routes=known_routes)
    except ValueError as e:
        raise UsageError(str(e), where="--horizon") from None
    scenario = load_scenario(map_file)
    drivers = load_drivers(models_dir)
    routes = None
    if route_model is not None:
        from coopcli.models.route_choice import load_route_model

        routes, _ = load_route_model(route_model)
    if acc_models:
        drivers = acc_drivers(acc_models, drivers)
    data = read_tracks_tables(tracks, scenario)  # each file checked on its own, errors name it
    with naming(tracks):
        with progress("evaluate", unit="scenes") as bar:
            res, other = evaluate_route_modes(data, scenario, drivers, params, both_routes, bar.stage, route_model=routes)
        cl = None
        if acc_models:
            with progress("closed loop", unit="scenes") as bar:
                cl = closed_loop(data, scenario, drivers, params, closed_loop_horizon, bar.stage)
    run = EvalRun(scenario.name, tuple(str(t) for t in tracks), str(models_dir), known_routes, horizon,
                  None if route_model is None else str(route_model))
    write_evaluation(res, other, run, output)
    lines = summary_lines(res, other, known_routes, list(drivers))
    if cl is not None:
        write_closed_loop(cl, output)
        lines += closed_loop_lines(cl, closed_loop_horizon)
    for line in lines:
        typer.echo(line)
