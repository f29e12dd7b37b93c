"""Sweeps: scenarios x planners x CAV shares x seeds, run in parallel into a resumable SQLite store."""

from coopcli.experiments.errors import BackendUnavailableError, SimulatorUnavailableError, SweepError
from coopcli.experiments.runner import RunResult, RunTask, SweepSummary, execute_run, run_sweep, validate_sweep
from coopcli.experiments.spec import RunKey, SweepSpec, expand, load_spec_file, parse_floats, parse_ints
from coopcli.experiments.store import ResultsStore

__all__ = [
    "BackendUnavailableError",
    "ResultsStore",
    "RunKey",
    "RunResult",
    "RunTask",
    "SimulatorUnavailableError",
    "SweepError",
    "SweepSpec",
    "SweepSummary",
    "execute_run",
    "expand",
    "load_spec_file",
    "parse_floats",
    "parse_ints",
    "run_sweep",
    "validate_sweep",
]
