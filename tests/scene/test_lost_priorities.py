"""The priorities a CAV can no longer give up (`scene.cav.lost_priorities`): the compiled path equals
its numpy reference, for one state and for a batch of candidate states and sets."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.scene.cav import CAVParams, lost_priorities, lost_priorities_numpy
from coopcli.scene.constraints import scene_pairs
from coopcli.scene.index import build_scene_index
from coopcli.scene.perception import map_tables
from tests.prediction import scenes as S
from tests.prediction.random_scenes import random_state

CP = CAVParams()


@pytest.mark.parametrize("name", ["main-road", "t-junction", "roundabout-4", "right-before-left"])
def test_compiled_lost_priorities_equal_the_numpy_reference(name):
    m = S.shipped(name)
    idx = build_scene_index(m)
    mt = map_tables(idx)
    rng = np.random.default_rng(5)
    lost = 0
    for _ in range(20):
        st = random_state(m, idx, rng, int(rng.integers(2, 11)))
        st.is_cav[:] = st.valid  # every vehicle a CAV: more pairs
        n, b_n = st.n, 6
        cz = scene_pairs(idx, st).cz
        old = cz.any(axis=-1) & (rng.uniform(size=(n, n)) < 0.6)
        old &= ~old.T
        sets = old[None] & (rng.uniform(size=(b_n, n, n)) < 0.5)  # each candidate drops some pairs
        hl = 0.5 * st.length
        s = st.s[None] + rng.uniform(0.0, 30.0, size=(b_n, n))  # candidate states at receipt
        v = rng.uniform(5.0, 15.0, size=(b_n, n))
        i_stop, i_target = mt.own_stop[st.route], mt.own_target[st.route]
        one = lost_priorities(CP, st.s + hl, st.s - hl, st.v, i_stop, i_target, cz, old, sets[0])
        ref = lost_priorities_numpy(CP, st.s + hl, st.s - hl, st.v, i_stop, i_target, cz, old, sets[0])
        assert one.shape == ref.shape == (n, n) and np.array_equal(one, ref)
        many = lost_priorities(CP, s + hl, s - hl, v, i_stop, i_target, cz, old, sets)
        ref = lost_priorities_numpy(CP, s + hl, s - hl, v, i_stop, i_target, cz, old, sets)
        assert many.shape == ref.shape == (b_n, n, n) and np.array_equal(many, ref)
        lost += int(ref.sum())
    assert lost >= 10  # priorities are lost in these states, not only empty results
