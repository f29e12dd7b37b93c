"""Comparing two SimRuns field by field (the tests that require identical runs)."""

from __future__ import annotations

import dataclasses

import numpy as np

MEASURED = ("cycle_ms", "cycle_overrun")  # the planner's wall-clock run times differ between any two runs


def run_differences(a, b, skip: tuple[str, ...] = MEASURED) -> list[str]:
    """The SimRun fields (but `skip`) in which a and b differ: arrays element by element (NaN equal to NaN)."""
    out = []
    for f in dataclasses.fields(a):
        if f.name in skip:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            same = x.shape == y.shape and (np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y))
        else:
            same = x == y
        if not same:
            out.append(f.name)
    return out
