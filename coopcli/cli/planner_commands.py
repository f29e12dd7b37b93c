"""Planner commands: generate-urgency-data and train urgency (MLP_urg for HEUR)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.learn_commands import _progress, train_app
from coopcli.cli.main import app
from coopcli.cli.options import check_output
from coopcli.errors import UsageError
from coopcli.shipped import shipped_maps


@app.command("generate-urgency-data")
def generate_urgency_data_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="data folder of Parquet parts (one per run); an existing one is resumed")],
    maps: Annotated[Optional[str], typer.Option(help="glob of scenario maps, e.g. 'maps/*.json' (default: the shipped maps)")] = None,
    runs: Annotated[int, typer.Option(min=1, help="runs (paper: 2000)")] = 8,
    duration: Annotated[float, typer.Option(help="simulated time per run [s] (paper: 120)")] = 30.0,
    n_vehicles: Annotated[int, typer.Option(min=2, help="CAVs in the scene")] = 10,
    horizon: Annotated[float, typer.Option(help="label prediction horizon [s]")] = 10.0,
    seed: Annotated[int, typer.Option(help="seed of the map draw, the traffic and the pair draws")] = 0,
    jobs: Annotated[int, typer.Option(help="parallel runs (-1: all cores)")] = 1,
) -> None:
    """Pairwise urgency labels u_i - u_j = -L(ij) + L(ji) from FIFO runs of 10 CAVs (docs/planners.md)."""
    from coopcli.experiments.spec import expand_map_globs
    from coopcli.experiments.urgency_data import UrgencyDataConfig, generate_urgency_data

    try:
        cfg = UrgencyDataConfig(runs=runs, duration=duration, n_vehicles=n_vehicles, horizon=horizon, seed=seed)
    except ValueError as e:
        raise UsageError(str(e)) from None
    paths = [Path(p) for p in expand_map_globs([maps])] if maps is not None else shipped_maps()
    with _progress() as prog:
        task = prog.add_task("urgency data", total=runs, info="")
        res = generate_urgency_data(paths, output, cfg, jobs=jobs,
                                    on_run=lambda done, total: prog.update(task, completed=done, total=total))
    typer.echo(f"{output}: {res['runs']} runs ({res['skipped']} already there), {res['rows']} new rows")


@train_app.command("urgency")
def train_urgency_cmd(
    data: Annotated[list[Path], typer.Argument(help="urgency data folders (from `coop generate-urgency-data`)")],
    output: Annotated[Path, typer.Option("-o", "--output", help="model folder to write")],
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 200,
    seed: Annotated[int, typer.Option(help="seed of the split and initialization")] = 0,
    rows: Annotated[str, typer.Option(help="any: rows with at least one feasible order; both: both feasible")] = "any",
    note: Annotated[str, typer.Option(help="free text stored in model.json (e.g. what the data is)")] = "",
    force: Annotated[bool, typer.Option(help="overwrite an existing output")] = False,
) -> None:
    """Train MLP_urg (HEUR's urgency) on the pairwise target u(x_i) - u(x_j)."""
    from coopcli.experiments.urgency_data import read_urgency_data
    from coopcli.training.urgency import UrgencyTrainConfig, train_urgency
    from coopcli.planning.urgency import save_urgency_model

    check_output(output, force)
    try:
        cfg = UrgencyTrainConfig(epochs=epochs, seed=seed, rows=rows)
    except ValueError as e:
        raise UsageError(str(e)) from None
    df = read_urgency_data(data)
    with _progress() as prog:
        task = prog.add_task("train MLP_urg", total=epochs, info="")
        net, meta = train_urgency(df, cfg, lambda ep, n, loss: prog.update(task, completed=ep, info=f"loss {loss:.4f}"))
    meta["data"] = [str(d) for d in data]
    if note:
        meta["data_note"] = note
    save_urgency_model(output, net, meta)
    v = meta["validation"]
    acc = v.get("order_accuracy")
    typer.echo(f"{output}: MLP_urg, validation MSE {v['mse']:.3f} s^2 (zero {v['baseline_mse']:.3f}), "
               f"order accuracy {acc if acc is None else f'{acc:.3f}'} on {v['rows']} rows")
