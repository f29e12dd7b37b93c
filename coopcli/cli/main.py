"""The `coop` command: the typer app, every command registered here explicitly, and the edge where
every error becomes one line `coop: error: ...` on stderr with exit code 2.

Command modules hold plain functions and import only typer and the standard library at module level
(the library is imported inside each command, after its options are checked), so `coop --help` and a
bad argument answer without loading numpy, pandas, matplotlib or torch.
"""

from __future__ import annotations

import sys
from typing import Annotated, Optional

import typer

from coopcli.cli import dataset_commands, demo, learn_commands, map_commands, planner_commands, sim_commands, synth_commands
from coopcli.cli.error_lines import run_app

HELP = "Cooperative maneuver planning for partially cooperative urban traffic."


def _version(value: bool) -> None:
    if value:
        from coopcli import __version__

        typer.echo(f"coop {__version__}")
        raise typer.Exit()


def _root(
    version: Annotated[Optional[bool], typer.Option("--version", callback=_version, is_eager=True,
                                                    help="print the version and exit")] = None,
) -> None:
    """Cooperative maneuver planning for partially cooperative urban traffic."""


def build_app() -> typer.Typer:
    """The `coop` app with every command."""
    # rich_markup_mode=None: help is plain text (rich markup would eat units [s] and extras 'coopcli[sumo]')
    settings = dict(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False, rich_markup_mode=None)
    root = typer.Typer(name="coop", help=HELP, **settings)
    root.callback()(_root)
    train = typer.Typer(help="Train the driver models (MLP_gap, MLP_acc) and HEUR's urgency (MLP_urg).", **settings)
    commands = [
        (root, "import-map", map_commands.import_map_cmd),
        (root, "show-map", map_commands.show_map_cmd),
        (root, "generate-map", map_commands.generate_map_cmd),
        (root, "import-dataset", dataset_commands.import_dataset_cmd),
        (root, "synth-dataset", synth_commands.synth_dataset_cmd),
        (root, "extract-labels", learn_commands.extract_labels_cmd),
        (train, "gap", learn_commands.train_gap_cmd),
        (train, "acc", learn_commands.train_acc_cmd),
        (train, "urgency", planner_commands.train_urgency_cmd),
        (train, "route", learn_commands.train_route_cmd),
        (root, "evaluate-prediction", learn_commands.evaluate_prediction_cmd),
        (root, "generate-urgency-data", planner_commands.generate_urgency_data_cmd),
        (root, "simulate", sim_commands.simulate_cmd),
        (root, "report", sim_commands.report_cmd),
        (root, "render", sim_commands.render_cmd),
        (root, "demo", demo.demo_cmd),
    ]
    for parent, name, fn in commands:
        parent.command(name)(fn)
    root.add_typer(train, name="train")
    return root


app = build_app()


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run `coop ARGV` and exit with its code (2 and one stderr line on bad input)."""
    sys.exit(run_app(app, sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    main()
