"""Shared test options: slow end-to-end tests run only with --runslow (CI runs the short suite)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import os

import pytest
from hypothesis import settings

# Property tests draw the same examples on every machine and run (a clean clone's CI does not pass or
# fail by luck); `HYPOTHESIS_PROFILE=explore make test` draws fresh ones to hunt for new failures.
settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

REPO = Path(__file__).resolve().parents[1]
SHARED_MAPS = REPO.parent / "shared" / "maps"


def one_error_line(res: subprocess.CompletedProcess[str], *fragments: str) -> str:
    """The one `coop: error: ...` line of a failed command (exit 2), holding every fragment."""
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("coop: error: "), res.stderr
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False, help="run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
