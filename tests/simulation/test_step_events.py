"""The simulator's per-step bookkeeping compiled: the events of a step (`kernels.events`) and the
scan for the next reinsertion (`next_reinsertion`) are their numpy references, case by case."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.map.scenario_io import load_scenario
from coopcli.simulation.kernels import events, events_numpy
from coopcli.simulation.scenario_sampling import next_reinsertion, next_reinsertion_numpy
from coopcli.simulation.simulate import scene_index
from tests.conftest import REPO

MAPS = ["main-road.json", "real/ind/bendplatz.json", "real/opendd/rdb3.json"]


def test_compiled_events_are_the_numpy_reference():
    rng = np.random.default_rng(3)
    seen = np.zeros(4, dtype=int)  # runs with entries, exits, scene entries, trip ends
    for _ in range(300):
        n, n_z = int(rng.integers(1, 12)), int(rng.integers(1, 5))
        s_old = rng.uniform(0.0, 100.0, n)
        s = s_old + rng.choice([0.0, 0.5, 3.0], n) * rng.uniform(0.0, 1.0, n)
        hl = rng.choice([2.25, 6.0], n)
        valid = rng.uniform(size=n) < 0.8
        i_stop = rng.uniform(0.0, 100.0, (n, n_z))
        i_target = i_stop + rng.uniform(0.0, 20.0, (n, n_z))
        pass_of = np.where(rng.uniform(size=(n, n_z)) < 0.7, rng.integers(0, 50, (n, n_z)), -1)
        s_entry, s_end = rng.uniform(0.0, 100.0, n), rng.uniform(0.0, 100.0, n)
        if rng.uniform() < 0.5:  # on a 0.25 m grid: lines exactly at a bumper (the strict and weak tests)
            s_old, s, i_stop, i_target, s_entry, s_end = (np.round(x * 4) / 4 for x in (s_old, s, i_stop, i_target,
                                                                                     s_entry, s_end))
        t = float(rng.uniform(0.0, 60.0))
        a = events(s_old, s, valid, hl, i_stop, i_target, pass_of, s_entry, s_end, t, 0.1)
        b = events_numpy(s_old, s, valid, hl, i_stop, i_target, pass_of, s_entry, s_end, t, 0.1)
        for x, y in zip(a, b):
            assert x.shape == y.shape and np.array_equal(x, y)
        seen += [len(a[0]) > 0, len(a[2]) > 0, len(a[4]) > 0, len(a[5]) > 0]
    assert (seen > 0).all()  # every kind of event occurred: the comparison covers each


@pytest.mark.parametrize("name", MAPS)
def test_compiled_reinsertion_scan_is_the_numpy_reference(name):
    idx = scene_index(load_scenario(REPO / "maps" / name))
    rng = np.random.default_rng(11)
    placed = 0
    for _ in range(150):
        n_run, per = int(rng.integers(1, 4)), int(rng.integers(2, 10))
        n = n_run * per
        group = np.repeat(np.arange(n_run), per)
        route = rng.integers(0, idx.n_routes, n)
        # vehicles crowd the routes' starts, where reinsertion places them, so both verdicts occur
        s = rng.uniform(0.0, 40.0, n)
        v = rng.uniform(0.0, 12.0, n)
        hl = rng.choice([2.25, 6.0], n)
        valid = rng.uniform(size=n) < 0.6
        i0 = int(rng.integers(0, n))
        before = float(rng.choice([10.0, 30.0]))
        a = next_reinsertion(idx, i0, valid, group, route, s, v, hl, before)
        b = next_reinsertion_numpy(idx, i0, valid, group, route, s, v, hl, before)
        assert a == b
        placed += a[0] >= 0
    assert 0 < placed < 150
