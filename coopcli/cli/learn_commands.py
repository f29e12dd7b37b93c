"""Learning commands: extract-labels, train gap|acc, evaluate-prediction."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.main import app
from coopcli.cli.options import check_output
from coopcli.errors import CoopError, UsageError
from coopcli.shipped import models_dir

DEFAULT_MODELS = models_dir()  # the shipped models (coopcli.shipped)

train_app = typer.Typer(help="Train the driver models (MLP_gap, MLP_acc) on extracted labels.", no_args_is_help=True)
app.add_typer(train_app, name="train")


class AccMethod(str, Enum):
    bc = "bc"
    rollout = "rollout"
    ppo = "ppo"
    gail = "gail"


class GapInputs(str, Enum):
    """MLP_gap input sets (`coopcli.models.protocol.GAP_INPUT_SETS`)."""

    follow_up = "follow-up"
    paper = "paper"


def _read_tracks(paths: list[Path]):
    import pandas as pd

    from coopcli.labels.tracks import TracksError

    frames = []
    for p in paths:
        if not p.is_file():
            raise TracksError("no such file", path=str(p))
        try:
            frames.append(pd.read_parquet(p))
        except Exception as e:  # pyarrow raises several types for a bad file
            raise TracksError(f"cannot read Parquet tracks table: {e}", path=str(p)) from None
    return pd.concat(frames, ignore_index=True)


def _progress():
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    TextColumn("{task.fields[info]}"), transient=True)


@app.command("extract-labels")
def extract_labels_cmd(
    tracks: Annotated[list[Path], typer.Argument(help="associated tracks tables (Parquet, from `coop import-dataset`)")],
    map_file: Annotated[Path, typer.Option("--map", help="scenario map JSON the tracks are associated with")],
    output: Annotated[Path, typer.Option("-o", "--output", help="labels folder to write")],
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Conflict events, precedence labels, gap-acceptance and acceleration samples (docs/labels.md)."""
    from coopcli.labels import extract_labels, write_labels
    from coopcli.map.scenario_io import load_scenario

    check_output(output, force)
    scenario = load_scenario(map_file)
    labels = extract_labels(_read_tracks(tracks), scenario)
    write_labels(labels, output)
    c = next(iter(labels.counts.values()))
    typer.echo(f"{output}: {scenario.kind.value}, {c['recordings']} recordings, {c['events']} events, "
               f"{c['precedence']} precedence, {c['gap']} gap, {c['acc']} acc samples")


def label_folders(paths: list[Path]) -> list[Path]:
    """Labels folders from a list of paths: a folder with gap.parquet is one; any other folder stands
    for every labels folder below it (sorted), so `coop train gap labels/` trains on all maps."""
    from coopcli.training.train_mlp import TrainingError

    out: list[Path] = []
    for p in paths:
        if (p / "gap.parquet").is_file() or not p.is_dir():
            out.append(p)
            continue
        found = sorted(q.parent for q in p.rglob("gap.parquet"))
        if not found:
            raise TrainingError("no labels folder (with gap.parquet) here or below", path=str(p))
        out.extend(found)
    return out


def _train(kind: str, labels: list[Path], output: Path, force: bool, epochs: int, seed: int,
           weight_decay: Optional[float] = None, per_decision: bool = False, inputs: str = GapInputs.follow_up.value,
           refit: Optional[bool] = None) -> None:
    from coopcli.training.train_mlp import TrainConfig, save_trained, train_acc, train_gap

    check_output(output, force)
    labels = label_folders(labels)
    cfg = TrainConfig(epochs=epochs, seed=seed, weight_decay=weight_decay, per_decision=per_decision,
                      gap_inputs=inputs, refit=refit)
    with _progress() as prog:
        task = prog.add_task(f"train MLP_{kind}", total=2 * epochs if cfg.refits(kind) else epochs, info="")

        def on_epoch(ep: int, n: int, loss: float) -> None:
            prog.update(task, completed=ep, total=n, info=f"loss {loss:.4f}")

        tr = (train_gap if kind == "gap" else train_acc)(labels, cfg, on_epoch)
    save_trained(tr, output)
    v = tr.meta["validation"]
    refitted = " (saved weights refitted on all recordings)" if tr.meta.get("refit") else ""
    if kind == "gap":
        typer.echo(f"{output}: MLP_gap ({tr.meta['inputs']} inputs){refitted}, validation accuracy {v['val_accuracy']:.3f} (constant {v['baseline_accuracy']:.3f}), "
                   f"BCE {v['val_bce']:.3f} (constant {v['baseline_bce']:.3f})")
    else:
        typer.echo(f"{output}: MLP_acc (bc){refitted}, validation RMSE {v['val_rmse']:.3f} m/s^2 (constant {v['baseline_rmse']:.3f})")


@train_app.command("gap")
def train_gap_cmd(
    labels: Annotated[list[Path], typer.Argument(help="labels folders (from `coop extract-labels`), or folders holding several")],
    output: Annotated[Path, typer.Option("-o", "--output", help="model folder to write")],
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 150,
    seed: Annotated[int, typer.Option(help="seed of the split, resampling and initialization")] = 0,
    weight_decay: Annotated[Optional[float], typer.Option(min=0.0, help="AdamW weight decay (default 0.1, for the recordings of one site; 0: plain Adam, better on many sites at once: docs/evaluation.md)")] = None,
    per_decision: Annotated[bool, typer.Option("--per-decision", help="every decision (recording, i, j, zone) weighs 1 in the loss, shared by its frames (default: every frame weighs 1)")] = False,
    inputs: Annotated[GapInputs, typer.Option(help="follow-up: the paper's four inputs and the follow-up flag (i's leader is inside the zone); paper: d_targ_i, v_i, d_stop_j, v_j only (docs/evaluation.md)")] = GapInputs.follow_up,
    refit: Annotated[bool, typer.Option(help="after validation, train the saved weights again on all recordings (--no-refit: keep the validated weights)")] = True,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Train MLP_gap (gap acceptance) on precedence-labelled gap samples."""
    _train("gap", labels, output, force, epochs, seed, weight_decay, per_decision, inputs.value, refit)


@train_app.command("acc")
def train_acc_cmd(
    labels: Annotated[list[Path], typer.Argument(help="labels folders (from `coop extract-labels`), or folders holding several")],
    output: Annotated[Path, typer.Option("-o", "--output", help="model folder to write")],
    method: Annotated[AccMethod, typer.Option(help="bc (behaviour cloning), rollout (bc, then a loss over 10 s rollouts along the recordings of --tracks/--map), ppo (closed-loop RL pre-training), gail (PPO + GAIL fine-tuning on the labels); ppo/gail need the [rl] extra")] = AccMethod.bc,
    epochs: Annotated[int, typer.Option(min=1, help="training epochs (bc)")] = 150,
    weight_decay: Annotated[Optional[float], typer.Option(min=0.0, help="bc: AdamW weight decay (default 0: plain Adam)")] = None,
    refit: Annotated[bool, typer.Option(help="bc: after validation, train the saved weights again on all recordings (default off)")] = False,
    seed: Annotated[int, typer.Option(help="seed of the split and initialization (ppo/gail: also of the environment)")] = 0,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
    init: Annotated[Optional[Path], typer.Option(help="ppo/gail: start from this MLP_acc model folder (gail: usually the ppo output)")] = None,
    steps: Annotated[int, typer.Option(min=1, help="ppo/gail: agent steps (vehicle-steps of 0.2 s)")] = 200_000,
    maps: Annotated[Optional[list[Path]], typer.Option("--maps", help="ppo/gail: scenario maps of the environment (default: every shipped maps/*.json)")] = None,
    gap_model: Annotated[Optional[Path], typer.Option("--gap", help="ppo/gail: MLP_gap folder for the gap decisions (default: shipped models/gap)")] = None,
    scenes_per_map: Annotated[int, typer.Option(min=1, help="ppo/gail: parallel scenes per map")] = 2,
    checkpoint_every: Annotated[int, typer.Option(min=0, help="ppo/gail: rollouts between checkpoints in OUTPUT/checkpoints (0: none)")] = 10,
    collision_penalty: Annotated[float, typer.Option(min=0.0, help="ppo/gail: reward penalty of a collision at fault (docs/training.md)")] = 100.0,
    violation_penalty: Annotated[float, typer.Option(min=0.0, help="ppo/gail: reward penalty of running a halt line the vehicle could stop at")] = 10.0,
    tracks: Annotated[Optional[list[Path]], typer.Option("--tracks", help="rollout: associated tracks tables the labels came from (Parquet); repeatable")] = None,
    map_files: Annotated[Optional[list[Path]], typer.Option("--map", help="rollout: scenario map of each --tracks (one for all, or one per --tracks in order)")] = None,
    rollout_epochs: Annotated[int, typer.Option(min=1, help="rollout: epochs of the rollout loss after the bc epochs")] = 15,
) -> None:
    """Train MLP_acc (acceleration): behaviour cloning on the acceleration samples, or closed-loop
    PPO / GAIL in the multi-agent environment over the maps (docs/training.md)."""
    if method is AccMethod.rollout:
        _train_rollout(labels, output, force, epochs, seed, tracks or [], map_files or [], rollout_epochs)
        return
    if method is not AccMethod.bc:
        _train_rl(method, labels, output, force, init, steps, maps, gap_model, scenes_per_map, checkpoint_every, seed,
                  collision_penalty, violation_penalty)
        return
    _train("acc", labels, output, force, epochs, seed, weight_decay, refit=refit)


@train_app.command("route")
def train_route_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="model folder to write")],
    tracks: Annotated[list[Path], typer.Option("--tracks", help="associated tracks tables (Parquet, from `coop import-dataset`); repeatable")],
    map_files: Annotated[list[Path], typer.Option("--map", help="scenario map of each --tracks (one for all, or one per --tracks in order)")],
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 100,
    seed: Annotated[int, typer.Option(help="seed of the split and initialization")] = 0,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Train the HDV route classifier (which route of its entry a vehicle drives, from lateral offset,
    heading, yaw rate and speed profile; `coop evaluate-prediction --route-model`)."""
    from coopcli.map.scenario_io import load_scenario
    from coopcli.models.route_choice import save_route_model
    from coopcli.training.route_training import RouteSamples, RouteTrainConfig, route_samples, train_route_classifier

    if len(map_files) not in (1, len(tracks)):
        raise UsageError("give one --map for all --tracks, or one per --tracks")
    check_output(output, force)
    maps = [load_scenario(m) for m in map_files]
    smp = RouteSamples.concat([route_samples(_read_tracks([t]), maps[k if len(maps) > 1 else 0], tag=str(k))
                               for k, t in enumerate(tracks)])
    with _progress() as prog:
        task = prog.add_task("train the route classifier", total=epochs, info="")
        model, meta = train_route_classifier(smp, RouteTrainConfig(epochs=epochs, seed=seed),
                                             lambda ep, n, loss: prog.update(task, completed=ep, info=f"loss {loss:.4f}"))
    meta["tracks"] = [str(t) for t in tracks]
    save_route_model(output, model, meta)
    v = meta["validation"]
    typer.echo(f"{output}: route classifier, validation accuracy {_fmt(v['classifier'])} (rule {_fmt(v['rule'])}) on "
               f"{v['samples']} samples; before the routes part {_fmt(v['classifier_undecided'])} (rule "
               f"{_fmt(v['rule_undecided'])}) on {v['undecided_samples']}")


def _train_rollout(labels: list[Path], output: Path, force: bool, epochs: int, seed: int, tracks: list[Path],
                   map_files: list[Path], rollout_epochs: int) -> None:
    from coopcli.map.scenario_io import load_scenario
    from coopcli.training.rollout_acc import RolloutConfig, train_rollout
    from coopcli.training.train_mlp import TrainConfig, save_trained

    if not tracks or len(map_files) not in (1, len(tracks)):
        raise UsageError("--method rollout needs --tracks (repeatable) and --map: one map, or one per --tracks")
    check_output(output, force)
    labels = label_folders(labels)
    maps = [load_scenario(m) for m in map_files]
    recordings = [(_read_tracks([t]), maps[k if len(maps) > 1 else 0]) for k, t in enumerate(tracks)]
    cfg = RolloutConfig(epochs=rollout_epochs, seed=seed, bc=TrainConfig(epochs=epochs, seed=seed))
    with _progress() as prog:
        task = prog.add_task("train MLP_acc (bc, then rollout)", total=epochs + rollout_epochs, info="")
        tr = train_rollout(labels, recordings, cfg,
                           lambda ep, n, loss: prog.update(task, completed=ep, total=n, info=f"loss {loss:.4f}"))
    save_trained(tr, output)
    r = tr.meta["rollout"]
    typer.echo(f"{output}: MLP_acc (rollout, epoch {r['epoch_kept']} kept; 0 = the bc start), validation RMSE@"
               f"{r['horizon']:g} s {r['val_rmse_end']:.2f} m (bc {r['val_rmse_end_bc']:.2f} m) over {r['egos_val']} "
               f"rollouts of {len(r['recordings_val'])} recordings")


def _train_rl(method: AccMethod, labels: list[Path], output: Path, force: bool, init: Optional[Path], steps: int,
              maps: Optional[list[Path]], gap_model: Optional[Path], scenes_per_map: int, checkpoint_every: int,
              seed: int, collision_penalty: float, violation_penalty: float) -> None:
    try:
        from coopcli.training import rl
    except ImportError as e:
        raise UsageError(f"--method {method.value} needs the [rl] extra (pip install 'coopcli[rl]'): {e}") from None
    from coopcli.map.scenario_io import load_scenario
    from coopcli.models.model_files import ModelFileError, load_model

    check_output(output, force)
    labels = label_folders(labels)
    map_files = maps or sorted((DEFAULT_MODELS.parent / "maps").glob("*.json"))
    scen = [load_scenario(p) for p in map_files]
    gap = load_model(gap_model or DEFAULT_MODELS / "gap")
    if gap.kind != "gap":
        raise ModelFileError("--gap must hold an MLP_gap", path=str(gap_model))
    init_model = None
    if init is not None:
        lm = load_model(init)
        if lm.kind != "acc":
            raise ModelFileError("--init must hold an MLP_acc", path=str(init))
        init_model = lm.model
    from coopcli.training.env import EnvConfig, RewardParams

    cfg = rl.PPOConfig(total_steps=steps, seed=seed, checkpoint_every=checkpoint_every)
    env_cfg = EnvConfig(reward=RewardParams(collision_penalty=collision_penalty, violation_penalty=violation_penalty))
    with _progress() as prog:
        task = prog.add_task(f"train MLP_acc ({method.value})", total=steps, info="")

        def on_rollout(done: int, total: int, info: dict) -> None:
            extra = f" D(exp) {info['d_expert']:.2f} D(pol) {info['d_policy']:.2f}" if "d_expert" in info else ""
            prog.update(task, completed=done, info=f"collisions/1k {info['collisions_per_1k_steps']:.2f} "
                                                   f"violations/1k {info['violations_per_1k_steps']:.2f} "
                                                   f"speed {info['mean_speed_reward']:.3f}{extra}")

        meta = rl.run_training(labels, scen, gap.model, output, gail=method is AccMethod.gail, init=init_model,
                               cfg=cfg, scenes_per_map=scenes_per_map, env_cfg=env_cfg, on_rollout=on_rollout)
    tr = meta.get("training", {})
    typer.echo(f"{output}: MLP_acc ({meta['method']}), {steps} agent steps on {len(scen)} maps; last rollout: "
               f"{tr.get('collisions_per_1k_steps', float('nan')):.2f} collisions at fault per 1000 steps, "
               f"speed reward {tr.get('mean_speed_reward', float('nan')):.3f}")


def load_drivers(model_dir: Path) -> dict:
    """{"learned": MLP_acc + MLP_gap, "idm": IDM + MLP_gap} from a folder holding gap/ and acc/."""
    from coopcli.models.idm import IDM
    from coopcli.models.model_files import ModelFileError, load_model
    from coopcli.models.protocol import Driver

    gap = load_model(model_dir / "gap")
    acc = load_model(model_dir / "acc")
    if gap.kind != "gap" or acc.kind != "acc":
        raise ModelFileError("gap/ must hold an MLP_gap and acc/ an MLP_acc", path=str(model_dir))
    return {"learned": Driver(acc.model, gap.model), "idm": Driver(IDM(), gap.model)}


def _acc_drivers(specs: list[str], base: dict) -> dict:
    """{"idm": ..., NAME: MLP_acc of DIR + the base MLP_gap} from NAME=DIR specs."""
    from coopcli.models.model_files import ModelFileError, load_model
    from coopcli.models.protocol import Driver

    gap = base["idm"].gap
    out = {"idm": base["idm"]}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise UsageError(f"--acc takes NAME=DIR, got {spec!r}")
        m = load_model(Path(path))
        if m.kind != "acc":
            raise ModelFileError("--acc needs an MLP_acc folder", path=path)
        out[name] = Driver(m.model, gap)
    return out


def _fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and x != x) else f"{x:.3f}"


ROUTE_MODES = {
    False: "assumed routes: the predictor does not know an HDV's route and drives it on its entry's most "
           "conflicting route (DESIGN.md; the default)",
    True: "known routes (`--known-routes`): the predictor drives every vehicle on its observed route",
}


def _route_modes_md(res, other, known_routes: bool) -> list[str]:
    """report.md section: crossing order and RMSE@10 s of each predictor in both route modes."""
    from coopcli.evaluation.prediction_eval import OVERALL

    first, second = ("known", "assumed") if known_routes else ("assumed", "known")
    a, b = res.rmse_at_seconds(), other.rmse_at_seconds()
    h = int(a["horizon_s"].max()) if len(a) else 0  # the longest whole-second horizon
    lines = ["", "## Both route modes (`--both-routes`)", "",
             f"| model | crossing order, {first} | crossing order, {second} | RMSE@{h} s {first} [m] | RMSE@{h} s {second} [m] |",
             "|---|---|---|---|---|"]
    r1 = a[a["horizon_s"] == h].set_index("model")["rmse_m"]
    r2 = b[b["horizon_s"] == h].set_index("model")["rmse_m"]
    for m, d in res.summary[OVERALL].items():
        o2 = other.summary[OVERALL].get(m, {}).get("crossing_order_accuracy")
        if d["crossing_order_accuracy"] is None and o2 is None and m not in r1.index:
            continue
        lines.append(f"| {m} | {_fmt(d['crossing_order_accuracy'])} | {_fmt(o2)} | {_fmt(r1.get(m))} | {_fmt(r2.get(m))} |")
    lines.append("")
    lines.append("Baselines do not use routes (cv, arrival order): their columns agree. Gap acceptance is the same in "
                 "both modes (it uses the labels, not the predictor's routes).")
    return lines


def _markdown(res, scenario_name: str, tracks: list[Path], models_dir: Path, known_routes: bool = False,
              other=None) -> str:
    """report.md: RMSE at 1..10 s, crossing-order and gap-acceptance accuracy (overall and per
    recording), the paper's figures beside ours; which route mode was used; with `other` (the
    result of the other route mode) both side by side."""
    from coopcli.evaluation.order_report import crossing_order_md
    from coopcli.evaluation.prediction_eval import PAPER

    rm = res.rmse_at_seconds().pivot(index="horizon_s", columns="model", values="rmse_m")
    cols = [c for c in ("learned", "idm", "cv") if c in rm.columns]
    pap = {t: (PAPER["inD"]["learned"][i], PAPER["inD"]["idm"][i]) for i, t in enumerate((2, 4, 6, 8, 10))}
    lines = [f"# Prediction evaluation: {scenario_name}", "",
             f"Tracks: {', '.join(str(t) for t in tracks)}; models: {models_dir}; {res.n_scenes} scenes.", "",
             f"Routes: {ROUTE_MODES[known_routes]}.", "",
             "## Position RMSE [m]", "",
             "| horizon [s] | " + " | ".join(cols) + " | paper inD ours | paper inD IDM | paper openDD ours | paper openDD IDM |",
             "|---|" + "---|" * (len(cols) + 4)]
    for h, row in rm.iterrows():
        pl, pi = pap.get(int(h), (None, None))
        od = (PAPER["openDD"]["learned"][4], PAPER["openDD"]["idm"][4]) if int(h) == 10 else (None, None)
        lines.append(f"| {h} | " + " | ".join(f"{row[c]:.2f}" for c in cols) + " | "
                     + " | ".join("-" if v is None else f"{v:.1f}" for v in (pl, pi, *od)) + " |")
    lines += ["", "## Crossing order and gap acceptance", "",
              "| recording | model | crossing order (per pair) | gap acceptance | scenes | order scenes | gap samples |",
              "|---|---|---|---|---|---|---|"]
    for rec, models in res.summary.items():
        for m, d in models.items():
            lines.append(f"| {rec} | {m} | {_fmt(d['crossing_order_accuracy'])} | {_fmt(d['gap_acceptance_accuracy'])} | "
                         f"{d['scenes']} | {d['order_scenes']} | {d['gap_samples']} |")
    lines += ["", f"Paper: crossing order correct in {PAPER['inD']['order_accuracy']:.1%} of inD and "
              f"{PAPER['openDD']['order_accuracy']:.1%} of openDD scenes (MLP_gap in both models).", ""]
    lines += crossing_order_md(res.summary)
    if other is not None:
        lines += _route_modes_md(res, other, known_routes)
    return "\n".join(lines)


@app.command("evaluate-prediction")
def evaluate_prediction_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="folder for rmse.csv, summary.json, report.md, rmse.png, ...")],
    map_file: Annotated[Path, typer.Option("--map", help="scenario map JSON the tracks are associated with")],
    tracks_args: Annotated[Optional[list[Path]], typer.Argument(help="associated tracks tables (Parquet; same as --tracks)", show_default=False)] = None,
    tracks_opt: Annotated[Optional[list[Path]], typer.Option("--tracks", help="associated tracks table (Parquet, from `coop import-dataset`); repeatable")] = None,
    model: Annotated[Optional[Path], typer.Option("--models", "--model", help="folder with gap/ and acc/ model folders (default: shipped models/)")] = None,
    known_routes: Annotated[bool, typer.Option(help="give the predictor every vehicle's observed route")] = False,
    both_routes: Annotated[bool, typer.Option(help="also evaluate in the other route mode: both side by side in report.md, its summary in summary_known_routes.json (or summary_assumed_routes.json)")] = False,
    horizon: Annotated[float, typer.Option(help="prediction horizon [s]")] = 10.0,
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
    acc_models: Annotated[Optional[list[str]], typer.Option("--acc", help="NAME=DIR: compare this MLP_acc (with the MLP_gap of --models) instead of `learned`; repeatable (e.g. bc=..., ppo=..., ppo+gail=...); adds closed-loop measures (closed_loop.json)")] = None,
    closed_loop_horizon: Annotated[float, typer.Option(help="closed-loop rollout length [s] (with --acc)")] = 20.0,
    route_model: Annotated[Optional[Path], typer.Option(help="route classifier folder (`coop train route`): HDVs are predicted on the route it finds most likely instead of the most conflicting one")] = None,
) -> None:
    """Prediction RMSE at 1..10 s, crossing-order and gap-acceptance accuracy: learned (MLP_acc + MLP_gap)
    vs IDM + MLP_gap, with constant-velocity, arrival-order, majority-class and critical-gap baselines."""
    from coopcli.evaluation.plot import plot_rmse_curves
    from coopcli.evaluation.prediction_eval import OVERALL, PAPER, EvalParams, evaluate_prediction
    from coopcli.fileio import atomic_write, atomic_write_text
    from coopcli.map.scenario_io import load_scenario

    tracks = [*(tracks_args or []), *(tracks_opt or [])]
    if not tracks:
        raise UsageError("give the tracks tables: --tracks TRACKS (repeatable) or as arguments")
    check_output(output, force)
    try:
        params = EvalParams(horizon=horizon, known_routes=known_routes)
    except ValueError as e:
        raise UsageError(str(e)) from None
    scenario = load_scenario(map_file)
    models_dir = model or DEFAULT_MODELS
    drivers = load_drivers(models_dir)
    routes = None
    if route_model is not None:
        from coopcli.models.route_choice import load_route_model

        routes, _ = load_route_model(route_model)
    if acc_models:
        drivers = _acc_drivers(acc_models, drivers)
    data = _read_tracks(tracks)
    with _progress() as prog:
        task = prog.add_task("evaluate", total=None, info="")

        def on_scene(done: int, total: int) -> None:
            prog.update(task, completed=done, total=total)

        gap = None
        if both_routes:  # extracted once for both modes (the gap samples do not depend on the routes mode)
            from coopcli.labels.extract import extract_labels

            gap = extract_labels(data, scenario).gap
        res = evaluate_prediction(data, scenario, drivers, params, on_scene, gap_samples=gap, route_model=routes)
        other = None
        if both_routes and res.n_scenes:
            from dataclasses import replace

            task2 = prog.add_task("evaluate, " + ("assumed" if known_routes else "known") + " routes", total=None, info="")
            other = evaluate_prediction(data, scenario, drivers, replace(params, known_routes=not known_routes),
                                        lambda d, n: prog.update(task2, completed=d, total=n), gap_samples=gap,
                                        route_model=routes)
    if res.n_scenes == 0:
        raise CoopError("no scene to evaluate in the tracks")
    table = res.table
    output.mkdir(parents=True, exist_ok=True)
    rm = res.rmse_at_seconds()
    atomic_write(output / "rmse.csv", lambda tmp: rm.to_csv(tmp, index=False, float_format="%.4f"))
    rb = res.by_recording[res.by_recording["recording_id"] != OVERALL]
    atomic_write(output / "rmse_by_recording.csv", lambda tmp: rb.to_csv(tmp, index=False, float_format="%.4f"))
    atomic_write(output / "table.csv", lambda tmp: table.to_csv(tmp, index=False, float_format="%.4f"))
    atomic_write(output / "curve.csv", lambda tmp: res.curve.to_csv(tmp, index=False, float_format="%.4f"))
    atomic_write_text(output / "summary.json", json.dumps(res.summary[OVERALL], indent=2) + "\n")
    atomic_write_text(output / "summary_by_recording.json", json.dumps(res.summary, indent=2) + "\n")
    doc = {"map": scenario.name, "tracks": [str(t) for t in tracks], "known_routes": known_routes,
           "horizon": horizon, "models": str(models_dir), "results": table.to_dict(orient="records"),
           "route_model": None if route_model is None else str(route_model),
           "paper": PAPER}
    atomic_write_text(output / "table.json", json.dumps(doc, indent=2, default=float) + "\n")
    atomic_write_text(output / "report.md", _markdown(res, scenario.name, tracks, models_dir, known_routes, other))
    if other is not None:
        name = "summary_assumed_routes.json" if known_routes else "summary_known_routes.json"
        atomic_write_text(output / name, json.dumps(other.summary[OVERALL], indent=2) + "\n")
    plot_rmse_curves(res.curve, output / "rmse.png", f"{scenario.name}: {res.n_scenes} scenes")
    summ = res.summary[OVERALL]
    typer.echo(f"routes: {ROUTE_MODES[known_routes].split(':')[0]}")
    for r in table.to_dict(orient="records"):
        o = summ.get(r["model"], {}).get("crossing_order_accuracy")
        o_s = summ.get(r["model"], {}).get("crossing_order_scene_accuracy")
        typer.echo(f"{r['model']}: RMSE@2/4/6/8/10 s " + "/".join(f"{r[f'rmse_{t}s']:.1f}" for t in (2, 4, 6, 8, 10))
                   + f" m, crossing order {_fmt(o)} per pair ({r['n_order_pairs']} pairs), {_fmt(o_s)} per scene "
                   f"({r['n_order_scenes']} scenes)")
    base = {m: summ[m][k] for m, k in (("arrival_order", "crossing_order_accuracy"), ("majority_class", "gap_acceptance_accuracy"),
                                         ("critical_gap", "gap_acceptance_accuracy")) if m in summ}
    g = summ.get("learned", {}).get("gap_acceptance_accuracy")
    if acc_models:
        from coopcli.evaluation.closed_loop import closed_loop_eval

        with _progress() as prog:
            task = prog.add_task("closed loop", total=None, info="")
            cl = closed_loop_eval(data, scenario, {k: d for k, d in drivers.items()}, params, closed_loop_horizon,
                                  lambda d, n: prog.update(task, completed=d, total=n))
        atomic_write_text(output / "closed_loop.json", json.dumps(cl, indent=2) + "\n")
        for m, d in cl.items():
            typer.echo(f"{m}: closed loop {closed_loop_horizon:g} s: collisions in {d['collision_rate']:.1%} of "
                       f"{d['scenes']} scenes, outside [0, 1.1 v_max] {d['share_outside_speed_range']:.2%}, "
                       f"mean |v - v_max| {d['mean_abs_v_minus_vmax']:.2f} m/s")
    typer.echo(f"gap acceptance: MLP_gap {_fmt(g)}, majority class {_fmt(base.get('majority_class'))}, critical gap "
               f"{_fmt(base.get('critical_gap'))} ({summ.get('learned', {}).get('gap_samples', 0)} samples); "
               f"crossing order arrival-order baseline {_fmt(base.get('arrival_order'))} per pair")
    if other is not None:
        osum = other.summary[OVERALL]
        typer.echo(f"{ROUTE_MODES[not known_routes].split(':')[0].split(' (')[0]}: crossing order "
                   + ", ".join(f"{m} {_fmt(osum[m]['crossing_order_accuracy'])}" for m in drivers if m in osum))
