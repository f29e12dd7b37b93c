"""Errors of sweeps (all `CoopError`: one line on stderr and exit code 2 at the CLI)."""

from __future__ import annotations

from coopcli.errors import CoopError


class SweepError(CoopError):
    """A sweep spec or results store that cannot be used."""


class BackendUnavailableError(CoopError):
    """A parallel backend (dask, ray) that is not installed or cannot connect."""


class SimulatorUnavailableError(CoopError):
    """A simulator that is not installed (SUMO for `--simulator sumo`)."""
