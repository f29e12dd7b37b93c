"""The `coop` command: one typer app; CoopError becomes one line on stderr and exit code 2."""

from __future__ import annotations

import sys

import typer

from coopcli.errors import CoopError

app = typer.Typer(
    name="coop",
    help="Cooperative maneuver planning for partially cooperative urban traffic.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help is plain text: rich markup would eat units [s] and extras 'coopcli[sumo]'
)

# Commands register themselves on `app` when their module is imported.
from coopcli.cli import demo, map_commands  # noqa: E402,F401
from coopcli.cli import learn_commands  # noqa: E402,F401
from coopcli.cli import sim_commands  # noqa: E402,F401
from coopcli.cli import dataset_commands  # noqa: E402,F401
from coopcli.cli import planner_commands  # noqa: E402,F401
from coopcli.cli import synth_commands  # noqa: E402,F401


def main() -> None:
    """Console entry point."""
    try:
        app(standalone_mode=True)
    except CoopError as e:
        print(f"coop: error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    # Run as `python -m coopcli.cli.main`, this file is `__main__`, a second copy whose `app` has no
    # commands (map_commands registers on `coopcli.cli.main.app`); run the real module's main.
    from coopcli.cli.main import main as _main

    _main()
