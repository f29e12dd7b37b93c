"""The CAV pair tables of a scene (`scene.constraints.scene_pairs`): the compiled build equals its numpy reference."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from coopcli.scene.constraints import (
    ScenePairs,
    _scene_pairs,
    _scene_pairs_numpy,
    constraint_rows,
    constraint_rows_numpy,
)
from coopcli.scene.index import build_scene_index
from tests.prediction import scenes as S
from tests.prediction.random_scenes import random_state


def _random_scenes(name, seed, count=10):
    """(index, rng, state) of `count` random scenes of 2-10 vehicles on the shipped map `name`."""
    m = S.shipped(name)
    idx = build_scene_index(m)
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield idx, rng, random_state(m, idx, rng, int(rng.integers(2, 11)))


@pytest.mark.parametrize("name", ["main-road", "t-junction", "roundabout-4", "right-before-left", "narrowing"])
def test_compiled_pair_tables_equal_the_numpy_reference(name):
    conflicts = 0
    for idx, rng, st in _random_scenes(name, 11):
        # some vehicles past a zone's target line and some slots empty, as in the simulator
        st.s[rng.uniform(size=st.n) < 0.2] += 30.0
        st.valid[rng.uniform(size=st.n) < 0.15] = False
        a, b = _scene_pairs(idx, st), _scene_pairs_numpy(idx, st)
        for f in fields(ScenePairs):
            x, y = getattr(a, f.name), getattr(b, f.name)
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name
        conflicts += int(b.live.any())
    assert conflicts >= 2  # the scenes hold conflicting CAV pairs, not only empty tables


@pytest.mark.parametrize("name", ["main-road", "roundabout-4", "right-before-left"])
def test_compiled_constraint_rows_equal_the_numpy_reference(name):
    rows = 0
    for idx, rng, st in _random_scenes(name, 7):
        st.is_cav[:] = st.valid
        sp = _scene_pairs(idx, st)
        p = sp.conflicting & (rng.uniform(size=(st.n, st.n)) < 0.5)
        p &= ~p.T
        n_z = max(idx.n_zones, 1)
        exit_t = np.where(rng.uniform(size=(st.n, n_z)) < 0.2, np.inf, rng.uniform(0.0, 12.0, (st.n, n_z)))
        t_min = np.where(rng.uniform(size=(st.n, n_z)) < 0.5, -np.inf, rng.uniform(0.0, 12.0, (st.n, n_z)))
        for tm in (t_min, None):
            got, ref = constraint_rows(sp, p, exit_t, tm, 3.7), constraint_rows_numpy(sp, p, exit_t, tm, 3.7)
            for x, y in zip(got, ref):
                assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y)
        rows += len(ref[0])
    assert rows >= 10  # the sets constrain pairs, not only empty tables
