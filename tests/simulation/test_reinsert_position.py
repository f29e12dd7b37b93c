"""Where a vehicle is reinserted (`reinsert_position`, the one search the simulator's scan runs too):
the first spot from the rule's start back in steps whose gaps the numpy reference (`gap_ok_numpy`)
calls safe."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.simulation.scenario_sampling import first_stop, gap_ok_numpy, reinsert_position
from coopcli.simulation.simulate import scene_index
from tests.conftest import REPO

MAPS = ["main-road.json", "real/ind/bendplatz.json"]


@pytest.mark.parametrize("name", MAPS)
def test_reinsertion_is_the_first_safe_spot_from_the_rules_start(name):
    """The start is the front `before` before the first stop line, or the route's start where that
    lies before it; every spot passed on the way back (1 m or 2.5 m steps) has an unsafe gap; None
    only when no spot down to the route's start is safe."""
    idx = scene_index(load_scenario(REPO / "maps" / name))
    rng = np.random.default_rng(5)
    seen = {"start": 0, "moved back": 0, "none": 0}
    for _ in range(200):
        k = int(rng.integers(0, 8))
        r = int(rng.integers(0, idx.n_routes))
        routes = rng.integers(0, idx.n_routes, k)
        ss = rng.uniform(0.0, 60.0, k)
        vs, hls = rng.uniform(0.0, 12.0, k), rng.choice([2.25, 6.0], k)
        v, hl = float(rng.uniform(0.0, 12.0)), float(rng.choice([2.25, 6.0]))
        before, step = float(rng.choice([10.0, 45.0])), float(rng.choice([1.0, 2.5]))
        got = reinsert_position(idx, r, v, hl, before, routes, ss, vs, hls, step)
        start = max(float(first_stop(idx)[r]) - before - hl, hl)
        spots = start - step * np.arange(int((start - hl) // step) + 1)  # = stepping back: exact at 1 m, 2.5 m
        safe = [gap_ok_numpy(idx, r, float(x), v, hl, routes, ss, vs, hls) for x in spots]
        if not any(safe):
            assert got is None
            seen["none"] += 1
        else:
            assert got == spots[safe.index(True)]
            seen["start" if got == start else "moved back"] += 1
    assert min(seen.values()) > 0, seen  # every outcome occurred
