"""Sweeps: scenarios x planners x CAV shares x seeds, run in parallel into a resumable SQLite store.

The names below are loaded on first use (PEP 562), so that importing a light module of the package
(`coopcli.experiments.spec`, which the CLI uses to check options) does not load numpy and pandas."""

from __future__ import annotations

from importlib import import_module
from typing import Any

_MODULE_OF = {
    "BackendUnavailableError": "errors",
    "SimulatorUnavailableError": "errors",
    "SweepError": "errors",
    "RunResult": "runner",
    "RunTask": "runner",
    "SweepSummary": "runner",
    "execute_run": "runner",
    "run_sweep": "runner",
    "validate_sweep": "runner",
    "RunKey": "spec",
    "SweepSpec": "spec",
    "expand": "spec",
    "load_spec_file": "spec",
    "parse_floats": "spec",
    "parse_ints": "spec",
    "ResultsStore": "store",
}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'coopcli.experiments' has no attribute {name!r}")
    return getattr(import_module(f"coopcli.experiments.{module}"), name)
