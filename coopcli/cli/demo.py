"""`coop demo`: the end-to-end job of `make demo` (the workflow is `coopcli.report.demo`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from coopcli.cli.options import check_output, force_option, output_option
from coopcli.cli.progress import progress

UNITS = {"scenes": "scenes", "sweep": "runs"}  # of the stages of `coopcli.report.demo.run_demo`


def demo_cmd(
    output: Annotated[Path, output_option("folder for the demo's files")] = Path("demo-output"),
    force: Annotated[bool, force_option("overwrite an existing demo folder's files")] = False,
) -> None:
    """Generate, import and draw scenes; simulate a small sweep; write its report and one animation (~1 min)."""
    check_output(output, force)
    from coopcli.report.demo import run_demo

    with progress("demo: scenes", unit="scenes") as bar:
        run_demo(output, typer.echo,
                 lambda stage, done, total: bar.stage(f"demo: {stage}", done, total, UNITS.get(stage, "steps")))
