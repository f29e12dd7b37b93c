"""The spawn / reinsertion gap test: the compiled `gap_ok` is its numpy reference, case by case."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.simulation.scenario_sampling import gap_ok, gap_ok_numpy
from coopcli.simulation.simulate import scene_index
from tests.conftest import REPO

MAPS = ["main-road.json", "narrowing.json", "real/ind/bendplatz.json", "real/opendd/rdb3.json"]


@pytest.mark.parametrize("name", MAPS)
def test_compiled_gap_ok_is_the_numpy_reference(name):
    idx = scene_index(load_scenario(REPO / "maps" / name))
    rng = np.random.default_rng(7)
    n_r = idx.n_routes
    verdicts = []
    for _ in range(400):
        k = int(rng.integers(0, 8))
        r = int(rng.integers(0, n_r))
        routes = rng.integers(0, n_r, k)
        # others near the tested spot on their own routes, so that shared stretches and gaps both matter
        s = float(rng.uniform(0.0, idx.length[r]))
        ss = np.clip(s + rng.normal(0.0, 15.0, k), 0.0, idx.length[routes])
        vs = rng.uniform(0.0, 15.0, k)
        hls = rng.choice([2.25, 2.5, 6.0], k)
        v, hl = float(rng.uniform(0.0, 15.0)), float(rng.choice([2.25, 6.0]))
        a = gap_ok(idx, r, s, v, hl, routes, ss, vs, hls)
        b = gap_ok_numpy(idx, r, s, v, hl, routes, ss, vs, hls)
        assert a == b, (r, s, v, hl, routes, ss, vs, hls)
        verdicts.append(a)
    assert 0 < sum(verdicts) < len(verdicts)  # both verdicts occur: the comparison covers each
