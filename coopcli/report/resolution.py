"""The resolution of map pictures: default and accepted range (no plotting imports, so the CLI can
check `--dpi` before loading matplotlib)."""

from __future__ import annotations

from coopcli.errors import UsageError

DPI = 150  # [dots per inch] of a PNG
DPI_RANGE = (20, 1200)  # [dots per inch] accepted


def check_dpi(dpi: int) -> None:
    """A resolution outside DPI_RANGE is a usage error (matplotlib would raise deep inside)."""
    if not DPI_RANGE[0] <= dpi <= DPI_RANGE[1]:
        raise UsageError(f"must be in [{DPI_RANGE[0]}, {DPI_RANGE[1]}] dots per inch, got {dpi}", where="--dpi")
