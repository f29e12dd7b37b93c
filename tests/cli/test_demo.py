"""`coop demo` runs end to end on shipped defaults (slow: about a minute; `make test-all`)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
def test_demo_writes_maps_a_sweep_report_and_an_animation(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = subprocess.run([sys.executable, "-m", "coopcli.cli.main", "demo", "-o", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for name in ("main-road.json", "roundabout-4.png", "results.sqlite", "report/report.md", "roundabout-4-fifo.gif"):
        assert (out / name).exists(), name
    assert "36 runs ok, 0 failed" in done.stdout
