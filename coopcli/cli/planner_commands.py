"""Planner commands: generate-urgency-data and train urgency (MLP_urg for HEUR)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from coopcli.cli.choices import UrgencyRows
from coopcli.cli.options import (DEFAULT_JOBS, check_inputs, check_output, force_option, jobs_option, map_paths, maps_option,
                                 naming, output_option, seed_option)
from coopcli.cli.progress import progress
from coopcli.errors import UsageError
from coopcli.shipped import shipped_maps


def generate_urgency_data_cmd(
    output: Annotated[Path, output_option("data folder of Parquet parts (one per run); an existing one is resumed")],
    maps: Annotated[Optional[list[str]], maps_option("scenario maps; repeatable, globs allowed (default: the shipped maps)")] = None,
    runs: Annotated[int, typer.Option(min=1, help="runs (paper: 2000)")] = 8,
    duration: Annotated[float, typer.Option(help="simulated time per run [s] (paper: 120)")] = 30.0,
    n_vehicles: Annotated[int, typer.Option(min=2, help="CAVs in the scene")] = 10,
    horizon: Annotated[float, typer.Option(help="label prediction horizon [s]")] = 10.0,
    seed: Annotated[int, seed_option("seed of the map draw, the traffic and the pair draws")] = 0,
    jobs: Annotated[int, jobs_option()] = DEFAULT_JOBS,
) -> None:
    """Pairwise urgency labels u_i - u_j = -L(ij) + L(ji) from FIFO runs of 10 CAVs (docs/planners.md)."""
    paths = map_paths(maps) if maps else shipped_maps()
    from coopcli.experiments.urgency_data import UrgencyDataConfig, generate_urgency_data

    try:
        cfg = UrgencyDataConfig(runs=runs, duration=duration, n_vehicles=n_vehicles, horizon=horizon, seed=seed)
    except ValueError as e:
        raise UsageError(str(e), where="coop generate-urgency-data") from None
    with progress("urgency data", total=runs, unit="runs") as bar:
        res = generate_urgency_data(paths, output, cfg, jobs=jobs, on_run=bar.update)
    typer.echo(f"{output}: {res['runs']} runs ({res['skipped']} already there), {res['rows']} new rows")


def train_urgency_cmd(
    data: Annotated[list[Path], typer.Argument(help="urgency data folders (from `coop generate-urgency-data`)")],
    output: Annotated[Path, output_option("model folder to write")],
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 200,
    seed: Annotated[int, seed_option("seed of the split and initialization")] = 0,
    rows: Annotated[UrgencyRows, typer.Option(help="any: rows with at least one feasible order; both: both feasible")] = UrgencyRows.any,
    infeasible_margin: Annotated[float, typer.Option(
        help="[s] a row with one feasible order has its target moved to favour it by at least this")] = 1.0,
    note: Annotated[str, typer.Option(help="free text stored in model.json (e.g. what the data is)")] = "",
    held_out: Annotated[Optional[list[Path]], typer.Option(
        "--held-out", metavar="<path>",
        help="urgency data of other runs (e.g. another seed's), only measured: model.json's held_out; repeatable")] = None,
    force: Annotated[bool, force_option()] = False,
) -> None:
    """Train MLP_urg (HEUR's urgency) on the pairwise target u(x_i) - u(x_j)."""
    held_out = held_out or []
    check_inputs([*data, *held_out], "urgency data folder")
    shared = {p.resolve() for p in data} & {p.resolve() for p in held_out}
    if shared:
        raise UsageError("held-out data is also training data", path=str(min(shared)), where="coop train urgency")
    check_output(output, force)
    from coopcli.experiments.urgency_data import read_urgency_data
    from coopcli.training.urgency import UrgencyTrainConfig, train_urgency
    from coopcli.planning.urgency import save_urgency_model

    try:
        cfg = UrgencyTrainConfig(epochs=epochs, seed=seed, rows=rows.value, infeasible_margin=infeasible_margin)
    except ValueError as e:
        raise UsageError(str(e), where="coop train urgency") from None
    with naming(data):
        df = read_urgency_data(data)
        held = read_urgency_data(held_out) if held_out else None
        with progress("train MLP_urg", total=epochs, unit="epochs") as bar:
            net, meta = train_urgency(df, cfg, lambda ep, n, loss: bar.update(ep, info=f"loss {loss:.4f}"), held)
    meta["data"] = [str(d) for d in data]
    if held_out:
        meta["held_out"]["data"] = [str(d) for d in held_out]
    if note:
        meta["data_note"] = note
    save_urgency_model(output, net, meta)
    typer.echo(f"{output}: MLP_urg, {_metrics_line('validation', meta['validation'])}")
    if held_out:
        h = meta["held_out"]
        typer.echo(f"{output}: MLP_urg, {_metrics_line('held-out', h)}; "
                   f"{_metrics_line('both orders feasible:', h['both_feasible'])}")


def _metrics_line(name: str, m: dict) -> str:
    def fmt(x: float | None) -> str:
        return "n/a" if x is None else f"{x:.3f}"

    if not m:
        return f"{name} no rows"
    return (f"{name} MSE {m['mse']:.3f} s^2 (zero {m['baseline_mse']:.3f}), order accuracy {fmt(m['order_accuracy'])} "
            f"(arrival order {fmt(m['arrival_order_accuracy'])}) on {m['rows']} rows")
