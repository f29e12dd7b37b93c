"""The compiled loss integrals of the time loss (`prediction.cost.loss_integrals`) against numpy."""

from __future__ import annotations

import numpy as np
import pytest

from coopcli.prediction.cost import loss_integrals, loss_integrals_numpy, time_loss

pytest.importorskip("numba")


@pytest.mark.parametrize("n_t1", [1, 2, 7, 8, 9, 61, 128, 129, 301, 1000])
def test_loss_integrals_match_numpy_bit_for_bit(n_t1):
    """Every (B, N) integral equals numpy's (its pairwise sum included) on records with speeds above,
    at and below the limit, limits below the floor of 0.1 m/s and standing vehicles."""
    rng = np.random.default_rng(n_t1)
    b_n, n = 7, 9
    v_max = rng.uniform(0.0, 15.0, (b_n, n, n_t1))
    v_max[0, 0] = 0.05  # below the floor
    v = v_max * rng.uniform(0.0, 1.3, (b_n, n, n_t1))
    v[1] = 0.0
    v[2, :, ::3] = v_max[2, :, ::3]  # at the limit
    got = loss_integrals(v, v_max, 0.2)
    want = loss_integrals_numpy(v, v_max, 0.2)
    assert got.shape == (b_n, n) and np.array_equal(got, want)
    w = rng.uniform(1.0, 3.0, n)
    valid = rng.uniform(size=n) < 0.8
    # time_loss takes the compiled path for these records and numpy's for others (float32, strided)
    assert np.array_equal(time_loss(v, v_max, w, 0.2, valid), loss_integrals_numpy(v, v_max, 0.2) @ np.where(valid, w, 0.0))
    vt = np.ascontiguousarray(v.transpose(2, 1, 0)).transpose(2, 1, 0)
    assert np.allclose(time_loss(vt, v_max, w, 0.2), time_loss(v, v_max, w, 0.2), rtol=1e-12, atol=0)
